"""The scene invariants every writer relies on, checked once before writing, with one
policy per case whatever the output format:

=========================================  =======================================
case                                       policy
=========================================  =======================================
positions / triangles not (N, 3)           error (:class:`~mm3d2x.report.OutputError`)
triangle vertex index out of range         error
group triangle index out of range          error
group names a missing material             repaired: group drawn without material
material names a missing texture           repaired: material without texture
NaN / inf anywhere a writer reads numbers  repaired: written as 0
influence on a missing joint               repaired: influence dropped
frame clip not holding every vertex        repaired: clip dropped
keys for a missing joint                   repaired: those keys dropped
=========================================  =======================================

Repairs happen on a copy and each is one warning in the report; the caller's scene is
never changed.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Iterator

import numpy as np

from ..report import OutputError, Report
from ..scene import Influences, KeyTrack, Scene


def check_scene(scene: Scene, report: Report) -> Scene:
    """``scene`` when it holds every invariant, else a repaired copy (see the module
    table); raises :class:`OutputError` for what cannot be repaired."""
    _check_indices(scene)
    out = copy.copy(scene)
    _missing_references(out, report)
    _missing_joints(out, report)
    _frame_clip_shapes(out, report)
    out = _finite(out, report)
    return out


def _check_indices(scene: Scene) -> None:
    pos, tris = np.asarray(scene.positions), np.asarray(scene.triangles)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise OutputError(f"positions have shape {pos.shape}, not (V, 3)", section="vertices")
    if tris.ndim != 2 or tris.shape[1] != 3:
        raise OutputError(f"triangles have shape {tris.shape}, not (T, 3)", section="triangles")
    if tris.size and (tris.min() < 0 or tris.max() >= scene.vertex_count):
        bad = int(((tris < 0) | (tris >= scene.vertex_count)).any(axis=1).sum())
        raise OutputError(f"{bad} triangle(s) reference a vertex that does not exist "
                          f"({scene.vertex_count} vertices)", section="triangles")
    for group in scene.groups:
        t = np.asarray(group.triangles)
        if t.size and (t.min() < 0 or t.max() >= scene.triangle_count):
            raise OutputError(f"group {group.name!r} lists a triangle that does not exist "
                              f"({scene.triangle_count} triangles)", section="groups")


def _missing_references(out: Scene, report: Report) -> None:
    groups = []
    for group in out.groups:
        if group.material is not None and not 0 <= group.material < len(out.materials):
            report.warn("group-material-missing", f"group {group.name!r} names missing "
                        f"material {group.material}; drawn without material")
            group = dataclasses.replace(group, material=None)
        groups.append(group)
    out.groups = groups
    materials = []
    for material in out.materials:
        if material.texture is not None and not 0 <= material.texture < len(out.textures):
            report.warn("texture-index-out-of-range", f"material {material.name!r} names missing "
                        f"texture {material.texture}; written without texture")
            material = dataclasses.replace(material, texture=None)
        materials.append(material)
    out.materials = materials


def _drop_missing(infl: Influences, joint_count: int) -> tuple[Influences, int]:
    joints = np.asarray(infl.joints)
    bad = (joints >= joint_count) | (joints < -1)
    if not bad.any():
        return infl, 0
    weights = np.where(bad, 0.0, infl.weights)
    return Influences(np.where(bad, -1, joints), np.asarray(infl.kinds), weights), int(bad.sum())


def _missing_joints(out: Scene, report: Report) -> None:
    count = len(out.joints)
    dropped = 0
    if len(out.vertex_influences):
        out.vertex_influences, n = _drop_missing(out.vertex_influences, count)
        dropped += n
    if len(out.point_influences):
        out.point_influences, n = _drop_missing(out.point_influences, count)
        dropped += n
    if dropped:
        report.warn("influence-out-of-range", f"{dropped} influence(s) on joints that do not "
                    f"exist ({count} joints) dropped")
    clips = []
    for clip in out.skeletal_clips:
        missing = sorted(j for j in clip.keys if not 0 <= j < count)
        if missing:
            report.warn("keyframe-joint-out-of-range", f"skeletal clip {clip.name!r}: keys for joint(s) "
                        f"{missing} that do not exist dropped")
            clip = dataclasses.replace(clip, keys={j: k for j, k in clip.keys.items()
                                                   if 0 <= j < count})
        clips.append(clip)
    out.skeletal_clips = clips


def _frame_clip_shapes(out: Scene, report: Report) -> None:
    kept = []
    for clip in out.frame_clips:
        shape = np.asarray(clip.positions).shape
        empty = len(shape) >= 1 and shape[0] == 0
        if not empty and (len(shape) != 3 or shape[1:] != (out.vertex_count, 3)):
            report.warn("frame-clip-incomplete", f"frame clip {clip.name!r} does not hold "
                        "every vertex; not written")
            continue
        kept.append(clip)
    out.frame_clips = kept


def _clean(values: np.ndarray, counter: list[int]) -> np.ndarray:
    arr = np.asarray(values)
    if arr.dtype.kind != "f":
        return arr
    bad = ~np.isfinite(arr)
    if not bad.any():
        return arr
    counter[0] += int(bad.sum())
    return np.where(bad, 0, arr).astype(arr.dtype)


def _float_arrays(scene: Scene) -> Iterator[object]:
    """Every number array :func:`_finite` cleans."""
    yield scene.positions
    yield scene.uvs
    for j in scene.joints:
        yield j.rotation
        yield j.translation
    for p in scene.points:
        yield p.rotation
        yield p.position
    for c in scene.skeletal_clips:
        for k in c.keys.values():
            for track in vars(k).values():
                if isinstance(track, KeyTrack):
                    yield track.values
    for f in scene.frame_clips:
        yield f.positions
        yield f.point_rotations
        yield f.point_positions
    for name in ("vertex_influences", "point_influences"):
        infl = getattr(scene, name)
        if len(infl):
            yield infl.weights


def _all_finite(scene: Scene) -> bool:
    small: list[np.ndarray] = []  # key tracks and the like: checked together
    for values in _float_arrays(scene):
        arr = np.asarray(values)
        if arr.dtype.kind != "f":
            continue
        if arr.size > 1024:
            if not np.isfinite(arr).all():
                return False
        else:
            small.append(arr.ravel())
    return not small or bool(np.isfinite(np.concatenate(small)).all())


def _finite(scene: Scene, report: Report) -> Scene:
    # The repaired copy is built only when something needs repair (the common case
    # has nothing to zero, and rebuilding every key track costs more than checking).
    if _all_finite(scene):
        return scene
    counter = [0]
    out = copy.copy(scene)
    out.positions = _clean(scene.positions, counter)
    out.uvs = _clean(scene.uvs, counter)
    out.joints = [dataclasses.replace(j, rotation=_clean(j.rotation, counter),
                                      translation=_clean(j.translation, counter))
                  for j in scene.joints]
    out.points = [dataclasses.replace(p, rotation=_clean(p.rotation, counter),
                                      position=_clean(p.position, counter))
                  for p in scene.points]
    out.skeletal_clips = [
        dataclasses.replace(c, keys={
            j: dataclasses.replace(k, **{
                name: dataclasses.replace(track, values=_clean(track.values, counter))
                for name, track in vars(k).items() if isinstance(track, KeyTrack)})
            for j, k in c.keys.items()})
        for c in scene.skeletal_clips]
    out.frame_clips = [dataclasses.replace(
        c, positions=_clean(c.positions, counter),
        point_rotations=_clean(c.point_rotations, counter),
        point_positions=_clean(c.point_positions, counter)) for c in scene.frame_clips]
    for name in ("vertex_influences", "point_influences"):
        infl = getattr(scene, name)
        if len(infl):
            setattr(out, name, dataclasses.replace(infl, weights=_clean(infl.weights, counter)))
    if counter[0] == 0:
        return scene
    report.warn("non-finite-zeroed",
                f"{counter[0]} non-finite number(s) (NaN/inf) in the scene written as 0")
    return out
