"""USD → scene.

Files this package wrote are read back completely: the clip table (timeline or
variants) gives every clip, the Skeleton's customData the joints' original names,
indices and parents (the extra rest root is dropped), the Materials' customData their
original values, the mesh's customData every group, the points' customData their
influences, customLayerData the metadata pairs. Skeletal clips come back with a key at
every frame (the pose at each frame time is the written one); a clip's ``loop`` is the
loop behaviour the file was written with (``effectiveLoop``).

Ordinary UsdSkel assets are read as far as MM3D can hold them: every mesh (quads and
n-gons fan-triangulated, world transforms baked, Z-up stages turned Y-up), one
skeleton (the one skinning the most meshes; rest = bind pose), its bound animation
resampled at ``options.fps``, UsdPreviewSurface materials with their diffuse texture.
What cannot be held is listed in the report (other skeletons, blend shapes, normals,
other prim types, joint scale).
"""

from __future__ import annotations

import tempfile
from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from pxr import Sdf, Tf, Usd, UsdGeom, UsdShade, UsdSkel

from ... import anim, limits
from ...anim import matrix_to_euler_exact
from ...confine import Confinement, is_url, policy_for
from ...options import ReadOptions
from ...report import FormatError, InputError, Report
from ...scene import (
    FrameClip,
    Group,
    Influences,
    Joint,
    Material,
    Point,
    Scene,
    SkeletalClip,
    SourceInfo,
    Texture,
)
from .context import ReadContext
from .geometry import MaterialReader, corner_uvs, triangulate
from .skel import (
    SkeletonData,
    gf_matrix,
    keys_from_transforms,
    model_joint_transforms,
    read_influences,
    read_skeleton,
)

#: Prim types the reader understands (everything else is reported as dropped).
_KNOWN_TYPES = {"", "Xform", "Scope", "Mesh", "GeomSubset", "Material", "Shader", "NodeGraph",
                "SkelRoot", "Skeleton", "SkelAnimation"}


def _sniff_suffix(data: bytes) -> str:
    if data.startswith(b"#usda"):
        return ".usda"
    if data.startswith(b"PXR-USDC"):
        return ".usdc"
    if data.startswith(b"PK\x03\x04"):
        return ".usdz"
    raise FormatError("not a USD file (no usda, usdc or usdz signature)", offset=0)


def read_scene(source: Path | bytes, *, options: ReadOptions, report: Report,
               base_dir: Path | None = None) -> Scene:
    """Read a USD file (path, or its bytes) into a scene."""
    if isinstance(source, (bytes, bytearray, memoryview)):
        data = bytes(source)
        suffix = _sniff_suffix(data)
        with tempfile.TemporaryDirectory(prefix="mm3d2x-usd-") as work:
            path = Path(work) / ("input" + suffix)
            path.write_bytes(data)
            return _read_path(path, options=options, report=report, base_dir=base_dir)
    return _read_path(Path(source), options=options, report=report, base_dir=base_dir)


def _open(path: Path) -> Usd.Stage:
    if not path.is_file():
        raise FormatError(f"no such file: {path}", file=str(path))
    try:
        stage = Usd.Stage.Open(str(path), Usd.Stage.LoadAll)
    except Tf.ErrorException as exc:
        raise FormatError(f"not a readable USD file: {str(exc).strip().splitlines()[-1]}",
                          file=str(path)) from exc
    if stage is None:
        raise FormatError("not a readable USD file", file=str(path))
    return stage


@dataclass(frozen=True)
class MeshPart:
    """One mesh's points as they enter the scene's vertex list."""

    mesh: UsdGeom.Mesh
    to_model: np.ndarray  # (4, 4) applied to the points
    offset: int  # first scene vertex
    count: int


@dataclass(frozen=True)
class Rig:
    """The one skeleton kept (None when the stage has none) and the skinning query of
    each mesh it skins, by prim path."""

    skeleton: UsdSkel.Skeleton | None
    skel: SkeletonData | None
    skinned: dict[str, UsdSkel.SkinningQuery]


@dataclass(frozen=True)
class Materials:
    """Scene materials and textures, each bound USD material converted once."""

    materials: tuple[Material, ...]
    textures: tuple[Texture, ...]


@dataclass(frozen=True)
class Geometry:
    """Every kept mesh, concatenated in stage order, with its groups and influences."""

    parts: tuple[MeshPart, ...]
    positions: np.ndarray  # (V, 3)
    triangles: np.ndarray  # (T, 3) int64
    uvs: np.ndarray  # (T, 3, 2)
    influences: Influences
    groups: list[Group]
    materials: Materials


@dataclass(frozen=True)
class Points:
    """MM3D points this package wrote (customData), in their original order."""

    points: list[Point]
    influences: Influences
    prims: tuple[Usd.Prim, ...]


@dataclass(frozen=True)
class Clips:
    skeletal: list[SkeletalClip]
    frame: list[FrameClip]


@dataclass(frozen=True)
class _MeshRead:
    part: MeshPart
    positions: np.ndarray
    triangles: np.ndarray
    uvs: np.ndarray
    groups: list[tuple[int | None, Group]]
    influences: Influences
    group_table: dict | None  # type: ignore[type-arg]


def _points_of(part: MeshPart, time: Usd.TimeCode) -> np.ndarray:
    return _model_points(part.mesh, part.to_model, time)


def _model_points(mesh: UsdGeom.Mesh, to_model: np.ndarray, time: Usd.TimeCode) -> np.ndarray:
    attr = mesh.GetPointsAttr()
    value = attr.Get(time)
    if value is None and attr.GetNumTimeSamples():
        value = attr.Get(Usd.TimeCode.EarliestTime())
    pts = np.asarray(value if value is not None else [], np.float64).reshape(-1, 3)
    out = pts @ to_model[:3, :3].T + to_model[:3, 3]
    return out


def _read_scene(ctx: ReadContext) -> Scene:
    """The whole scene; the passes run in this order (so reports and a first error
    come in the order the file is met)."""
    rig = read_rig(ctx)
    geometry = read_geometry(ctx, rig)
    points = read_points(ctx)
    scene = Scene()
    scene.positions = geometry.positions
    scene.triangles = geometry.triangles
    scene.uvs = geometry.uvs
    scene.vertex_influences = geometry.influences
    scene.groups = geometry.groups
    scene.materials = list(geometry.materials.materials)
    scene.textures = list(geometry.materials.textures)
    if rig.skel is not None:
        scene.joints = rig.skel.joints
    scene.points, scene.point_influences = points.points, points.influences
    scene.name = _model_name(ctx)
    scene.metadata = _metadata(ctx)
    scene.source = SourceInfo(format="usd", version=_usd_version(ctx.stage), path=ctx.path)
    # Only an authored value declares a unit (USD's fallback, centimetres, is not
    # what files without one usually mean).
    if ctx.stage.HasAuthoredMetadata(UsdGeom.Tokens.metersPerUnit):
        scene.meters_per_unit = float(UsdGeom.GetStageMetersPerUnit(ctx.stage))
    scene.up_axis = ctx.up_axis
    parents = anim.joint_parents(scene) if scene.joints else np.zeros(0, np.int64)
    clips = read_clips(ctx, rig, geometry, points, parents)
    scene.skeletal_clips.extend(clips.skeletal)
    scene.frame_clips.extend(clips.frame)
    return scene


# -- rig ---------------------------------------------------------------------------------

def read_rig(ctx: ReadContext) -> Rig:
    """The skeleton skinning the most meshes (others reported as dropped), read."""
    cache, skeleton, skinned = _choose_skeleton(ctx)
    skel = (read_skeleton(cache, skeleton, ctx.up_fix, ctx.rest_xforms, ctx.report)
            if skeleton is not None else None)
    return Rig(skeleton=skeleton, skel=skel, skinned=skinned)


def _choose_skeleton(ctx: ReadContext) -> tuple[UsdSkel.Cache, UsdSkel.Skeleton | None,
                                                dict[str, UsdSkel.SkinningQuery]]:
    cache = UsdSkel.Cache()
    found: list[tuple[UsdSkel.Skeleton, list[UsdSkel.SkinningQuery], Usd.Prim]] = []
    for prim in ctx.prims():
        if not prim.IsA(UsdSkel.Root):
            continue
        root = UsdSkel.Root(prim)
        cache.Populate(root, ctx.predicate)
        for binding in cache.ComputeSkelBindings(root, ctx.predicate):
            found.append((binding.GetSkeleton(), list(binding.GetSkinningTargets()), prim))
    skeletons = [p for p in ctx.prims() if p.IsA(UsdSkel.Skeleton)]
    if not found and skeletons:
        found.append((UsdSkel.Skeleton(skeletons[0]), [], skeletons[0]))
    if not found:
        return cache, None, {}
    found.sort(key=lambda item: -len(item[1]))
    skeleton, targets, _ = found[0]
    dropped = {str(s.GetPath()) for s, _, _ in found[1:]} - {str(skeleton.GetPath())}
    dropped |= {str(p.GetPath()) for p in skeletons} - {str(skeleton.GetPath())}
    for path in sorted(dropped):
        ctx.report.warn("skeleton-extra-dropped", f"{path}: only one skeleton is kept")
    for t in targets:
        if t.HasBlendShapes():
            ctx.report.warn("blend-shapes-dropped", f"{t.GetPrim().GetPath()}: blend shapes dropped")
    return cache, skeleton, {str(t.GetPrim().GetPath()): t for t in targets}


# -- geometry and materials --------------------------------------------------------------

def read_geometry(ctx: ReadContext, rig: Rig) -> Geometry:
    """Every mesh in model space, with the materials its subsets bind (our own
    materials first, in their original index order)."""
    materials = MaterialReader(ctx.base_dir, ctx.report, ctx.options.texture_dir,
                               policy_for(ctx.base_dir, ctx.options))
    _own_material_order(ctx, materials)
    meshes: list[_MeshRead] = []
    offset = tri_offset = 0
    for prim in ctx.prims():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        m = _read_mesh(ctx, UsdGeom.Mesh(prim), rig.skinned.get(str(prim.GetPath())), rig.skel,
                       materials, offset, tri_offset)
        if m is not None:
            meshes.append(m)
            offset += m.part.count
            tri_offset += len(m.triangles)
    _report_dropped(ctx)
    groups = [g for m in meshes for g in m.groups]
    table = next((m.group_table for m in meshes if m.group_table is not None), None)
    return Geometry(
        parts=tuple(m.part for m in meshes),
        positions=np.concatenate([m.positions for m in meshes]) if meshes else np.zeros((0, 3)),
        triangles=(np.concatenate([m.triangles for m in meshes]).astype(np.int64)
                   if meshes else np.zeros((0, 3), np.int64)),
        uvs=np.concatenate([m.uvs for m in meshes]) if meshes else np.zeros((0, 3, 2)),
        influences=_concat_influences([m.influences for m in meshes]),
        groups=_final_groups(groups, table, len(materials.materials)),
        materials=Materials(tuple(materials.materials), tuple(materials.textures)),
    )


def _read_mesh(ctx: ReadContext, mesh: UsdGeom.Mesh, query: UsdSkel.SkinningQuery | None,
               skel: SkeletonData | None, materials: MaterialReader, offset: int,
               tri_offset: int) -> _MeshRead | None:
    """One mesh in model space, triangulated, with its groups and influences; its
    vertices start at scene vertex ``offset``, its triangles at ``tri_offset``."""
    prim = mesh.GetPrim()
    if mesh.GetPurposeAttr().Get() == UsdGeom.Tokens.guide:
        return None
    if query is not None and skel is not None:
        to_model = skel.to_model @ gf_matrix(query.GetGeomBindTransform(Usd.TimeCode.Default()))
    else:
        to_model = ctx.up_fix @ gf_matrix(ctx.rest_xforms.GetLocalToWorldTransform(prim))
        if skel is not None:
            ctx.report.info("mesh-unskinned", f"{prim.GetPath()}: not skinned; stays at rest")
    if ctx.own is None and mesh.GetPointsAttr().GetNumTimeSamples() > 1:
        ctx.report.warn("point-animation-dropped",
                        f"{prim.GetPath()}: time-sampled points dropped (first sample kept)")
    pts = _model_points(mesh, to_model, Usd.TimeCode.Default())
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get() or [], np.int64)
    indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get() or [], np.int64)
    if counts.sum() != len(indices) or (len(indices) and (indices.min() < 0 or indices.max() >= len(pts))):
        ctx.report.warn("mesh-invalid-dropped", f"{prim.GetPath()}: inconsistent topology; mesh dropped")
        return None
    corners, face_of_tri, kept = triangulate(counts, indices)
    if (~kept).any():
        ctx.report.warn("faces-degenerate-dropped",
                        f"{prim.GetPath()}: {int((~kept).sum())} faces with fewer than 3 corners dropped")
    if (counts > 3).any():
        ctx.report.info("polygons-triangulated", f"{prim.GetPath()}: polygons fan-triangulated")
    # Our winding is counter-clockwise in a right-handed frame; flip otherwise.
    if (mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded) != (np.linalg.det(to_model[:3, :3]) < 0):
        corners = corners[:, [0, 2, 1]]
    custom = prim.GetCustomDataByKey("mm3d2x")
    table = custom["groups"] if isinstance(custom, dict) and "groups" in custom else None
    return _MeshRead(
        part=MeshPart(mesh, to_model, offset, len(pts)),
        positions=pts,
        triangles=indices[corners] + offset,
        uvs=corner_uvs(mesh, corners, face_of_tri, indices, ctx.report),
        groups=_groups_of(mesh, face_of_tri, tri_offset, len(counts), materials,
                          own=table is not None),
        influences=(read_influences(query, len(pts), skel, ctx.report)
                    if query is not None and skel is not None
                    else Influences.empty(len(pts))),
        group_table=table,
    )


def _own_material_order(ctx: ReadContext, materials: MaterialReader) -> None:
    """Convert our own materials first, in their original index order."""
    own = []
    for prim in ctx.prims():
        if prim.IsA(UsdShade.Material):
            custom = prim.GetCustomDataByKey("mm3d2x")
            if isinstance(custom, dict) and int(custom.get("index", -1)) >= 0:
                own.append((int(custom["index"]), prim))
    for _, prim in sorted(own, key=lambda item: item[0]):
        materials.index_of(UsdShade.Material(prim))


def _groups_of(mesh: UsdGeom.Mesh, face_of_tri: np.ndarray, tri_offset: int, face_count: int,
               materials: MaterialReader, *, own: bool) -> list[tuple[int | None, Group]]:
    """(own group index or None, group) for each material subset / the mesh."""
    binding = UsdShade.MaterialBindingAPI(mesh.GetPrim())
    subsets = binding.GetMaterialBindSubsets()
    owner = np.full(face_count, -1, np.int64)
    out: list[tuple[int | None, Group]] = []
    for si, subset in enumerate(subsets):
        faces = np.asarray(subset.GetIndicesAttr().Get() or [], np.int64)
        faces = faces[(faces >= 0) & (faces < face_count)]
        owner[faces] = si
    for si, subset in enumerate(subsets):
        tris = np.nonzero(owner[face_of_tri] == si)[0] + tri_offset
        prim = subset.GetPrim()
        own_index = prim.GetCustomDataByKey("mm3d2x:group") if own else None
        if own_index is not None and int(own_index) < 0:
            continue  # our "ungrouped" subset
        material = materials.index_of(
            UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()[0])
        out.append((None if own_index is None else int(own_index),
                    Group(prim.GetDisplayName() or prim.GetName(), tris, material=material)))
    rest = np.nonzero(owner[face_of_tri] < 0)[0] + tri_offset
    if not own and len(rest):
        bound = binding.ComputeBoundMaterial()[0]
        material = materials.index_of(bound) if bound else None
        if material is not None or subsets:
            name = mesh.GetPrim().GetDisplayName() or mesh.GetPrim().GetName()
            out.append((None, Group(name, rest, material=material)))
    return out


def _final_groups(groups: list[tuple[int | None, Group]], table: Any,
                  material_count: int) -> list[Group]:
    """The groups in scene order: our own group table's when the file has one."""
    if not isinstance(table, dict):
        return [g for _, g in groups]
    by_index = {i: g for i, g in groups if i is not None}
    out: list[Group] = []
    for key in sorted(table):
        entry = table[key]
        gi = len(out)
        group = by_index.get(gi, Group(str(entry["name"])))
        group.name = str(entry["name"])
        material = int(entry["material"])
        group.material = material if 0 <= material < material_count else None
        group.smoothness = int(entry["smoothness"])
        group.smooth_angle = int(entry["smoothAngle"])
        group.triangles = np.asarray(group.triangles, np.int64)
        out.append(group)
    return out


def _report_dropped(ctx: ReadContext) -> None:
    kinds = Counter(p.GetTypeName() for p in ctx.prims()
                    if str(p.GetTypeName()) not in _KNOWN_TYPES)
    for type_name, count in sorted(kinds.items()):
        ctx.report.info("content-dropped", f"{count} {type_name} prim(s) dropped")
    ctx.report.info("normals-recomputed", "normals are not read; they are recomputed")


# -- points, names, metadata -------------------------------------------------------------

def read_points(ctx: ReadContext) -> Points:
    """The points this package wrote (Xforms with influences in customData)."""
    found: list[tuple[int, Usd.Prim, dict[str, Any]]] = []
    for prim in ctx.prims():
        custom = prim.GetCustomDataByKey("mm3d2x")
        if prim.IsA(UsdGeom.Xform) and isinstance(custom, dict) and "influenceJoints" in custom:
            found.append((int(custom.get("index", len(found))), prim, custom))
    found.sort(key=lambda item: item[0])
    points = []
    infl = Influences.empty(len(found))
    for i, (_, prim, custom) in enumerate(found):
        world = ctx.prim_world(prim, ctx.rest_xforms)
        rotation = np.array(custom["rotation"], np.float64) if "rotation" in custom else \
            matrix_to_euler_exact(world[:3, :3])
        points.append(Point(str(custom.get("name", prim.GetName())), rotation, world[:3, 3].copy()))
        infl.joints[i] = np.asarray(custom["influenceJoints"], np.int64)[:4]
        infl.kinds[i] = np.asarray(custom.get("influenceKinds", [0] * 4), np.int64)[:4]
        infl.weights[i] = np.asarray(custom["influenceWeights"], np.float64)[:4]
    return Points(points, infl, tuple(p for _, p, _ in found))


def _model_name(ctx: ReadContext) -> str:
    if ctx.own is not None and "modelName" in ctx.own:
        return str(ctx.own["modelName"])
    prim = ctx.stage.GetDefaultPrim()
    if prim:
        return prim.GetDisplayName() or prim.GetName()
    return ctx.path.stem


def _metadata(ctx: ReadContext) -> list[tuple[str, str]]:
    if ctx.own is None:
        return []
    table = ctx.own.get("metadata", {})
    return [(str(table[k][0]), str(table[k][1])) for k in sorted(table) if len(table[k]) == 2]


# -- clips -------------------------------------------------------------------------------

def read_clips(ctx: ReadContext, rig: Rig, geometry: Geometry, points: Points,
               parents: np.ndarray) -> Clips:
    """Our own clip table, every clip; for other files the skeleton's bound animation,
    resampled. ``parents`` are the scene joints' parents."""
    tcps = ctx.stage.GetTimeCodesPerSecond()
    joints = rig.skel.joints if rig.skel is not None else []
    if ctx.own is None:
        return Clips(_foreign_clip(ctx, rig.skel, joints, parents, tcps), [])
    table = ctx.own["clips"]
    skeletal: list[SkeletalClip] = []
    frame: list[FrameClip] = []

    def order(cid: str) -> tuple[int, int]:
        kind, _, index = cid.rpartition("_")
        return (0 if kind == "skeletal" else 1, int(index) if index.isdigit() else 0)

    skel, skeleton = rig.skel, rig.skeleton
    variant_owner = _variant_owner(ctx)
    for cid in sorted(table, key=order):
        entry = table[cid]
        # Selecting a variant or binding an animation changes the stage's session
        # layer; the skeleton is queried afresh after each.
        if "variant" in entry and variant_owner is not None:
            variant_owner.GetVariantSets().GetVariantSet("clip").SetVariantSelection(str(entry["variant"]))
            if skel is not None and skeleton is not None:
                skel = replace(skel, query=UsdSkel.Cache().GetSkelQuery(skeleton))
        if "animation" in entry and skel is not None and skeleton is not None:
            _bind_in_session(ctx, skeleton, str(entry["animation"]))
            skel = replace(skel, query=UsdSkel.Cache().GetSkelQuery(skeleton))
        fps = float(entry["fps"])
        claimed = float(entry.get("frameCount", round((entry["endTimeCode"] - entry["startTimeCode"]) / tcps * fps)))
        limits.current().check("max_frames", claimed, f"clip {cid}'s frame count",
                               section="customLayerData")
        count = int(claimed)
        codes = float(entry["startTimeCode"]) + np.arange(count) / fps * tcps
        loop = bool(entry.get("effectiveLoop", entry.get("loop", False)))
        name = str(entry["name"])
        if entry["kind"] == "skeletal":
            keys = {}
            if skel is not None and count:
                keys = keys_from_transforms(joints, parents, skel.rest_local,
                                            model_joint_transforms(skel, codes))
            skeletal.append(SkeletalClip(name, fps, count, loop, keys))
        else:
            frame.append(_frame_clip(ctx, geometry, points, name, fps, count, loop, codes))
    return Clips(skeletal, frame)


def _frame_clip(ctx: ReadContext, geometry: Geometry, points: Points, name: str, fps: float,
                count: int, loop: bool, codes: np.ndarray) -> FrameClip:
    parts = geometry.parts
    positions = np.stack([np.concatenate([_points_of(p, Usd.TimeCode(c)) for p in parts])
                          if parts else np.zeros((0, 3)) for c in codes.tolist()]) \
        if count else np.zeros((0, len(geometry.positions), 3))
    rot = np.zeros((count, len(points.prims), 3))
    pos = np.zeros((count, len(points.prims), 3))
    for f, c in enumerate(codes.tolist()):
        xc = UsdGeom.XformCache(Usd.TimeCode(c))
        for pi, prim in enumerate(points.prims):
            world = ctx.prim_world(prim, xc)
            rot[f, pi] = matrix_to_euler_exact(world[:3, :3])
            pos[f, pi] = world[:3, 3]
    return FrameClip(name, fps, count, loop, positions.astype(np.float32), rot, pos)


def _bind_in_session(ctx: ReadContext, skeleton: UsdSkel.Skeleton, animation: str) -> None:
    """Bind a clip's own SkelAnimation (per-prim layout) in the session layer only."""
    if not Sdf.Path.IsValidPathString(animation):
        raise FormatError(f"bad clip animation path {animation!r}",
                          section="customLayerData")
    with Usd.EditContext(ctx.stage, ctx.stage.GetSessionLayer()):
        UsdSkel.BindingAPI(skeleton.GetPrim()).CreateAnimationSourceRel().SetTargets(
            [Sdf.Path(animation)])


def _variant_owner(ctx: ReadContext) -> Usd.Prim | None:
    for prim in ctx.prims():
        if prim.GetVariantSets().HasVariantSet("clip"):
            return prim
    return None


def _foreign_clip(ctx: ReadContext, skel: SkeletonData | None, joints: list[Joint],
                  parents: np.ndarray, tcps: float) -> list[SkeletalClip]:
    if skel is None:
        return []
    query = skel.query.GetAnimQuery()
    if not query or not query.GetPrim():
        return []
    samples = list(query.GetJointTransformTimeSamples())
    if len(samples) < 2:
        return []
    start, end = float(min(samples)), float(max(samples))
    fps = float(ctx.options.fps)
    count, times = anim.inverse.resample_grid((end - start) / tcps, fps)
    codes = np.minimum(start + times * tcps, end)
    keys = keys_from_transforms(joints, parents, skel.rest_local,
                                model_joint_transforms(skel, codes))
    name = query.GetPrim().GetDisplayName() or query.GetPrim().GetName()
    ctx.report.info("animation-resampled",
                    f"{query.GetPrim().GetPath()}: resampled at {fps:g} fps ({count} frames, "
                    f"time codes {start:g}–{end:g})")
    return [SkeletalClip(name, fps, count, False, keys)]


def _concat_influences(parts: list[Influences]) -> Influences:
    if not parts:
        return Influences.empty(0)
    return Influences(np.concatenate([p.joints for p in parts]),
                      np.concatenate([p.kinds for p in parts]),
                      np.concatenate([p.weights for p in parts]))


def _usd_version(stage: Usd.Stage) -> str:
    layer = stage.GetRootLayer()
    fmt = layer.GetFileFormat()
    return f"{fmt.formatId}" if fmt else ""


def confine_layer_stack(path: Path, policy: Confinement) -> None:
    """Open every layer the input composes (sublayers, references, payloads, found
    recursively) only after checking it lies where ``policy`` allows; raise
    :class:`~mm3d2x.report.InputError` naming the first that does not, before USD
    opens it. Layers inside the input's own package are part of the input."""
    try:
        root = Sdf.Layer.FindOrOpen(str(path))
    except Tf.ErrorException as exc:
        raise FormatError(f"not a readable USD file: {str(exc).strip().splitlines()[-1]}",
                          file=str(path)) from exc
    if root is None:
        raise FormatError("not a readable USD file", file=str(path))
    package = str(path.resolve())
    seen = {root.identifier}
    pending = [root]
    while pending:
        layer = pending.pop()
        for dep in layer.GetCompositionAssetDependencies():
            if is_url(dep):
                raise InputError(f"layer {layer.identifier!r} composes {dep!r}, a URL; "
                                 "URLs are never opened", file=str(path), section="layers")
            target = layer.ComputeAbsolutePath(dep)
            outer = target.partition("[")[0] if target.endswith("]") else target
            if outer != package:
                problem = policy.refusal(outer, dep)
                if problem is not None:
                    raise InputError(f"layer {layer.identifier!r} composes {problem.reason}",
                                     file=str(path), section="layers")
            if target in seen:
                continue
            seen.add(target)
            try:
                child = Sdf.Layer.FindOrOpen(target)
            except Tf.ErrorException:
                child = None  # missing or unreadable: USD reports it when composing
            if child is not None:
                pending.append(child)


def _read_path(path: Path, *, options: ReadOptions, report: Report, base_dir: Path | None) -> Scene:
    try:
        confine_layer_stack(path, policy_for(base_dir or path.parent, options))
        stage = _open(path)
        return _read_scene(ReadContext.of(stage, path, options, report, base_dir))
    except Tf.ErrorException as exc:
        raise FormatError(f"USD error while reading: {str(exc).strip().splitlines()[-1]}",
                          file=str(path)) from exc
    except UnicodeError as exc:  # text the USD library hands back undecoded
        raise FormatError(f"text that is not UTF-8 ({exc})", file=str(path)) from exc
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, OverflowError,
            ZeroDivisionError, RecursionError, RuntimeError) as exc:
        # Malformed data in a place the reader relies on (e.g. a damaged clip table, a
        # material bound through an invalid prim: pxr raises RuntimeError for those).
        raise FormatError(f"unexpected content ({type(exc).__name__}: {exc})", file=str(path)) from exc
