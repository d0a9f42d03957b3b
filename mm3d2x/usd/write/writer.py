"""Scene → USD layer (usda / usdc) plus its textures.

Stage layout (names sanitised to USD identifiers, originals kept as displayName)::

    /<Model>                 Xform, defaultPrim, kind component
        Materials            Scope: one Material per scene material (+ default)
        Rig                  SkelRoot (SkelBindingAPI) — only when the model has joints
            Skeleton         joints parents first; bind = world rest, rest = local rest
            Animation        SkelAnimation of every skeletal clip (timeline layout)
            Mesh             skinned mesh with material subsets
            <point>...       Xform per point, transform time-sampled
        (without joints, Mesh and the points sit directly under /<Model>)

Points are Xforms whose transform is time-sampled with the model-space pose the
animation module bakes (a point with one influence thus follows its joint exactly;
joints are not prims, so a point cannot be parented to one); outside clips they rest.

Stage metadata: upAxis Y, metersPerUnit, timeCodesPerSecond chosen so frames land on
time codes, start/end time codes covering every clip. The root layer's
customLayerData ``mm3d2x`` holds the clip table (``clips``), the metadata pairs
(``metadata``: keys "0000", "0001"… each a [key, value] string array), the source
format/version and the converter version.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Sdf, Tf, Vt

from ... import __version__
from ...dropped import report_not_kept
from ...options import WriteOptions
from ...report import OutputError, Report
from ...scene import Scene, SkeletalClip
from . import clips as _clips
from . import materials as _materials
from . import mesh as _mesh
from . import points as _points
from . import skel as _skel
from . import timeline as _timeline
from . import uv_animation as _uv
from .evaluated import LayerValues, evaluate
from .names import prim_name, prim_names
from .specs import Author, T

SKELROOT_NAME = "Rig"
SKELETON_NAME = "Skeleton"
ANIMATION_NAME = "Animation"
MATERIALS_NAME = "Materials"
RESERVED_CHILDREN = [SKELETON_NAME, ANIMATION_NAME, _mesh.MESH_NAME, MATERIALS_NAME, SKELROOT_NAME]


def _report_not_written(scene: Scene, options: WriteOptions, report: Report) -> None:
    report_not_kept(scene, report, blending="UsdPreviewSurface blends by opacity only")
    if options.usd_clips == "per-prim":
        for _cid, clip in scene.clips():
            if isinstance(clip, SkeletalClip) and clip.morph is not None:
                report.warn("vertex-frames-dropped", f"clip {clip.name!r}: its vertex "
                            "frames are not written with per-prim clips (its joint motion "
                            "is)")
    if options.arkit and options.usd_clips == "variants" and len(list(scene.clips())) > 1:
        report.info("arkit-variants", "Quick Look plays only the selected clip variant")


def metadata_dictionary(scene: Scene) -> dict[str, Vt.StringArray]:
    """Ordered key/value pairs as {"0000": [key, value], …} (keys may repeat)."""
    return {f"{i:04d}": Vt.StringArray([str(k), str(v)]) for i, (k, v) in enumerate(scene.metadata)}


def write_layer(
    scene: Scene, folder: Path, layer_name: str, *, options: WriteOptions, report: Report,
    texture_folder: str = _materials.TEXTURE_FOLDER, asset_identifier: str | None = None,
    values: LayerValues | None = None,
) -> Path:
    """Write the layer ``folder/layer_name`` and its textures into
    ``folder/texture_folder``; the model's ``assetInfo`` identifier is
    ``asset_identifier`` (default: the layer's name). ``values``: the scene's
    :func:`~.evaluated.evaluate` (computed here when not given)."""
    if values is None:
        values = evaluate(scene, options)
    clips = list(scene.clips())
    layer_path = folder / layer_name
    layer = Sdf.Layer.CreateNew(str(layer_path))
    if not layer:
        raise OutputError(f"cannot create a USD layer at {layer_path}")
    author = Author(layer)
    layer.pseudoRoot.SetInfo("upAxis", "Y")
    layer.pseudoRoot.SetInfo("metersPerUnit", float(options.meters_per_unit))

    root_path = Sdf.Path.absoluteRootPath.AppendChild(prim_name(scene.name or "model"))
    root = author.define(root_path, "Xform")
    root.SetInfo("displayName", scene.name)
    root.kind = "component"
    root.assetInfo = {"name": root_path.name,
                      "identifier": Sdf.AssetPath(asset_identifier or layer_name)}
    layer.defaultPrim = root_path.name

    # Materials and textures.
    textures = _materials.collect_textures(scene, report, texture_folder)
    for tex in textures.values():
        target = folder / tex.relative_path
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(tex.image.data)
    scope_path = root_path.AppendChild(MATERIALS_NAME)
    author.define(scope_path, "Scope")
    # Vertices without faces are kept too (frame clips and weights index them).
    has_mesh = scene.vertex_count > 0
    materials, default_material = _materials.author_materials(
        author, scope_path, scene, textures, with_default=has_mesh)

    # Skeleton.
    rig = None
    skel = None
    parent_path = root_path
    if scene.joints:
        parent_path = root_path.AppendChild(SKELROOT_NAME)
        author.define(parent_path, "SkelRoot")
        author.apply_schema(parent_path, "SkelBindingAPI")
        rig = _skel.build_rig(scene, needs_rest_root=values.needs_rest_root, report=report)
        skel = _skel.author_skeleton(author, parent_path.AppendChild(SKELETON_NAME), scene, rig)

    # Mesh.
    mesh = None
    mesh_normals = None
    rest_points = np.asarray(scene.positions, np.float64)
    if has_mesh:
        assert default_material is not None
        mesh = _mesh.author_mesh(author, parent_path.AppendChild(_mesh.MESH_NAME), scene,
                                 points=rest_points,
                                 group_materials=materials, default_material=default_material)
        if values.corner_normals is not None:
            with_frames = any(c.kind == "frame" or getattr(c, "morph", None) is not None
                              for _cid, c in clips)
            # Indexed when frames sample them, except where only the plain attribute
            # is honoured: UsdSkel skins `normals`, not `primvars:normals`; ARKit.
            indexed = with_frames and skel is None and not options.arkit
            mesh_normals = _mesh.MeshNormals(mesh, values.corner_normals,
                                             scene.triangles.reshape(-1), indexed=indexed)
        author.set_custom_data(mesh.path, "mm3d2x", {"groups": _mesh.group_table(scene)})
        if skel is not None and rig is not None and values.skin is not None:
            _skel.bind_mesh(mesh, skel, values.skin, rig)
    values.release()  # the layer holds its own copies: not kept alive through the clips

    point_ops, rest_point_matrices = _points.author_points(
        author, parent_path, scene, reserved=RESERVED_CHILDREN)
    targets = _clips.Targets(mesh, point_ops, rest_points, rest_point_matrices,
                             normals=mesh_normals)

    # Clips.
    variants = options.usd_clips == "variants"
    variant_names = prim_names([c.name or cid for cid, c in clips]) if variants else None
    timeline = _timeline.layout_clips(scene, clips, variants=variants, legacy_loop=options.legacy_loop,
                                      variant_names=variant_names, report=report)
    layer.timeCodesPerSecond = timeline.time_codes_per_second
    layer.framesPerSecond = max((p.fps for p in timeline.placements),
                                default=timeline.time_codes_per_second)
    if timeline.placements:
        layer.startTimeCode = timeline.start
        layer.endTimeCode = timeline.end
    _uv.author_uv_animations(author, scene, materials, timeline, variants=variants,
                             report=report)
    _clips.author_timeline(author, scene, timeline, targets, rig=rig, skeleton=skel,
                           owner=root_path,
                           animation_path=parent_path.AppendChild(ANIMATION_NAME),
                           options=options, report=report)
    if values.extents_hint is not None:
        lo32, hi32 = values.extents_hint
        author.attribute(root_path, "extentsHint", T.Float3Array).set(
            Vt.Vec3fArray.FromNumpy(np.stack([lo32, hi32])))

    _report_not_written(scene, options, report)
    layer.customLayerData = {"mm3d2x": {
        "clips": _timeline.clip_table(timeline),
        "clipLayout": options.usd_clips,
        "metadata": metadata_dictionary(scene),
        "modelName": scene.name,
        "sourceFormat": scene.source.format,
        "sourceVersion": scene.source.version,
        "converterVersion": __version__,
    }}
    layer.comment = f"written by mm3d2x {__version__}"
    if not layer.Save():
        raise OutputError(f"cannot save {layer_path}")
    return layer_path


def write_scene(scene: Scene, path: Path, *, options: WriteOptions, report: Report,
                values: LayerValues | None = None) -> None:
    """Write ``scene`` as .usda / .usdc / .usd (with textures beside it) or .usdz;
    ``values`` as for :func:`write_layer`."""
    from ...atomic import staged_output
    from ...outputs import side_file_names, texture_folder_name

    path = Path(path)
    if path.suffix.lower() == ".usdz":
        from .usdz import write_usdz  # UsdUtils (the packager) loads only for packages

        write_usdz(scene, path, options=options, report=report, values=values)
        return
    with staged_output(path, replaces=side_file_names(path)) as staging:
        try:
            write_layer(scene, staging.folder, path.name, options=options, report=report,
                        texture_folder=texture_folder_name(path), values=values)
        except Tf.ErrorException as exc:
            raise OutputError(f"USD error: {str(exc).strip().splitlines()[-1]}", file=str(path)) from exc
