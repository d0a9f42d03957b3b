"""Turning a Z-up scene into the scene graph's Y-up convention, exactly.

The turn is −90° about X: ``(x, y, z) → (x, z, −y)``, so +Z becomes +Y and a model
facing −Y (the usual Z-up forward) faces +Z. It is a signed permutation of the axes,
so positions turn without rounding. Joints turn at their roots only (children are
relative to their parents, and keys are deltas in each joint's own frame); points turn
in model space, rest pose and every stored frame alike.
"""

from __future__ import annotations

import copy
from typing import Literal

import numpy as np

from .anim.rotations import euler_to_matrix, matrix_to_euler_exact
from .anim.skeleton import joint_parents
from .report import Report
from .scene import FrameClip, JointKeys, Scene

UpAxis = Literal["y", "z"]

#: Rotation taking Z-up coordinates to Y-up ones (model space, column vectors).
Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def _turn_points(values: np.ndarray, turn: np.ndarray) -> np.ndarray:
    """(..., 3) positions turned; the signed permutation keeps them exact."""
    v = np.asarray(values)
    return (v @ turn.T).astype(v.dtype, copy=False)


def _turn_eulers(angles: np.ndarray, turn: np.ndarray) -> np.ndarray:
    """(..., 3) Euler rotations ``R`` → the Euler angles of ``turn · R``."""
    a = np.asarray(angles, dtype=np.float64)
    if a.size == 0:
        return a.copy()
    return matrix_to_euler_exact(turn @ euler_to_matrix(a))


def _turn_keys(keys: JointKeys, turn: np.ndarray) -> None:
    """Absolute (model-space) keys of a point, turned in place."""
    if len(keys.translation):
        keys.translation.values = _turn_points(keys.translation.values, turn)
    if len(keys.rotation):
        keys.rotation.values = _turn_eulers(keys.rotation.values, turn)


def _turn_frame_clip(clip: FrameClip, turn: np.ndarray) -> None:
    clip.positions = _turn_points(clip.positions, turn)
    if np.size(clip.point_positions):
        clip.point_positions = _turn_points(clip.point_positions, turn)
        clip.point_rotations = _turn_eulers(clip.point_rotations, turn)
    for keys in (clip.point_keys or {}).values():
        _turn_keys(keys, turn)


def turned(scene: Scene, turn: np.ndarray) -> Scene:
    """A copy of ``scene`` with the model-space rotation ``turn`` (3×3) applied to
    everything placed in model space: vertices (rest and every frame), root joints,
    points (rest, per frame and keys), editor projections. The caller's scene is
    unchanged."""
    out = copy.deepcopy(scene)
    out.positions = _turn_points(out.positions, turn)
    parents = joint_parents(out) if out.joints else np.zeros(0, np.int64)
    for index in np.flatnonzero(parents < 0):
        joint = out.joints[int(index)]
        joint.translation = _turn_points(np.asarray(joint.translation, np.float64), turn)
        joint.rotation = _turn_eulers(joint.rotation, turn)
    for point in out.points:
        point.position = _turn_points(np.asarray(point.position, np.float64), turn)
        point.rotation = _turn_eulers(point.rotation, turn)
    frame_clips = list(out.frame_clips)
    frame_clips += [c.morph for c in out.skeletal_clips if c.morph is not None]
    for clip in frame_clips:
        _turn_frame_clip(clip, turn)
    for proj in out.editor.projections:
        proj.position = _turn_points(proj.position, turn)
        proj.up = _turn_points(proj.up, turn)
        proj.seam = _turn_points(proj.seam, turn)
    return out


def z_up_to_y_up(scene: Scene) -> Scene:
    """A copy of a Z-up ``scene`` standing in the Y-up convention (``up_axis`` "y")."""
    out = turned(scene, Z_UP_TO_Y_UP)
    out.up_axis = "y"
    return out


def stand_up(scene: Scene, up_axis: str, report: Report) -> Scene:
    """The scene in the Y-up convention: ``up_axis`` ``"auto"`` follows what the source
    declares (:attr:`~mm3d2x.scene.Scene.up_axis`), ``"z"`` turns it once whatever it
    declares, ``"y"`` keeps the numbers. Reported when it turns."""
    source = scene.up_axis if up_axis == "auto" else up_axis
    if source == "z":
        why = "the file declares Z-up" if up_axis == "auto" else "--up-axis z"
        report.info("up-axis-z", f"the model is Z-up ({why}); turned to Y-up")
        return z_up_to_y_up(scene)
    if scene.up_axis != "y":
        out = copy.copy(scene)
        out.up_axis = "y"
        return out
    return scene
