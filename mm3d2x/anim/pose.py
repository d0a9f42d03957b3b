"""Skeletal poses (spec 5.3–5.6): every track of a clip evaluated at many times at once.

Keys of all tracks are packed into one sorted array (track index × stride + frame),
so one ``np.searchsorted`` finds the current key of every (time, track) pair.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..scene import Playback, Scene, SkeletalClip
from .clips import clip_fps, effective_loop, snap_frames, wrap_skeletal_frames
from .keyed import (
    clip_length,
    dense_from_tracks,
    evaluate_dense,
    frame_times_of,
    playback_frames,
)
from .rotations import (
    compose_matrix,
    euler_to_matrix,
    euler_to_quat,
    quat_multiply,
    quat_nlerp,
)
from .skeleton import compose_hierarchy, joint_parents, rest_local_matrices, rest_scales


@dataclass
class LocalPose:
    """Local joint transforms at n times: ``translations`` (n, J, 3), ``rotations``
    (n, J, 4) quaternions (x, y, z, w), ``scales`` (n, J, 3) or ``None`` for 1; rest ·
    key composed (spec 5.4). Exact as TRS unless a joint's rest scale is non-uniform
    and it turns (then :func:`skeletal_world_matrices` is the reference)."""

    translations: np.ndarray
    rotations: np.ndarray
    scales: np.ndarray | None = None


@dataclass
class PackedTracks:
    """One kind of track (rotation or translation) of every keyed joint of a clip."""

    joints: np.ndarray  # (m,) joint per track
    starts: np.ndarray  # (m,) first key of each track in the packed arrays
    counts: np.ndarray  # (m,) keys per track (>= 1)
    frames: np.ndarray  # (K,) float64 key frames, ascending within a track
    values: np.ndarray  # (K, 3) Euler or translation deltas
    quats: np.ndarray | None  # (K, 4) rotation keys as quaternions

    @property
    def first_frames(self) -> np.ndarray:
        return self.frames[self.starts] if len(self.starts) else np.zeros(0)


def pack_tracks(scene: Scene, clip: SkeletalClip, kind: str) -> PackedTracks:
    """Pack the ``kind`` ("rotation" / "translation") tracks of ``clip``."""
    count = len(scene.joints)
    joints, frames, values = [], [], []
    for j in sorted(int(k) for k in clip.keys):
        if not 0 <= j < count:
            continue
        track = getattr(clip.keys[j], kind)
        if len(track) == 0:
            continue
        joints.append(j)
        frames.append(track.frames)
        values.append(track.values)
    if not joints:
        empty = np.zeros(0, dtype=np.int64)
        return PackedTracks(empty, empty, empty, np.zeros(0), np.zeros((0, 3)),
                            np.zeros((0, 4)) if kind == "rotation" else None)
    counts = np.array([len(f) for f in frames], dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    all_frames = np.concatenate(frames).astype(np.float64)
    all_values = np.concatenate(values).astype(np.float64).reshape(-1, 3)
    track_of_key = np.repeat(np.arange(len(joints)), counts)
    if np.any(np.diff(all_frames)[np.diff(track_of_key) == 0] < 0):
        order = np.lexsort((all_frames, track_of_key))  # stored unsorted: sort per track
        all_frames, all_values = all_frames[order], all_values[order]
    return PackedTracks(
        joints=np.array(joints, dtype=np.int64),
        starts=starts,
        counts=counts,
        frames=all_frames,
        values=all_values,
        quats=euler_to_quat(all_values) if kind == "rotation" else None,
    )


@dataclass
class TrackSegments:
    """Where every (time, track) pair sits between keys: packed indices of the key
    before (``cur``) and after (``nxt``), the blend ``s`` ∈ [0, 1] between them, the
    frames ``span`` between them (0: the value holds) and ``valid`` (False:
    non-looping, before the track's first key)."""

    cur: np.ndarray
    nxt: np.ndarray
    s: np.ndarray
    span: np.ndarray
    valid: np.ndarray


def track_segments(
    tracks: PackedTracks, frames: np.ndarray, frame_count: int, loop: bool
) -> TrackSegments:
    """The key segment of every track at evaluated times (in frames, already wrapped)."""
    tf = np.asarray(frames, dtype=np.float64).reshape(-1)
    m = tracks.joints.shape[0]
    n_total = float(frame_count)
    track_of_key = np.repeat(np.arange(m), tracks.counts)
    top = max(n_total, float(tracks.frames.max()) + 1.0 if tracks.frames.size else 0.0)
    stride = top + 2.0
    packed = track_of_key * stride + tracks.frames
    query = np.arange(m)[None, :] * stride + tf[:, None]
    cur = np.searchsorted(packed, query, side="right") - 1 - tracks.starts[None, :]
    has_cur = cur >= 0
    nxt = cur + 1
    has_nxt = nxt < tracks.counts[None, :]
    if loop:
        cur = np.where(has_cur, cur, tracks.counts[None, :] - 1)
        nxt = np.where(has_nxt, nxt, 0)
        valid = np.ones_like(has_cur)
    else:
        cur = np.where(has_cur, cur, 0)
        nxt = np.where(has_nxt, nxt, cur)
        valid = has_cur
    ci = tracks.starts[None, :] + cur
    ni = tracks.starts[None, :] + nxt
    f_cur, f_nxt = tracks.frames[ci], tracks.frames[ni]
    span = f_nxt - f_cur
    span = np.where(span < 0.0, span + n_total, span)
    tt = np.broadcast_to(tf[:, None], span.shape)
    tt = np.where(tt < f_cur, tt + n_total, tt)
    s = np.where(span > 0.0, (tt - f_cur) / np.where(span > 0.0, span, 1.0), 0.0)
    return TrackSegments(ci, ni, s, span, valid)


def _blend_keys(tracks: PackedTracks, seg: TrackSegments) -> np.ndarray:
    """The program's blend between the keys around each (time, track): NLERP of
    rotation quaternions, lerp of translations."""
    ci, ni, s = seg.cur, seg.nxt, seg.s
    if tracks.quats is not None:
        return quat_nlerp(tracks.quats[ci], tracks.quats[ni], s)
    a, b = tracks.values[ci], tracks.values[ni]
    return a + s[..., None] * (b - a)


def clip_frames_at(
    scene: Scene, clip: SkeletalClip, times: np.ndarray, *, legacy_loop: bool = True
) -> np.ndarray:
    """Playback times (seconds) → evaluated times in frames (snapped, wrapped)."""
    fps = clip_fps(clip)
    frames = snap_frames(np.asarray(times, dtype=np.float64).reshape(-1) * fps)
    loop = effective_loop(scene, clip, legacy_loop=legacy_loop)
    return wrap_skeletal_frames(frames, int(clip.frame_count), loop)


def rest_local_trs(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """(J, 3) rest translations and (J, 4) rest quaternions."""
    if not scene.joints:
        return np.zeros((0, 3)), np.zeros((0, 4))
    rot = np.array([j.rotation for j in scene.joints], dtype=np.float64).reshape(-1, 3)
    trans = np.array([j.translation for j in scene.joints], dtype=np.float64).reshape(-1, 3)
    return trans, euler_to_quat(rot)


def per_key_deltas(
    scene: Scene, clip: SkeletalClip, times: np.ndarray, *, legacy_loop: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Key translations, quaternions and scales (``None``: no scale keys) of a
    :attr:`~mm3d2x.scene.Playback.PER_KEY` clip at each time (seconds)."""
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    n, count = times.shape[0], len(scene.joints)
    tk = np.zeros((n, count, 3))
    qk = np.zeros((n, count, 4))
    qk[..., 3] = 1.0
    frame_count = int(clip.frame_count)
    joints = [j for j in sorted(int(k) for k in clip.keys) if 0 <= j < count]
    has_scale = any(len(clip.keys[j].scale) for j in joints)
    sk = np.ones((n, count, 3)) if has_scale else None
    if frame_count <= 0 or not joints or n == 0:
        return tk, qk, sk
    loop = effective_loop(scene, clip, legacy_loop=legacy_loop)
    length = clip_length(clip.length, frame_count)
    t = playback_frames(times, clip_fps(clip), length, loop)
    frame_times = frame_times_of(clip.frame_times, frame_count)
    cols = np.array(joints, dtype=np.int64)
    channels: list[tuple[str, np.ndarray | None, float]] = [
        ("translation", tk, 0.0), ("rotation", qk, 0.0), ("scale", sk, 1.0)]
    for kind, target, rest in channels:
        if target is None:
            continue
        dense = dense_from_tracks([getattr(clip.keys[j], kind) for j in joints],
                                  frame_count, np.full((len(joints), 3), rest))
        dense.times = frame_times
        target[:, cols] = evaluate_dense(dense, t, length, loop, rotation=kind == "rotation")
    return tk, qk, sk


def key_deltas(
    scene: Scene, clip: SkeletalClip, times: np.ndarray, *, legacy_loop: bool = True,
    segments: dict[str, tuple[PackedTracks, TrackSegments]] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(n, J, 3) key translations and (n, J, 4) key quaternions (identity = no delta).
    ``segments``, when given, receives each kind's tracks and where ``times`` sit
    between their keys."""
    if clip.playback is Playback.PER_KEY:
        tk, qk, _ = per_key_deltas(scene, clip, times, legacy_loop=legacy_loop)
        return tk, qk
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    n, count = times.shape[0], len(scene.joints)
    tk = np.zeros((n, count, 3))
    qk = np.zeros((n, count, 4))
    qk[..., 3] = 1.0
    if int(clip.frame_count) <= 0 or count == 0 or n == 0:
        return tk, qk  # the program never poses an empty clip
    frames = clip_frames_at(scene, clip, times, legacy_loop=legacy_loop)
    loop = effective_loop(scene, clip, legacy_loop=legacy_loop)
    for kind, target, neutral in (("translation", tk, np.zeros(3)),
                                  ("rotation", qk, np.array([0.0, 0.0, 0.0, 1.0]))):
        tracks = pack_tracks(scene, clip, kind)
        if tracks.joints.size == 0:
            continue
        seg = track_segments(tracks, frames, int(clip.frame_count), loop)
        values = _blend_keys(tracks, seg)
        target[:, tracks.joints] = np.where(seg.valid[..., None], values, neutral)
        if segments is not None:
            segments[kind] = (tracks, seg)
    return tk, qk


def skeletal_local_pose(
    scene: Scene, clip: SkeletalClip, times: np.ndarray, *, legacy_loop: bool = True,
    segments: dict[str, tuple[PackedTracks, TrackSegments]] | None = None,
) -> LocalPose:
    """Local TRS of every joint at each time (seconds). Past the end of a
    non-looping clip the last pose holds. ``segments``: see :func:`key_deltas`."""
    sk: np.ndarray | None = None
    if clip.playback is Playback.PER_KEY:
        tk, qk, sk = per_key_deltas(scene, clip, times, legacy_loop=legacy_loop)
    else:
        tk, qk = key_deltas(scene, clip, times, legacy_loop=legacy_loop, segments=segments)
    t_rest, q_rest = rest_local_trs(scene)
    if not scene.joints:
        return LocalPose(tk, qk)
    r_rest = euler_to_matrix(np.array([j.rotation for j in scene.joints], dtype=np.float64))
    s_rest = rest_scales(scene)
    if s_rest is not None:
        tk = tk * s_rest[None]
        sk = s_rest[None] * (1.0 if sk is None else sk)
    translations = t_rest[None] + np.einsum("jab,njb->nja", r_rest, tk)
    rotations = quat_multiply(q_rest[None], qk)
    return LocalPose(translations=translations, rotations=rotations, scales=sk)


def local_to_world(scene: Scene, pose: LocalPose) -> np.ndarray:
    """(n, J, 4, 4) model-space transforms from local TRS (topological order)."""
    local = compose_matrix(pose.translations, pose.rotations, pose.scales)
    return compose_hierarchy(joint_parents(scene), local)


def skeletal_world_matrices(
    scene: Scene, clip: SkeletalClip, times: np.ndarray, *, legacy_loop: bool = True
) -> np.ndarray:
    """(n, J, 4, 4) model-space joint transforms at each time:
    ``world = parent world · rest local · key`` (spec 5.4; MM3D2020 §9)."""
    if rest_scales(scene) is None:
        return local_to_world(scene, skeletal_local_pose(scene, clip, times,
                                                         legacy_loop=legacy_loop))
    # A rest scale: rest · key as matrices (T·R·S with a non-uniform S is not TRS).
    if clip.playback is Playback.PER_KEY:
        tk, qk, sk = per_key_deltas(scene, clip, times, legacy_loop=legacy_loop)
    else:
        (tk, qk), sk = key_deltas(scene, clip, times, legacy_loop=legacy_loop), None
    local = rest_local_matrices(scene)[None] @ compose_matrix(tk, qk, sk)
    return compose_hierarchy(joint_parents(scene), local)
