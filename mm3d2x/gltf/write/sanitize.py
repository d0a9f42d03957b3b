"""Non-finite numbers (damaged sources) cannot be written to glTF: replace them by 0
in a copy of the scene and say how many there were."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np

from ...report import Report
from ...scene import JointKeys, KeyTrack, Scene


def _clean(values: np.ndarray, counter: list[int]) -> np.ndarray:
    arr = np.asarray(values)
    if arr.dtype.kind != "f":
        return arr
    bad = ~np.isfinite(arr)
    if not bad.any():
        return arr
    counter[0] += int(bad.sum())
    return np.where(bad, 0, arr).astype(arr.dtype)


def finite_scene(scene: Scene, report: Report) -> Scene:
    """The scene itself when every exported number is finite, else a cleaned copy."""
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
            j: JointKeys(KeyTrack(k.rotation.frames, _clean(k.rotation.values, counter)),
                         KeyTrack(k.translation.frames, _clean(k.translation.values, counter)))
            for j, k in c.keys.items()})
        for c in scene.skeletal_clips]
    out.frame_clips = [dataclasses.replace(
        c, positions=_clean(c.positions, counter),
        point_rotations=_clean(c.point_rotations, counter),
        point_positions=_clean(c.point_positions, counter)) for c in scene.frame_clips]
    if counter[0] == 0:
        return scene
    report.warn("non-finite-zeroed",
                f"{counter[0]} non-finite number(s) (NaN/inf) in the scene written as 0")
    return out
