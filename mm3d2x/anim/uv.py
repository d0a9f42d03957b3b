"""Texture-coordinate animations (MM3D2020 §7): the 2-D texture matrix at a time.

Keys follow the per-key rules of :mod:`mm3d2x.anim.keyed` per channel (rotation,
scale, translation; rest values 0, 1, 0). The clock is the playing clip's, in seconds,
times the animation's own fps, always taken modulo its length, as the fork does.
"""

from __future__ import annotations

import numpy as np

from ..scene import UvAnimation, UvTrack
from .keyed import DenseTracks, evaluate_dense


def _channel(track: UvTrack, t: np.ndarray, length: float, wrap: bool, rest: float
             ) -> np.ndarray:
    width = 1 if track.values.ndim < 2 else max(int(track.values.shape[-1]), 1)
    if len(track) == 0:
        return np.full((t.size, width), rest)
    values = np.asarray(track.values, np.float64).reshape(len(track), 1, width)
    modes = np.asarray(track.interpolation, np.int8).reshape(len(track), 1)
    dense = DenseTracks(np.asarray(track.times, np.float64), values, modes,
                        np.full((1, width), rest))
    return evaluate_dense(dense, t, length, wrap)[:, 0]


def uv_channels(animation: UvAnimation, times: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rotation (n,) radians, scale (n, 2) and translation (n, 2) at ``times`` seconds."""
    t = np.asarray(times, dtype=np.float64).reshape(-1) * float(animation.fps)
    length = float(animation.length)
    if np.isfinite(length) and length > 0.0:
        t = np.mod(t, length)
    wrap = bool(animation.loop)
    angle = _channel(animation.rotation, t, length, wrap, 0.0)[:, 0]
    scale = _channel(animation.scale, t, length, wrap, 1.0)
    move = _channel(animation.translation, t, length, wrap, 0.0)
    return angle, scale, move


def uv_matrices(animation: UvAnimation, times: np.ndarray) -> np.ndarray:
    """(n, 2, 3) texture matrices at ``times`` seconds: ``(s, t) → M · (s, t, 1)``.

    As the fork builds it (row 0 ``[cos·su, −sin·sv, tu]``, row 1
    ``[sin, cos·sv, tv]``): a rotation, then a scale, then a translation.
    """
    angle, scale, move = uv_channels(animation, times)
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros((angle.size, 2, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 0, 2] = c * scale[:, 0], -s * scale[:, 1], move[:, 0]
    out[:, 1, 0], out[:, 1, 1], out[:, 1, 2] = s, c * scale[:, 1], move[:, 1]
    return out


def animated_uvs(uvs: np.ndarray, triangles_of_groups: np.ndarray, animation: UvAnimation,
                 t: float) -> np.ndarray:
    """(T, 3, 2) corner coordinates with ``animation`` applied at ``t`` seconds to the
    triangles ``triangles_of_groups`` (the others unchanged)."""
    out = np.array(uvs, dtype=np.float64, copy=True)
    m = uv_matrices(animation, np.array([t]))[0]
    tris = np.asarray(triangles_of_groups, dtype=np.int64)
    st = out[tris]
    out[tris] = st @ m[:, :2].T + m[:, 2]
    return out
