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
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pxr import Sdf, Tf, Usd, UsdGeom, UsdShade, UsdSkel

from ... import anim
from ...anim import matrix_to_euler_exact
from ...options import ReadOptions
from ...report import FormatError, Report
from ...scene import (
    FrameClip,
    Group,
    Influences,
    Point,
    Scene,
    SkeletalClip,
    SourceInfo,
)
from .geometry import MaterialReader, corner_uvs, triangulate
from .skel import (
    SkeletonData,
    gf_matrix,
    keys_from_transforms,
    model_joint_transforms,
    read_influences,
    read_skeleton,
    rigid_part,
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


@dataclass
class _MeshPart:
    mesh: UsdGeom.Mesh
    to_model: np.ndarray  # (4, 4) applied to the points
    offset: int
    count: int


@dataclass
class _MeshRead:
    part: _MeshPart
    positions: np.ndarray
    triangles: np.ndarray
    uvs: np.ndarray
    groups: list[tuple[int | None, Group]]
    influences: Influences
    group_table: dict | None


def _points_of(part: _MeshPart, time: Usd.TimeCode) -> np.ndarray:
    attr = part.mesh.GetPointsAttr()
    value = attr.Get(time)
    if value is None and attr.GetNumTimeSamples():
        value = attr.Get(Usd.TimeCode.EarliestTime())
    pts = np.asarray(value if value is not None else [], np.float64).reshape(-1, 3)
    out = pts @ part.to_model[:3, :3].T + part.to_model[:3, 3]
    return out


class _StageReader:
    def __init__(self, stage: Usd.Stage, path: Path, options: ReadOptions, report: Report,
                 base_dir: Path | None) -> None:
        self.stage = stage
        self.path = path
        self.options = options
        self.report = report
        # The numbers stay as the stage holds them; a Z-up stage is reported as scene
        # data (Scene.up_axis) and the conversion layer turns it, once.
        self.up_axis: Literal["y", "z"] = (
            "z" if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z else "y")
        self.up_fix = np.eye(4)
        layer_data = stage.GetRootLayer().customLayerData.get("mm3d2x")
        self.own = layer_data if isinstance(layer_data, dict) and "clips" in layer_data else None
        self.materials = MaterialReader(base_dir or path.parent, report, options.texture_dir)
        self.predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
        stage.SetEditTarget(stage.GetSessionLayer())

    # -- skeleton ----------------------------------------------------------------------

    def _choose_skeleton(self) -> tuple[UsdSkel.Cache, UsdSkel.Skeleton | None, dict[str, UsdSkel.SkinningQuery], Usd.Prim | None]:
        cache = UsdSkel.Cache()
        found: list[tuple[UsdSkel.Skeleton, list[UsdSkel.SkinningQuery], Usd.Prim]] = []
        for prim in self.stage.Traverse(self.predicate):
            if not prim.IsA(UsdSkel.Root):
                continue
            root = UsdSkel.Root(prim)
            cache.Populate(root, self.predicate)
            for binding in cache.ComputeSkelBindings(root, self.predicate):
                found.append((binding.GetSkeleton(), list(binding.GetSkinningTargets()), prim))
        skeletons = [p for p in self.stage.Traverse(self.predicate) if p.IsA(UsdSkel.Skeleton)]
        if not found and skeletons:
            found.append((UsdSkel.Skeleton(skeletons[0]), [], skeletons[0]))
        if not found:
            return cache, None, {}, None
        found.sort(key=lambda item: -len(item[1]))
        skeleton, targets, root_prim = found[0]
        dropped = {str(s.GetPath()) for s, _, _ in found[1:]} - {str(skeleton.GetPath())}
        dropped |= {str(p.GetPath()) for p in skeletons} - {str(skeleton.GetPath())}
        for path in sorted(dropped):
            self.report.warn("skeleton-extra-dropped", f"{path}: only one skeleton is kept")
        for t in targets:
            if t.HasBlendShapes():
                self.report.warn("blend-shapes-dropped", f"{t.GetPrim().GetPath()}: blend shapes dropped")
        return cache, skeleton, {str(t.GetPrim().GetPath()): t for t in targets}, root_prim

    # -- geometry ----------------------------------------------------------------------

    def read(self) -> Scene:
        """The whole scene (geometry, rig, materials, points, clips, metadata)."""
        cache, skeleton, skinned, _ = self._choose_skeleton()
        xcache = UsdGeom.XformCache(Usd.TimeCode.Default())
        skel = (read_skeleton(cache, skeleton, self.up_fix, xcache, self.report)
                if skeleton is not None else None)
        self._own_material_order()
        meshes = [m for m in (self._read_mesh(UsdGeom.Mesh(prim), skinned.get(str(prim.GetPath())),
                                              skel, xcache)
                              for prim in self.stage.Traverse(self.predicate) if prim.IsA(UsdGeom.Mesh))
                  if m is not None]
        self._report_dropped()
        scene = Scene()
        offset = tri_offset = 0
        groups: list[tuple[int | None, Group]] = []
        for m in meshes:
            m.part.offset = offset
            for own_index, group in m.groups:
                group.triangles = group.triangles + tri_offset
                groups.append((own_index, group))
            m.triangles += offset
            offset += m.part.count
            tri_offset += len(m.triangles)
        scene.positions = np.concatenate([m.positions for m in meshes]) if meshes else np.zeros((0, 3))
        scene.triangles = (np.concatenate([m.triangles for m in meshes]).astype(np.int64)
                           if meshes else np.zeros((0, 3), np.int64))
        scene.uvs = np.concatenate([m.uvs for m in meshes]) if meshes else np.zeros((0, 3, 2))
        scene.vertex_influences = _concat_influences([m.influences for m in meshes])
        table = next((m.group_table for m in meshes if m.group_table is not None), None)
        scene.groups = self._final_groups(groups, table)
        scene.materials = self.materials.materials
        scene.textures = self.materials.textures
        if skel is not None:
            scene.joints = skel.joints
        scene.points, scene.point_influences, point_prims = self._points(xcache)
        scene.name = self._model_name()
        scene.metadata = self._metadata()
        scene.source = SourceInfo(format="usd", version=_usd_version(self.stage), path=self.path)
        # Only an authored value declares a unit (USD's fallback, centimetres, is not
        # what files without one usually mean).
        if self.stage.HasAuthoredMetadata(UsdGeom.Tokens.metersPerUnit):
            scene.meters_per_unit = float(UsdGeom.GetStageMetersPerUnit(self.stage))
        scene.up_axis = self.up_axis
        self._clips(scene, skel, skeleton, [m.part for m in meshes], point_prims)
        return scene

    def _read_mesh(self, mesh: UsdGeom.Mesh, query: UsdSkel.SkinningQuery | None,
                   skel: SkeletonData | None, xcache: UsdGeom.XformCache) -> _MeshRead | None:
        """One mesh in model space, triangulated, with its groups and influences."""
        prim = mesh.GetPrim()
        if mesh.GetPurposeAttr().Get() == UsdGeom.Tokens.guide:
            return None
        if query is not None and skel is not None:
            to_model = skel.to_model @ gf_matrix(query.GetGeomBindTransform(Usd.TimeCode.Default()))
        else:
            to_model = self.up_fix @ gf_matrix(xcache.GetLocalToWorldTransform(prim))
            if skel is not None:
                self.report.info("mesh-unskinned", f"{prim.GetPath()}: not skinned; stays at rest")
        if self.own is None and mesh.GetPointsAttr().GetNumTimeSamples() > 1:
            self.report.warn("point-animation-dropped",
                             f"{prim.GetPath()}: time-sampled points dropped (first sample kept)")
        part = _MeshPart(mesh, to_model, 0, 0)
        pts = _points_of(part, Usd.TimeCode.Default())
        part.count = len(pts)
        counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get() or [], np.int64)
        indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get() or [], np.int64)
        if counts.sum() != len(indices) or (len(indices) and (indices.min() < 0 or indices.max() >= len(pts))):
            self.report.warn("mesh-invalid-dropped", f"{prim.GetPath()}: inconsistent topology; mesh dropped")
            return None
        corners, face_of_tri, kept = triangulate(counts, indices)
        if (~kept).any():
            self.report.warn("faces-degenerate-dropped",
                             f"{prim.GetPath()}: {int((~kept).sum())} faces with fewer than 3 corners dropped")
        if (counts > 3).any():
            self.report.info("polygons-triangulated", f"{prim.GetPath()}: polygons fan-triangulated")
        # Our winding is counter-clockwise in a right-handed frame; flip otherwise.
        if (mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded) != (np.linalg.det(to_model[:3, :3]) < 0):
            corners = corners[:, [0, 2, 1]]
        custom = prim.GetCustomDataByKey("mm3d2x")
        table = custom["groups"] if isinstance(custom, dict) and "groups" in custom else None
        return _MeshRead(
            part=part,
            positions=pts,
            triangles=indices[corners],
            uvs=corner_uvs(mesh, corners, face_of_tri, indices, self.report),
            groups=self._groups_of(mesh, face_of_tri, 0, len(counts), own=table is not None),
            influences=(read_influences(query, len(pts), skel, self.report)
                        if query is not None and skel is not None
                        else Influences.empty(len(pts))),
            group_table=table,
        )

    def _own_material_order(self) -> None:
        """Convert our own materials first, in their original index order."""
        own = []
        for prim in self.stage.Traverse(self.predicate):
            if prim.IsA(UsdShade.Material):
                custom = prim.GetCustomDataByKey("mm3d2x")
                if isinstance(custom, dict) and int(custom.get("index", -1)) >= 0:
                    own.append((int(custom["index"]), prim))
        for _, prim in sorted(own, key=lambda item: item[0]):
            self.materials.index_of(UsdShade.Material(prim))

    def _groups_of(self, mesh: UsdGeom.Mesh, face_of_tri: np.ndarray, tri_offset: int,
                   face_count: int, *, own: bool) -> list[tuple[int | None, Group]]:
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
            material = self.materials.index_of(
                UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()[0])
            out.append((None if own_index is None else int(own_index),
                        Group(prim.GetDisplayName() or prim.GetName(), tris, material=material)))
        rest = np.nonzero(owner[face_of_tri] < 0)[0] + tri_offset
        if not own and len(rest):
            bound = binding.ComputeBoundMaterial()[0]
            material = self.materials.index_of(bound) if bound else None
            if material is not None or subsets:
                name = mesh.GetPrim().GetDisplayName() or mesh.GetPrim().GetName()
                out.append((None, Group(name, rest, material=material)))
        return out

    def _final_groups(self, groups: list[tuple[int | None, Group]], table) -> list[Group]:  # type: ignore[no-untyped-def]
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
            group.material = material if 0 <= material < len(self.materials.materials) else None
            group.smoothness = int(entry["smoothness"])
            group.smooth_angle = int(entry["smoothAngle"])
            group.triangles = np.asarray(group.triangles, np.int64)
            out.append(group)
        return out

    def _report_dropped(self) -> None:
        kinds = Counter(p.GetTypeName() for p in self.stage.Traverse(self.predicate)
                        if str(p.GetTypeName()) not in _KNOWN_TYPES)
        for type_name, count in sorted(kinds.items()):
            self.report.info("content-dropped", f"{count} {type_name} prim(s) dropped")
        self.report.info("normals-recomputed", "normals are not read; they are recomputed")

    # -- points, names, metadata ---------------------------------------------------------

    def _points(self, xcache: UsdGeom.XformCache) -> tuple[list[Point], Influences, list[Usd.Prim]]:
        found: list[tuple[int, Usd.Prim, dict[str, Any]]] = []
        for prim in self.stage.Traverse(self.predicate):
            custom = prim.GetCustomDataByKey("mm3d2x")
            if prim.IsA(UsdGeom.Xform) and isinstance(custom, dict) and "influenceJoints" in custom:
                found.append((int(custom.get("index", len(found))), prim, custom))
        found.sort(key=lambda item: item[0])
        points = []
        infl = Influences.empty(len(found))
        for i, (_, prim, custom) in enumerate(found):
            world = self._prim_world(prim, xcache)
            rotation = np.array(custom["rotation"], np.float64) if "rotation" in custom else \
                matrix_to_euler_exact(world[:3, :3])
            points.append(Point(str(custom.get("name", prim.GetName())), rotation, world[:3, 3].copy()))
            infl.joints[i] = np.asarray(custom["influenceJoints"], np.int64)[:4]
            infl.kinds[i] = np.asarray(custom.get("influenceKinds", [0] * 4), np.int64)[:4]
            infl.weights[i] = np.asarray(custom["influenceWeights"], np.float64)[:4]
        return points, infl, [p for _, p, _ in found]

    def _prim_world(self, prim: Usd.Prim, xcache: UsdGeom.XformCache) -> np.ndarray:
        world, _ = rigid_part(self.up_fix @ gf_matrix(xcache.GetLocalToWorldTransform(prim)))
        return world

    def _model_name(self) -> str:
        if self.own is not None and "modelName" in self.own:
            return str(self.own["modelName"])
        prim = self.stage.GetDefaultPrim()
        if prim:
            return prim.GetDisplayName() or prim.GetName()
        return self.path.stem

    def _metadata(self) -> list[tuple[str, str]]:
        if self.own is None:
            return []
        table = self.own.get("metadata", {})
        return [(str(table[k][0]), str(table[k][1])) for k in sorted(table) if len(table[k]) == 2]

    # -- clips ---------------------------------------------------------------------------

    def _clips(self, scene: Scene, skel: SkeletonData | None, skeleton: UsdSkel.Skeleton | None,
               parts: list[_MeshPart], point_prims: list[Usd.Prim]) -> None:
        tcps = self.stage.GetTimeCodesPerSecond()
        parents = anim.joint_parents(scene) if scene.joints else np.zeros(0, np.int64)
        if self.own is None:
            self._foreign_clip(scene, skel, parents, tcps)
            return
        table = self.own["clips"]

        def order(cid: str) -> tuple[int, int]:
            kind, _, index = cid.rpartition("_")
            return (0 if kind == "skeletal" else 1, int(index) if index.isdigit() else 0)

        variant_owner = self._variant_owner()
        for cid in sorted(table, key=order):
            entry = table[cid]
            if "variant" in entry and variant_owner is not None:
                variant_owner.GetVariantSets().GetVariantSet("clip").SetVariantSelection(str(entry["variant"]))
                if skel is not None and skeleton is not None:
                    skel.query = UsdSkel.Cache().GetSkelQuery(skeleton)
            if "animation" in entry and skel is not None and skeleton is not None:
                self._bind_in_session(skeleton, str(entry["animation"]))
                skel.query = UsdSkel.Cache().GetSkelQuery(skeleton)
            fps = float(entry["fps"])
            count = int(entry.get("frameCount", round((entry["endTimeCode"] - entry["startTimeCode"]) / tcps * fps)))
            codes = float(entry["startTimeCode"]) + np.arange(count) / fps * tcps
            loop = bool(entry.get("effectiveLoop", entry.get("loop", False)))
            name = str(entry["name"])
            if entry["kind"] == "skeletal":
                keys = {}
                if skel is not None and count:
                    keys = keys_from_transforms(scene.joints, parents, skel.rest_local,
                                                model_joint_transforms(skel, codes))
                scene.skeletal_clips.append(SkeletalClip(name, fps, count, loop, keys))
            else:
                positions = np.stack([np.concatenate([_points_of(p, Usd.TimeCode(c)) for p in parts])
                                      if parts else np.zeros((0, 3)) for c in codes.tolist()]) \
                    if count else np.zeros((0, scene.vertex_count, 3))
                rot = np.zeros((count, len(point_prims), 3))
                pos = np.zeros((count, len(point_prims), 3))
                for f, c in enumerate(codes.tolist()):
                    xc = UsdGeom.XformCache(Usd.TimeCode(c))
                    for pi, prim in enumerate(point_prims):
                        world = self._prim_world(prim, xc)
                        rot[f, pi] = matrix_to_euler_exact(world[:3, :3])
                        pos[f, pi] = world[:3, 3]
                scene.frame_clips.append(FrameClip(name, fps, count, loop,
                                                   positions.astype(np.float32), rot, pos))

    def _bind_in_session(self, skeleton: UsdSkel.Skeleton, animation: str) -> None:
        """Bind a clip's own SkelAnimation (per-prim layout) in the session layer only."""
        if not Sdf.Path.IsValidPathString(animation):
            raise FormatError(f"bad clip animation path {animation!r}",
                                 section="customLayerData")
        with Usd.EditContext(self.stage, self.stage.GetSessionLayer()):
            UsdSkel.BindingAPI(skeleton.GetPrim()).CreateAnimationSourceRel().SetTargets(
                [Sdf.Path(animation)])

    def _variant_owner(self) -> Usd.Prim | None:
        for prim in self.stage.Traverse(self.predicate):
            if prim.GetVariantSets().HasVariantSet("clip"):
                return prim
        return None

    def _foreign_clip(self, scene: Scene, skel: SkeletonData | None, parents: np.ndarray,
                      tcps: float) -> None:
        if skel is None:
            return
        query = skel.query.GetAnimQuery()
        if not query or not query.GetPrim():
            return
        samples = list(query.GetJointTransformTimeSamples())
        if len(samples) < 2:
            return
        start, end = float(min(samples)), float(max(samples))
        fps = float(self.options.fps)
        count, times = anim.inverse.resample_grid((end - start) / tcps, fps)
        codes = np.minimum(start + times * tcps, end)
        keys = keys_from_transforms(scene.joints, parents, skel.rest_local,
                                    model_joint_transforms(skel, codes))
        name = query.GetPrim().GetDisplayName() or query.GetPrim().GetName()
        scene.skeletal_clips.append(SkeletalClip(name, fps, count, False, keys))
        self.report.info("animation-resampled",
                         f"{query.GetPrim().GetPath()}: resampled at {fps:g} fps ({count} frames, "
                         f"time codes {start:g}–{end:g})")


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


def _read_path(path: Path, *, options: ReadOptions, report: Report, base_dir: Path | None) -> Scene:
    stage = _open(path)
    try:
        return _StageReader(stage, path, options, report, base_dir).read()
    except Tf.ErrorException as exc:
        raise FormatError(f"USD error while reading: {str(exc).strip().splitlines()[-1]}",
                          file=str(path)) from exc
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        # Malformed data in a place the reader relies on (e.g. a damaged clip table).
        raise FormatError(f"unexpected content ({type(exc).__name__}: {exc})", file=str(path)) from exc
