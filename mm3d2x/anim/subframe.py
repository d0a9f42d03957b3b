"""An analytic bound on how far a player's slerp between per-frame samples strays
from the program's NLERP between keys, per sample interval, vectorised over joints
and intervals.

Within one key segment both curves run along the same great circle (NLERP of two
unit quaternions stays on their arc; slerp of two points on it too): only the pace
differs. NLERP's angle along the arc is θ(s) = atan2(s·sin Ω, 1 − s + s·cos Ω), and
slerp between two samples is linear in that angle, so the angle gap is how far θ
strays from its chord over the interval, found exactly where θ' meets the chord's
slope (θ'(s) = sin Ω / |v(s)|², |v(s)|² = 1 − 2s(1 − s)(1 − cos Ω)).

A local rotation off by an angle δ (the quaternion gap doubled) about a joint moves a
point at distance r from that joint by at most δ·r, and the rest of the chain is rigid,
so a point skinned to joint j strays by at most Σ_a δ_a · r_aj over j and its
ancestors a, where r_aj ≤ (the radius of j's box around its rest position) + (the
local offsets along the chain from a down to j). Translations are linear in both and
add nothing.
"""

from __future__ import annotations

import numpy as np

from ..scene import Scene, SkeletalClip
from .clips import effective_loop
from .pose import (
    LocalPose,
    PackedTracks,
    TrackSegments,
    clip_frames_at,
    pack_tracks,
    rest_local_trs,
    track_segments,
)
from .rotations import quat_multiply, quat_nlerp
from .skeleton import depth_levels
from .skinning import rest_point_matrices

#: Key parameters may overshoot a segment by float rounding this much.
_SEGMENT_SLACK = 1e-9
#: A sample must match its segment's NLERP this closely (|dot| of unit quaternions).
_SAME_ROTATION = 1.0 - 1e-12


def joint_radii(scene: Scene, joint_positions: np.ndarray) -> np.ndarray:
    """(J,) how far the rest vertices and points each joint influences lie from its
    rest position (0 for a joint that moves nothing)."""
    radii = np.zeros(joint_positions.shape[0])
    for influences, where in ((scene.vertex_influences, np.asarray(scene.positions)),
                              (scene.point_influences, rest_point_matrices(scene)[:, :3, 3])):
        joints = np.asarray(influences.joints, dtype=np.int64)
        if joints.shape[0] != where.shape[0] or joints.size == 0:
            continue
        row, slot = np.nonzero((joints >= 0) & (joints < radii.shape[0]))
        joint = joints[row, slot]
        np.maximum.at(radii, joint, np.linalg.norm(where[row] - joint_positions[joint], axis=1))
    return radii


def chain_levers(parents: np.ndarray, radii: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """(J, J) lever[a, j]: how far a point skinned to joint j can lie from joint a
    (j's ``radii`` plus the ``reach`` — largest local offset length — of every joint on
    the chain below a down to j); 0 where a is not j or one of its ancestors."""
    count = parents.shape[0]
    path = np.zeros((count, count))
    on_chain = np.eye(count, dtype=bool)
    for level in depth_levels(parents)[1:]:
        up = parents[level]
        path[:, level] = path[:, up] + reach[level][None, :]
        on_chain[:, level] |= on_chain[:, up]
    return np.where(on_chain, path + radii[None, :], 0.0)


def rotation_gaps(
    scene: Scene, clip: SkeletalClip, times: np.ndarray, pose: LocalPose, fps: float,
    legacy_loop: bool, rows: np.ndarray,
) -> np.ndarray:
    """(k, J) bound on each joint's local rotation gap (radians) inside the intervals
    ``rows`` between consecutive samples ``times`` (with their ``pose``); inf where the
    bound does not apply (a key inside the interval, or samples that are not the
    segment's ends)."""
    ends = LocalPose(np.stack([pose.translations[rows], pose.translations[rows + 1]]),
                     np.stack([pose.rotations[rows], pose.rotations[rows + 1]]))
    times = np.stack([times[rows], times[rows + 1]])
    n_int, count = rows.shape[0], len(scene.joints)
    gaps = np.zeros((n_int, count))
    tracks = pack_tracks(scene, clip, "rotation")
    if tracks.joints.size == 0 or n_int <= 0 or tracks.quats is None:
        return gaps
    frame_count = int(clip.frame_count)
    loop = effective_loop(scene, clip, legacy_loop=legacy_loop)
    mid = 0.5 * (times[0] + times[1])
    seg = track_segments(tracks, clip_frames_at(scene, clip, mid, legacy_loop=legacy_loop),
                         frame_count, loop)
    moving = seg.valid & (seg.span > 0.0)
    span = np.where(moving, seg.span, 1.0)
    half = (0.5 * (times[1] - times[0]) * fps)[:, None] / span
    s0, s1 = seg.s - half, seg.s + half
    qa, qb = tracks.quats[seg.cur], tracks.quats[seg.nxt]
    dot = np.sum(qa * qb, axis=-1)
    cos = np.where(dot < -1e-5, -dot, dot).clip(-1.0, 1.0)
    sin = np.sqrt(1.0 - cos * cos)
    gap = 2.0 * _pace_gap(cos, sin, s0, s1)  # rotation angle = twice the quaternion arc
    # The samples must be the program's values at the segment's two ends.
    q_rest = rest_local_trs(scene)[1][tracks.joints]
    inside = (s0 >= -_SEGMENT_SLACK) & (s1 <= 1.0 + _SEGMENT_SLACK)
    for end, at in ((s0, ends.rotations[0]), (s1, ends.rotations[1])):
        predicted = quat_multiply(q_rest[None], quat_nlerp(qa, qb, np.clip(end, 0.0, 1.0)))
        sample = at[:, tracks.joints]
        inside &= np.abs(np.sum(predicted * sample, axis=-1)) >= _SAME_ROTATION
    held = ~moving & _held_at_ends(ends.rotations, tracks.joints)
    gaps[:, tracks.joints] = np.where(moving & inside, gap, np.where(held, 0.0, np.inf))
    gaps[~_translations_linear(scene, clip, times, mid, ends, fps, loop, legacy_loop)] = np.inf
    return gaps


def sample_gaps(
    scene: Scene, segments: dict[str, tuple[PackedTracks, TrackSegments]], pose: LocalPose,
    rows: np.ndarray,
) -> np.ndarray:
    """As :func:`rotation_gaps`, from where the samples themselves sit between keys
    (``segments`` of :func:`~mm3d2x.anim.pose.skeletal_local_pose` at the sample
    times, ``pose`` the samples): an interval whose two ends lie in one key segment,
    or whose end is that segment's closing key, needs nothing evaluated again."""
    gaps = np.zeros((rows.shape[0], len(scene.joints)))
    for kind in ("rotation", "translation"):
        if kind not in segments:
            continue
        tracks, seg = segments[kind]
        one, same, s0, s1 = _one_segment(seg, rows)
        values = pose.rotations if kind == "rotation" else pose.translations
        ends = np.stack([values[rows], values[rows + 1]])
        moving = seg.valid[rows] & (seg.span[rows] > 0.0)
        held = ~moving & _held_at_ends(ends, tracks.joints)
        if kind == "translation" or tracks.quats is None:
            gaps[~np.where(moving, one, held).all(axis=1)] = np.inf
            continue
        qa, qb = tracks.quats[seg.cur[rows]], tracks.quats[seg.nxt[rows]]
        dot = np.sum(qa * qb, axis=-1)
        cos = np.where(dot < -1e-5, -dot, dot).clip(-1.0, 1.0)
        gap = 2.0 * _pace_gap(cos, np.sqrt(1.0 - cos * cos), s0, s1)
        gaps[:, tracks.joints] = np.where(moving & one, gap, np.where(held, 0.0, np.inf))
    return gaps


def _one_segment(seg: TrackSegments, rows: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(k, m) whether each interval lies in the key segment of its start (both ends in
    it, or the end on its closing key), whether both ends are in it, and the blend at
    both ends within it."""
    nxt_row = rows + 1
    same = (seg.cur[rows] == seg.cur[nxt_row]) & (seg.nxt[rows] == seg.nxt[nxt_row]) & (
        seg.s[nxt_row] >= seg.s[rows]) & seg.valid[nxt_row]
    closing = (seg.cur[nxt_row] == seg.nxt[rows]) & (seg.s[nxt_row] == 0.0) & seg.valid[nxt_row]
    return same | closing, same, seg.s[rows], np.where(same, seg.s[nxt_row], 1.0)


def _translations_linear(
    scene: Scene, clip: SkeletalClip, times: np.ndarray, mid: np.ndarray, pose: LocalPose,
    fps: float, loop: bool, legacy_loop: bool,
) -> np.ndarray:
    """(k,) whether every translation track stays in one key segment (so moves
    linearly, as players lerp it) or holds, inside each interval; ``times`` and ``ends``
    hold the intervals' (2, k) start and end times and poses."""
    tracks = pack_tracks(scene, clip, "translation")
    if tracks.joints.size == 0:
        return np.ones(mid.shape[0], dtype=bool)
    seg = track_segments(tracks, clip_frames_at(scene, clip, mid, legacy_loop=legacy_loop),
                         int(clip.frame_count), loop)
    moving = seg.valid & (seg.span > 0.0)
    half = (0.5 * (times[1] - times[0]) * fps)[:, None] / np.where(moving, seg.span, 1.0)
    inside = (seg.s - half >= -_SEGMENT_SLACK) & (seg.s + half <= 1.0 + _SEGMENT_SLACK)
    held = _held_at_ends(pose.translations, tracks.joints)
    return np.asarray(np.where(moving, inside, held).all(axis=1))


def _arc_angle(cos: np.ndarray, sin: np.ndarray, s: np.ndarray) -> np.ndarray:
    """NLERP's angle along the arc at blend ``s``."""
    return np.arctan2(s * sin, 1.0 - s + s * cos)


def _pace_gap(cos: np.ndarray, sin: np.ndarray, s0: np.ndarray, s1: np.ndarray
              ) -> np.ndarray:
    """Largest |θ(s) − chord| over [s0, s1]: the chord from θ(s0) to θ(s1) is what slerp
    between the two samples plays. Zero at both ends, so the largest gap sits where
    θ'(s) = sin Ω / |v(s)|² equals the chord's slope: s(1 − s) = (1 − sin Ω / slope) /
    (2 (1 − cos Ω)), solved exactly."""
    a0, a1 = _arc_angle(cos, sin, s0), _arc_angle(cos, sin, s1)
    width = s1 - s0
    slope = np.where(width > 0, (a1 - a0) / np.where(width > 0, width, 1.0), 0.0)
    bend = 1.0 - cos
    product = np.where((slope > 0) & (bend > 0),
                       (1.0 - sin / np.where(slope > 0, slope, 1.0))
                       / (2.0 * np.where(bend > 0, bend, 1.0)), 0.25)
    root = np.sqrt(np.clip(1.0 - 4.0 * product, 0.0, 1.0))
    worst = np.zeros_like(s0)
    for s in (0.5 * (1.0 - root), 0.5 * (1.0 + root)):
        at = np.clip(s, s0, s1)
        chord = a0 + slope * (at - s0)
        worst = np.maximum(worst, np.abs(_arc_angle(cos, sin, at) - chord))
    # a hair above the exact value, for rounding
    return worst * (1.0 + 1e-9) + 1e-15 * np.abs(a1 - a0)


def _held_at_ends(values: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """(k, m) whether a joint's rotation (quaternions) or translation is the same at
    both ends of each interval (``values`` (2, k, J, 3|4): starts, ends)."""
    a, b = values[0][:, joints], values[1][:, joints]
    if values.shape[-1] == 4:
        return np.asarray(np.abs(np.sum(a * b, axis=-1)) >= _SAME_ROTATION)
    return np.asarray(np.all(a == b, axis=-1))


def interval_bounds(gaps: np.ndarray, levers: np.ndarray) -> np.ndarray:
    """(k,) bound on how far any skinned vertex or point strays inside each
    interval: max over joints j of Σ_a gap_a · lever[a, j]."""
    if gaps.shape[1] == 0:
        return np.zeros(gaps.shape[0])
    finite = np.isfinite(gaps).all(axis=1)
    out = np.full(gaps.shape[0], np.inf)
    out[finite] = (gaps[finite] @ levers).max(axis=1)
    return out
