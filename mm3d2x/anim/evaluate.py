"""Posed geometry of a scene under any clip at one time (what the editor draws)."""

from __future__ import annotations

import numpy as np

from ..report import UsageError
from ..scene import Clip, FrameClip, Playback, Scene
from .frames import (
    frame_index,
    frame_point_matrices,
    frame_positions,
    per_key_frame_positions,
    per_key_point_matrices,
)
from .pose import skeletal_world_matrices
from .skinning import pose_points, rest_point_matrices, skin_positions


def _resolve(scene: Scene, clip: str | Clip) -> Clip:
    try:
        return scene.find_clip(clip)[1]
    except KeyError as exc:
        if isinstance(clip, str):
            raise UsageError(str(exc.args[0])) from exc
        return clip  # a clip object not stored in the scene is still usable


def vertex_positions(
    scene: Scene, clip: str | Clip, t: float, *, legacy_loop: bool = True
) -> np.ndarray:
    """The scene's vertices (V, 3) posed by a clip at ``t`` seconds, as the program
    draws them. ``clip``: an id, a clip object, a name, ``skeletal:NAME``/``frame:NAME``."""
    c = _resolve(scene, clip)
    if isinstance(c, FrameClip):
        return _frame_vertices(scene, c, t, legacy_loop)
    world = skeletal_world_matrices(scene, c, np.array([t]), legacy_loop=legacy_loop)[0]
    if c.morph is not None:  # morphed first, then skinned
        return skin_positions(scene, world, _frame_vertices(scene, c.morph, t, legacy_loop))
    return skin_positions(scene, world)


def _frame_vertices(scene: Scene, c: FrameClip, t: float, legacy_loop: bool) -> np.ndarray:
    if c.playback is Playback.PER_KEY:
        return per_key_frame_positions(scene, c, np.array([t]), legacy_loop=legacy_loop)[0]
    f = frame_index(scene, c, t, legacy_loop=legacy_loop)
    if f is None or f >= c.positions.shape[0]:
        return np.asarray(scene.positions, dtype=np.float64).copy()
    return frame_positions(c, f).copy()


def point_transforms(
    scene: Scene, clip: str | Clip, t: float, *, legacy_loop: bool = True
) -> np.ndarray:
    """(P, 4, 4) point transforms under a clip at ``t`` seconds."""
    c = _resolve(scene, clip)
    if isinstance(c, FrameClip):
        if c.playback is Playback.PER_KEY:
            return per_key_point_matrices(scene, c, t, legacy_loop=legacy_loop)
        f = frame_index(scene, c, t, legacy_loop=legacy_loop)
        return rest_point_matrices(scene) if f is None else frame_point_matrices(scene, c, f)
    world = skeletal_world_matrices(scene, c, np.array([t]), legacy_loop=legacy_loop)[0]
    if c.morph is not None:  # keyed first, then skinned
        keyed = per_key_point_matrices(scene, c.morph, t, legacy_loop=legacy_loop)
        return pose_points(scene, world, base=keyed)
    return pose_points(scene, world)
