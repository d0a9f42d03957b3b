"""glTF → scene: reads back everything the writer writes (extras restore what glTF
cannot hold) and ordinary glTF whose content MM3D can hold, reporting the rest."""

from __future__ import annotations

from pathlib import Path

from ...confine import policy_for
from ...options import ReadOptions
from ...report import MM3DError, Report
from ...scene import Scene, SourceInfo
from .clips import read_clips
from .context import ReadContext
from .document import GltfFormatError, decoded_extensions, parse_gltf
from .geometry import read_geometry
from .materials import read_materials
from .skeleton import Rig, read_points, read_rig

__all__ = ["read_gltf"]


def read_gltf(source: Path | bytes, *, options: ReadOptions, report: Report,
              base_dir: Path | None) -> Scene:
    """Parse a glTF asset and translate it into a scene."""
    if base_dir is None and isinstance(source, Path):
        base_dir = source.parent
    name = "<bytes>" if not isinstance(source, Path) else str(source)
    try:
        doc = parse_gltf(source, base_dir, policy_for(base_dir, options))
        name = doc.name
        return _read_scene(ReadContext.of(doc, options, report))
    except MM3DError:
        raise
    except (KeyError, IndexError, TypeError, ValueError, AttributeError, OverflowError,
            ZeroDivisionError, RecursionError) as exc:
        # The JSON's types and shapes are checked where they are used; anything that
        # still does not fit is the file's fault.
        raise GltfFormatError(f"unusable glTF content ({type(exc).__name__}: {exc})",
                              file=name) from exc


def _read_scene(ctx: ReadContext) -> Scene:
    """The passes in order, each taking what earlier ones returned: textures and
    materials, the rig (joints and skin), geometry, points, clips."""
    scene = Scene(name=ctx.model_name())
    scene.meters_per_unit = 1.0  # glTF lengths are metres
    scene.source = SourceInfo(format="gltf", version=str(ctx.tree["asset"].get("version")),
                              path=None if ctx.doc.name == "<bytes>" else Path(ctx.doc.name),
                              referenced=list(ctx.doc.files))
    materials = read_materials(ctx)
    rig = read_rig(ctx)
    geometry = read_geometry(ctx, rig, materials)
    points = read_points(ctx, rig)
    clips = read_clips(ctx, rig, geometry, points)
    scene.metadata = ctx.metadata()
    _report_unsupported(ctx, rig)

    scene.textures, scene.materials = materials.textures, materials.materials
    scene.joints = rig.joints
    scene.positions, scene.triangles, scene.uvs = (geometry.positions, geometry.triangles,
                                                   geometry.uvs)
    scene.groups = geometry.groups
    scene.vertex_influences = geometry.influences
    scene.points, scene.point_influences = points.points, points.influences
    scene.skeletal_clips, scene.frame_clips = clips.skeletal, clips.frame
    return scene


def _report_unsupported(ctx: ReadContext, rig: Rig) -> None:
    for kind in ("cameras",):
        if ctx.tree.get(kind):
            ctx.report.info("content-dropped", f"{len(ctx.tree[kind])} {kind} dropped")
    used = sorted(set(ctx.tree.get("extensionsUsed", [])) - decoded_extensions())
    if used:
        ctx.report.info("extensions-ignored",
                        "extensions not interpreted: " + ", ".join(sorted(used)))
    meshes = ctx.doc.items("meshes")
    weighted = [i for i, n in enumerate(ctx.nodes) if "mesh" in n and ctx.reachable[i]
                and any(float(w) != 0 for w in (n.get("weights")
                                                or meshes[int(n["mesh"])].get("weights")
                                                or []))]
    if weighted and not ctx.own:
        ctx.report.info("morph-weights-ignored",
                        "node morph weights of the rest pose ignored (base shape used)")
    if ctx.doc.items("skins") and len(ctx.doc.items("skins")) > 1 and rig.skin_index is None:
        ctx.report.warn("skeleton-extra-dropped", "skins without skinned meshes ignored")
