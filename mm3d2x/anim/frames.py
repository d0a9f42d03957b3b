"""Frame (vertex) clips (spec section 7): which frame shows at t, its normals, its points."""

from __future__ import annotations

import numpy as np

from ..normals import frame_vertex_normals as normals_of
from ..report import UsageError
from ..scene import FrameClip, Scene
from .clips import clip_fps, effective_loop
from .rotations import euler_matrix4
from .skinning import rest_point_matrices

#: Bias (in frames) so that t = f/fps lands on frame f in frame clips.
FRAME_EPSILON = 1e-4


def frame_indices(
    scene: Scene, clip: FrameClip, times: np.ndarray, *, legacy_loop: bool = True
) -> np.ndarray:
    """Vectorised :func:`frame_index`: (n,) int64 frames, −1 when the clip is empty."""
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    count = int(clip.frame_count)
    if count <= 0:
        return np.full(t.shape, -1, dtype=np.int64)
    # t ≥ F·spf wraps (looping) or holds the last frame; the bias makes f/fps → f.
    shown = np.floor(t * clip_fps(clip) + FRAME_EPSILON)
    if effective_loop(scene, clip, legacy_loop=legacy_loop):
        shown = np.mod(shown, count)
    else:
        shown = np.clip(shown, 0, count - 1)
    return shown.astype(np.int64)


def frame_index(
    scene: Scene, clip: FrameClip, t: float, *, legacy_loop: bool = True
) -> int | None:
    """Frame shown at t: ``floor(t·fps + 1e-4)`` with the frame wrap rule; None when
    the clip has no frames. Past the end of a non-looping clip the last frame holds."""
    f = int(frame_indices(scene, clip, np.array([t]), legacy_loop=legacy_loop)[0])
    return None if f < 0 else f


def frame_positions(clip: FrameClip, frame: int) -> np.ndarray:
    """(V, 3) float64 vertex positions of one frame."""
    count = int(np.shape(clip.positions)[0])
    if not 0 <= int(frame) < count:
        raise UsageError(f"frame {frame} is outside frame clip {clip.name!r} "
                         f"({count} frames stored)")
    return np.asarray(clip.positions[int(frame)], dtype=np.float64)


def frame_vertex_normals(scene: Scene, clip: FrameClip, frame: int) -> np.ndarray:
    """(V, 3) per-vertex normals of one frame as the program computes them (spec 7):
    the unweighted, normalised sum of the flat normals of the triangles using it."""
    return normals_of(frame_positions(clip, frame), np.asarray(scene.triangles, dtype=np.int64))


def frame_point_matrices(scene: Scene, clip: FrameClip, frame: int) -> np.ndarray:
    """(P, 4, 4) point transforms stored for one frame (points without stored data for
    that frame keep their rest pose)."""
    rest = rest_point_matrices(scene)
    rot = np.asarray(clip.point_rotations, dtype=np.float64)
    pos = np.asarray(clip.point_positions, dtype=np.float64)
    p = rest.shape[0]
    if not (rot.ndim == 3 and pos.shape == rot.shape and 0 <= frame < rot.shape[0]):
        return rest
    stored = min(p, rot.shape[1])
    out = rest.copy()
    out[:stored] = euler_matrix4(rot[frame, :stored], pos[frame, :stored])
    return out
