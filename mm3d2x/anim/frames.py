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


def frame_range_vertex_normals(scene: Scene, clip: FrameClip, start: int,
                               stop: int) -> np.ndarray:
    """(stop − start, V, 3) :func:`frame_vertex_normals` of the frames start … stop−1,
    computed together (the same values, frame by frame)."""
    count = int(np.shape(clip.positions)[0])
    if not 0 <= int(start) <= int(stop) <= count:
        raise UsageError(f"frames {start}…{stop - 1} are outside frame clip {clip.name!r} "
                         f"({count} frames stored)")
    frames = np.asarray(clip.positions[int(start):int(stop)], dtype=np.float64)
    return normals_of(frames, np.asarray(scene.triangles, dtype=np.int64))


def frame_point_matrices(scene: Scene, clip: FrameClip, frame: int) -> np.ndarray:
    """(P, 4, 4) point transforms stored for one frame (points without stored data for
    that frame keep their rest pose)."""
    return frames_point_matrices(scene, clip, np.array([int(frame)]))[0]


def frames_point_matrices(scene: Scene, clip: FrameClip, frames: np.ndarray) -> np.ndarray:
    """(n, P, 4, 4) :func:`frame_point_matrices` of n frames at once."""
    shown = np.asarray(frames, dtype=np.int64).reshape(-1)
    if not scene.points:
        return np.zeros((shown.shape[0], 0, 4, 4), dtype=np.float64)
    rest = rest_point_matrices(scene)
    out = np.repeat(rest[None], shown.shape[0], axis=0)
    rot = np.asarray(clip.point_rotations, dtype=np.float64)
    pos = np.asarray(clip.point_positions, dtype=np.float64)
    if not (rot.ndim == 3 and pos.shape == rot.shape):
        return out
    stored = min(rest.shape[0], rot.shape[1])
    have = np.flatnonzero((shown >= 0) & (shown < rot.shape[0]))
    if stored and have.size:
        f = shown[have]
        out[have, :stored] = euler_matrix4(rot[f, :stored], pos[f, :stored])
    return out


def per_key_frame_positions(scene: Scene, clip: FrameClip, times: np.ndarray, *,
                            legacy_loop: bool = True) -> np.ndarray:
    """(n, V, 3) vertices of a :attr:`~mm3d2x.scene.Playback.PER_KEY` frame clip at
    each time (seconds): every vertex blended between its own keys (MM3D2020 §8)."""
    from .keyed import DenseTracks, clip_length, evaluate_dense, frame_times_of, playback_frames

    base = np.asarray(scene.positions, dtype=np.float64).reshape(-1, 3)
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    count = int(clip.frame_count)
    stored = np.asarray(clip.positions)
    if count <= 0 or stored.shape[:2] != (count, base.shape[0]):
        return np.broadcast_to(base, (t.size,) + base.shape).copy()
    wrap = effective_loop(scene, clip, legacy_loop=legacy_loop)
    length = clip_length(clip.length, count)
    modes = (np.full(stored.shape[:2], 3, np.int8) if clip.key_modes is None
             else np.asarray(clip.key_modes, dtype=np.int8))
    dense = DenseTracks(frame_times_of(clip.frame_times, count),
                        stored.astype(np.float64), modes, base)
    return evaluate_dense(dense, playback_frames(t, clip_fps(clip), length, wrap), length,
                          wrap)


def per_key_point_matrices(scene: Scene, clip: FrameClip, t: float, *,
                           legacy_loop: bool = True) -> np.ndarray:
    """(P, 4, 4) absolute point transforms of a per-key frame clip at ``t`` seconds,
    from the points' keys (channels without keys keep the point's own values)."""
    from .keyed import (
        clip_length,
        dense_from_tracks,
        evaluate_dense,
        frame_times_of,
        playback_frames,
    )
    from .rotations import compose_matrix

    if not clip.point_keys or not scene.points:
        f = frame_index(scene, clip, t, legacy_loop=legacy_loop)
        return rest_point_matrices(scene) if f is None else frame_point_matrices(scene, clip, f)
    count = int(clip.frame_count)
    wrap = effective_loop(scene, clip, legacy_loop=legacy_loop)
    length = clip_length(clip.length, count)
    tf = playback_frames(np.array([t]), clip_fps(clip), length, wrap)
    from ..scene import JointKeys

    keys = [clip.point_keys.get(i, JointKeys()) for i in range(len(scene.points))]
    rests = {
        "rotation": np.array([p.rotation for p in scene.points], np.float64),
        "translation": np.array([p.position for p in scene.points], np.float64),
        "scale": np.array([p.scale for p in scene.points], np.float64),
    }
    out = {}
    for kind, rest in rests.items():
        dense = dense_from_tracks([getattr(k, kind) for k in keys], count, rest)
        dense.times = frame_times_of(clip.frame_times, count)
        out[kind] = evaluate_dense(dense, tf, length, wrap, rotation=kind == "rotation")[0]
    return compose_matrix(out["translation"], out["rotation"], out["scale"])
