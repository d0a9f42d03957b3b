"""The inverse of evaluation, for readers of formats that store poses rather than MM3D
keys (glTF, USD): world or local joint matrices → MM3D rotation / translation keys, and
the one frame grid a foreign clip is resampled on.

Resampling grid: a clip lasting ``d`` seconds read at ``fps`` becomes frames
``k = 0 … n−1`` sampled at ``k / fps``, with one more sample at the clip's end when the
end is not on the grid: ``n = ceil(d·fps) + 1`` (a ``d·fps`` within 1e-6 of a whole
number counts as that number), the last frame holding the pose at ``d``. Both ends are
therefore always sampled.
"""

from __future__ import annotations

import math

import numpy as np

from ..scene import JointKeys, KeyTrack
from .rotations import matrix_to_euler_exact, rigid_inverse

#: A track whose values all stay within this of zero (rotation in radians; translation
#: relative to the skeleton size, at least 1) is left out: it equals the rest pose.
CONSTANT_TRACK_TOLERANCE = 1e-9
#: How close ``d·fps`` must be to a whole number to count as one.
GRID_SNAP = 1e-6


def resample_grid(duration: float, fps: float) -> tuple[int, np.ndarray]:
    """Frame count and sample times (seconds from the clip start) of a foreign clip of
    ``duration`` seconds resampled at ``fps`` (see the module docs)."""
    frames = max(float(duration), 0.0) * float(fps)
    whole = round(frames)
    intervals = whole if abs(frames - whole) <= GRID_SNAP else math.ceil(frames)
    count = int(intervals) + 1
    return count, np.minimum(np.arange(count) / float(fps), max(float(duration), 0.0))


def local_from_world(world: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(..., J, 4, 4) rigid model-space joint matrices → parent-relative ones."""
    world = np.asarray(world, np.float64)
    parents = np.asarray(parents, np.int64)
    parent_world = np.where((parents >= 0)[:, None, None],
                            world[..., np.clip(parents, 0, None), :, :], np.eye(4))
    return rigid_inverse(parent_world) @ world


def keys_from_local(local: np.ndarray, rest_local: np.ndarray, *,
                    size: float = 1.0) -> dict[int, JointKeys]:
    """MM3D keys at frames 0…n−1 reproducing the (n, J, 4, 4) parent-relative joint
    matrices ``local`` over the rest ones (MM3D keys are deltas: ``local = rest · key``).
    Tracks that stay at rest are left out; ``size`` scales the translation tolerance."""
    local = np.asarray(local, np.float64)
    n = local.shape[0]
    key = rigid_inverse(np.asarray(rest_local, np.float64))[None] @ local
    euler = matrix_to_euler_exact(key[..., :3, :3])
    trans = key[..., :3, 3]
    frames = np.arange(n, dtype=np.int64)
    keys: dict[int, JointKeys] = {}
    if n == 0:
        return keys
    moving_r = np.abs(euler).max(axis=(0, 2)) > CONSTANT_TRACK_TOLERANCE
    moving_t = np.abs(trans).max(axis=(0, 2)) > CONSTANT_TRACK_TOLERANCE * max(1.0, size)
    for j in np.flatnonzero(moving_r | moving_t).tolist():
        jk = JointKeys()
        if moving_r[j]:
            jk.rotation = KeyTrack(frames.copy(), euler[:, j].copy())
        if moving_t[j]:
            jk.translation = KeyTrack(frames.copy(), trans[:, j].copy())
        keys[int(j)] = jk
    return keys


def keys_from_world(world: np.ndarray, parents: np.ndarray, rest_local: np.ndarray, *,
                    size: float = 1.0) -> dict[int, JointKeys]:
    """MM3D keys reproducing (n, J, 4, 4) rigid model-space joint matrices."""
    return keys_from_local(local_from_world(world, parents), rest_local, size=size)
