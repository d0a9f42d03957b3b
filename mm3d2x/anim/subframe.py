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

:func:`refine_between_samples` (the dense bake's check) applies the bound from the
keys alone first (:func:`settled_by_key_segments`: one frame's window anywhere in a
segment, against every vertex and point influence), then per interval, and measures
only what neither settles.
"""

from __future__ import annotations

import math
import weakref

import numpy as np

from ..scene import Scene, SkeletalClip
from .clips import effective_loop
from .pose import (
    LocalPose,
    PackedTracks,
    TrackSegments,
    clip_frames_at,
    local_to_world,
    pack_tracks,
    rest_local_trs,
    skeletal_local_pose,
    track_segments,
)
from .rotations import (
    quat_multiply,
    quat_nlerp,
    quat_slerp_repeated,
    rigid_inverse,
)
from .skeleton import depth_levels, joint_parents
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


def chain_levers(parents: np.ndarray, radii: np.ndarray, reach: np.ndarray,
                 levels: list[np.ndarray] | None = None) -> np.ndarray:
    """(J, J) lever[a, j]: how far a point skinned to joint j can lie from joint a
    (j's ``radii`` plus the ``reach`` — largest local offset length — of every joint on
    the chain below a down to j); 0 where a is not j or one of its ancestors."""
    count = parents.shape[0]
    down = np.array(reach, dtype=np.float64, copy=True)  # reach summed from the root
    on_chain = np.eye(count, dtype=bool)
    for level in (depth_levels(parents) if levels is None else levels)[1:]:
        up = parents[level]
        down[level] += down[up]
        on_chain[:, level] |= on_chain[:, up]
    return np.where(on_chain, down[None, :] - down[:, None] + radii[None, :], 0.0)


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
    rows: np.ndarray, *, turns: np.ndarray | None = None, key_cos: np.ndarray | None = None,
) -> np.ndarray:
    """As :func:`rotation_gaps`, from where the samples themselves sit between keys
    (``segments`` of :func:`~mm3d2x.anim.pose.skeletal_local_pose` at the sample
    times, ``pose`` the samples): an interval whose two ends lie in one key segment,
    or whose end is that segment's closing key, needs nothing evaluated again.
    ``turns``: (k, J) |dot| of each interval's two sample rotations, ``key_cos``: cos
    of the arc from each packed rotation key to the next (:func:`key_arcs`), when
    the caller has them."""
    gaps = np.zeros((rows.shape[0], len(scene.joints)))
    for kind in ("rotation", "translation"):
        if kind not in segments:
            continue
        tracks, seg = segments[kind]
        one, same, s0, s1 = _one_segment(seg, rows)
        moving = seg.valid[rows] & (seg.span[rows] > 0.0)
        if kind == "rotation" and turns is not None:
            held = ~moving & (turns[:, tracks.joints] >= _SAME_ROTATION)
        else:
            values = pose.rotations if kind == "rotation" else pose.translations
            held = ~moving & _held_at_ends(np.stack([values[rows], values[rows + 1]]),
                                           tracks.joints)
        if kind == "translation" or tracks.quats is None:
            gaps[~np.where(moving, one, held).all(axis=1)] = np.inf
            continue
        if key_cos is None:
            dot = np.sum(tracks.quats[seg.cur[rows]] * tracks.quats[seg.nxt[rows]], axis=-1)
            cos = np.where(dot < -1e-5, -dot, dot).clip(-1.0, 1.0)
        else:  # a moving track's segment runs from its key to the next
            cos = key_cos[seg.cur[rows]]
        gap = 2.0 * _pace_gap(cos, np.sqrt(1.0 - cos * cos), s0, s1)
        gaps[:, tracks.joints] = np.where(moving & one, gap, np.where(held, 0.0, np.inf))
    return gaps


def frame_gaps(rotation: tuple[PackedTracks, TrackSegments], rows: np.ndarray,
               key_cos: np.ndarray, joint_count: int) -> np.ndarray:
    """As :func:`sample_gaps` where :func:`keys_on_frames` holds (every interval in one
    key segment of each track, or the track holds: no interval left unbounded)."""
    tracks, seg = rotation
    gaps = np.zeros((rows.shape[0], joint_count))
    if tracks.joints.size == 0:
        return gaps
    if rows.size and rows[-1] - rows[0] + 1 == rows.size:  # a run of intervals: views
        here, there = slice(int(rows[0]), int(rows[-1]) + 1), slice(int(rows[0]) + 1,
                                                                    int(rows[-1]) + 2)
    else:
        here, there = rows, rows + 1  # type: ignore[assignment]
    s0, s_next = seg.s[here], seg.s[there]
    moving = seg.valid[here] & (seg.span[here] > 0.0)
    s1 = np.where(s_next > s0, s_next, 1.0)  # the next sample on the segment's closing key
    cos = key_cos[seg.cur[here]]
    gap = 2.0 * _pace_gap(cos, np.sqrt(1.0 - cos * cos), s0, s1)
    gaps[:, tracks.joints] = np.where(moving, gap, 0.0)
    return gaps


def key_arcs(tracks: PackedTracks, frame_count: int, loop: bool
             ) -> tuple[np.ndarray, np.ndarray]:
    """(K,) frames from each packed rotation key to the next key of its track (a
    track's last key closes the loop back to its first, or holds: 0) and the cos of
    the arc NLERP runs between them (the far way round for a dot in (−1e-5, 0), as
    the program blends)."""
    quats, frames = tracks.quats, tracks.frames
    assert quats is not None
    last = tracks.starts + tracks.counts - 1
    span = np.empty_like(frames)
    dot = np.empty_like(frames)
    if frames.size:
        span[:-1] = frames[1:] - frames[:-1]
        dot[:-1] = np.einsum("kc,kc->k", quats[:-1], quats[1:])
    if loop:
        span[last] = frames[tracks.starts] + frame_count - frames[last]
        dot[last] = np.einsum("kc,kc->k", quats[last], quats[tracks.starts])
    else:
        span[last] = 0.0
        dot[last] = 1.0
    return span, np.where(dot < -1e-5, -dot, dot).clip(-1.0, 1.0)


def _one_segment(seg: TrackSegments, rows: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(k, m) whether each interval lies in the key segment of its start (both ends in
    it, or the end on its closing key), whether both ends are in it, and the blend at
    both ends within it."""
    nxt_row = rows + 1
    same = (seg.cur[rows] == seg.cur[nxt_row]) & (seg.nxt[rows] == seg.nxt[nxt_row]) & (
        seg.s[nxt_row] >= seg.s[rows]) & seg.valid[nxt_row]
    # On the closing key itself only where the next segment moves (in a hold after a
    # track's last key the blend is 0 anywhere, the key maybe inside the interval).
    closing = (seg.cur[nxt_row] == seg.nxt[rows]) & (seg.s[nxt_row] == 0.0) & (
        seg.span[nxt_row] > 0.0) & seg.valid[nxt_row]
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


def joint_bounds(gaps: np.ndarray, levers: np.ndarray) -> np.ndarray:
    """(k, J) bound on how far a vertex or point skinned to each joint strays inside
    each interval: Σ_a gap_a · lever[a, j] (inf for a whole interval the bound does
    not apply to)."""
    finite = np.isfinite(gaps).all(axis=1)
    if finite.all():
        return np.asarray(gaps @ levers)
    out = np.full(gaps.shape, np.inf)
    out[finite] = gaps[finite] @ levers
    return out


def interval_bounds(gaps: np.ndarray, levers: np.ndarray) -> np.ndarray:
    """(k,) bound on how far any skinned vertex or point strays inside each
    interval: max over joints j of Σ_a gap_a · lever[a, j]."""
    if gaps.shape[1] == 0:
        return np.zeros(gaps.shape[0])
    return np.asarray(joint_bounds(gaps, levers).max(axis=1))


#: Sub-frame refinement: at most this many rounds of splitting a frame interval.
MAX_SUBFRAME_PASSES = 16
#: Per-sample rotation steps (radians) too small to need sub-frame samples.
SMALL_TURN = 0.01
#: Sample intervals shorter than this many frames are first-key jumps.
JUMP_INTERVAL_FRAMES = 0.01
#: Where an interval is measured (fractions of it); the worst failing one becomes a sample.
_PROBES = np.array([0.25, 0.5, 0.75])

Segments = dict[str, tuple[PackedTracks, TrackSegments]]


def joint_boxes(scene: Scene, joint_positions: np.ndarray) -> np.ndarray:
    """(J, 4, 8) homogeneous corners of the box around each joint's rest position and
    the rest positions of the vertices and points it influences."""
    count = joint_positions.shape[0]
    lo, hi = joint_positions.copy(), joint_positions.copy()
    for influences, where in ((scene.vertex_influences, np.asarray(scene.positions)),
                              (scene.point_influences, rest_point_matrices(scene)[:, :3, 3])):
        joints = np.asarray(influences.joints, dtype=np.int64)
        if joints.shape[0] != where.shape[0] or joints.size == 0:
            continue
        valid = (joints >= 0) & (joints < count)
        rows = np.nonzero(valid)[0]
        np.minimum.at(lo, joints[valid], where[rows])
        np.maximum.at(hi, joints[valid], where[rows])
    sel = (np.arange(8)[:, None] >> np.arange(3)[None, :]) & 1  # (8, 3)
    corners = np.where(sel[None] == 1, hi[:, None, :], lo[:, None, :])  # (J, 8, 3)
    return np.concatenate([corners, np.ones((count, 8, 1))], axis=2).transpose(0, 2, 1)


def _local_matrices(translations: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """Joint-major (J, n, 4, 4) ``T · R`` of (n, J, 3) translations and (n, J, 4)
    quaternions (as :func:`~mm3d2x.anim.rotations.compose_matrix`, which normalises)."""
    x, y, z, w = np.ascontiguousarray(np.moveaxis(rotations, (0, 1, 2), (2, 1, 0)))
    tx, ty, tz = np.ascontiguousarray(np.moveaxis(translations, (0, 1, 2), (2, 1, 0)))
    scale = 2.0 / np.maximum(x * x + y * y + z * z + w * w, 1e-300)
    xs, ys, zs = x * scale, y * scale, z * scale
    xx, yy, zz = x * xs, y * ys, z * zs
    xy, xz, yz = x * ys, x * zs, y * zs
    wx, wy, wz = w * xs, w * ys, w * zs
    out = np.empty(x.shape + (4, 4))
    for row, col, value in ((0, 0, 1.0 - (yy + zz)), (0, 1, xy - wz), (0, 2, xz + wy),
                            (0, 3, tx), (1, 0, xy + wz), (1, 1, 1.0 - (xx + zz)),
                            (1, 2, yz - wx), (1, 3, ty), (2, 0, xz - wy), (2, 1, yz + wx),
                            (2, 2, 1.0 - (xx + yy)), (2, 3, tz)):
        out[..., row, col] = value
    out[..., 3, :3] = 0.0
    out[..., 3, 3] = 1.0
    return out


def _compose(parents: np.ndarray, levels: list[np.ndarray], local: np.ndarray) -> np.ndarray:
    """Joint-major (J, ..., 4, 4) model-space transforms from local ones, level by
    level (a one-joint level, as along a chain, is composed in place)."""
    world = local.copy()
    for level in levels[1:]:
        if level.shape[0] == 1:
            j = int(level[0])
            np.matmul(world[int(parents[j])], local[j], out=world[j])
        else:
            world[level] = world[parents[level]] @ local[level]
    return world


def _rest_local(scene: Scene) -> tuple[np.ndarray, bool]:
    """(J, 4, 4) rest local transforms (as :func:`~mm3d2x.anim.skeleton.rest_local_matrices`)
    and whether some joint has a rest scale other than 1."""
    joints = scene.joints
    rot = np.array([j.rotation for j in joints], dtype=np.float64).reshape(-1, 3)
    local = np.zeros((rot.shape[0], 4, 4))
    cos, sin = np.cos(rot), np.sin(rot)  # Rz·Ry·Rx, as euler_to_matrix
    cx, cy, cz, sx, sy, sz = cos[:, 0], cos[:, 1], cos[:, 2], sin[:, 0], sin[:, 1], sin[:, 2]
    czsy, szsy = cz * sy, sz * sy
    local[:, 0, 0] = cz * cy
    local[:, 0, 1] = czsy * sx - sz * cx
    local[:, 0, 2] = czsy * cx + sz * sx
    local[:, 1, 0] = sz * cy
    local[:, 1, 1] = szsy * sx + cz * cx
    local[:, 1, 2] = szsy * cx - cz * sx
    local[:, 2, 0] = -sy
    local[:, 2, 1] = cy * sx
    local[:, 2, 2] = cy * cx
    local[:, :3, 3] = np.array([j.translation for j in joints], dtype=np.float64).reshape(-1, 3)
    local[:, 3, 3] = 1.0
    scales = np.array([getattr(j, "scale", (1.0, 1.0, 1.0)) for j in joints],
                      dtype=np.float64).reshape(-1, 3)
    scaled = not bool((scales == 1.0).all())
    if scaled:
        local[:, :3, :3] = local[:, :3, :3] * scales[:, None, :]
    return local, scaled


def _compose_rest(parents: np.ndarray, local: np.ndarray
                  ) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]] | None:
    """(J, 4, 4) model-space transforms by pointer doubling — each round multiplies in
    the product held by the joint's current ancestor pointer and jumps it twice as far
    up (log₂ depth rounds rather than one per depth level) — and each round's (joints,
    ancestors) pairs, to sum along the chains the same way; None on a parent cycle."""
    world = local.copy()
    up = parents.copy()
    below = np.flatnonzero(up >= 0)
    rounds: list[tuple[np.ndarray, np.ndarray]] = []
    for _ in range(max(parents.shape[0], 1).bit_length() + 1):
        if below.size == 0:
            return world, rounds
        above = up[below]
        world[below] = world[above] @ world[below]
        up[below] = up[above]
        rounds.append((below, above))
        below = below[up[below] >= 0]
    return None


def _valid_parents(scene: Scene) -> np.ndarray | None:
    """The stored parents when every one is -1 or another joint's index (a cycle shows
    when composing), else None (:func:`~mm3d2x.anim.skeleton.joint_parents` repairs)."""
    count = len(scene.joints)
    parents = np.array([j.parent for j in scene.joints], dtype=np.int64)
    if count and ((parents < -1) | (parents >= count) | (parents == np.arange(count))).any():
        return None
    return parents


def _ancestors(parents: np.ndarray) -> np.ndarray:
    """(J, J) 1.0 where joint a (row) is joint j (column) or one of its ancestors, by
    squaring the parent relation until it is closed."""
    count = parents.shape[0]
    rel = np.eye(count)
    child = np.flatnonzero(parents >= 0)
    rel[parents[child], child] = 1.0
    while True:
        closed = ((rel @ rel) > 0.0).astype(np.float64)
        if np.array_equal(closed, rel):
            return rel
        rel = closed


def _box_diagonal(parts: list[np.ndarray]) -> float:
    """Diagonal of the box around (n, 3) point sets (0 when there are none)."""
    columns = np.concatenate([part.T for part in parts], axis=1)  # rows reduce slowly
    if columns.shape[1] == 0:
        return 0.0
    d = columns.max(axis=1) - columns.min(axis=1)
    return math.sqrt(float(d @ d))


class RestRig:
    """What the sub-frame checks of one scene's skeletal bakes share, computed once
    for all its clips: parents, rest (= bind) transforms, the rest diagonal of
    :func:`~mm3d2x.anim.bake.rest_bbox_diagonal`; each influence's squared distance
    from its joint, the joints' radii, the ancestor relation, the depth levels and the
    bind-frame boxes when first needed. Made for one scene that does not change while
    it is in use (as while a writer translates it): :meth:`serves` tells whether it
    still describes ``scene`` (the same scene object holding the same joints, points,
    positions and influences)."""

    def __init__(self, scene: Scene) -> None:
        self._scene = weakref.ref(scene)  # kept by whoever bakes it, not by this
        self._sources = _rest_sources(scene)
        self._parents = [j.parent for j in scene.joints]
        local, self.scaled = _rest_local(scene)
        stored = _valid_parents(scene)
        composed = None if stored is None else _compose_rest(stored, local)
        if composed is None or stored is None:
            stored = joint_parents(scene)
            composed = _compose_rest(stored, local)
            assert composed is not None  # repaired parents have no cycle
        self.parents = stored
        self.rest, self._rounds = composed
        self.joint_positions = np.ascontiguousarray(self.rest[:, :3, 3])
        self.points = rest_point_matrices(scene)[:, :3, 3]
        self.diagonal = _box_diagonal([
            np.asarray(scene.positions, dtype=np.float64).reshape(-1, 3),
            self.joint_positions, self.points])
        self._radii: np.ndarray | None = None
        self._ancestors: np.ndarray | None = None
        self._levels: list[np.ndarray] | None = None
        self._corners: np.ndarray | None = None
        self._distances: list[tuple[np.ndarray, np.ndarray]] | None = None
        self._farthest: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def scene(self) -> Scene:
        scene = self._scene()
        assert scene is not None, "the scene of a rest rig in use is alive"
        return scene

    def serves(self, scene: Scene) -> bool:
        """Whether this describes ``scene``: the scene it was made for, still holding
        the same joints, points, positions and influences."""
        sources = _rest_sources(scene)
        return (scene is self._scene() and len(sources) == len(self._sources)
                and all(a is b for a, b in zip(sources, self._sources, strict=True))
                and [j.parent for j in scene.joints] == self._parents)

    def down_chain(self, values: np.ndarray) -> np.ndarray:
        """(J, ...) sums of ``values`` over each joint and its ancestors."""
        out = np.array(values, dtype=np.float64, copy=True)
        for below, above in self._rounds:
            out[below] += out[above]
        return out

    def influence_distances(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(joint, squared distance from its rest position) of every influence of a
        vertex or point on a joint."""
        if self._distances is not None:
            return self._distances
        scene, count = self.scene, self.parents.shape[0]
        self._distances = []
        for influences, where in ((scene.vertex_influences, scene.positions),
                                  (scene.point_influences, self.points)):
            joints = np.asarray(influences.joints, dtype=np.int64)
            where = np.asarray(where, dtype=np.float64)
            if joints.shape[0] != where.shape[0] or joints.size == 0:
                continue
            valid = (joints >= 0) & (joints < count)
            joint = joints[valid]
            offset = (np.take(where, np.nonzero(valid)[0], axis=0)
                      - np.take(self.joint_positions, joint, axis=0))
            self._distances.append((joint, np.einsum("ic,ic->i", offset, offset)))
        return self._distances

    def farthest_influences(self) -> tuple[np.ndarray, np.ndarray]:
        """The joints some vertex or point is skinned to and, for each, the largest
        :meth:`influence_distances` of its influences (one comparison per joint
        decides what one per influence does)."""
        if self._farthest is None:
            farthest = np.full(self.parents.shape[0], -np.inf)
            for joint, distance2 in self.influence_distances():
                np.maximum.at(farthest, joint, distance2)
            influenced = np.flatnonzero(farthest != -np.inf)  # NaN stays: it never settles
            self._farthest = influenced, farthest[influenced]
        return self._farthest

    @property
    def radii(self) -> np.ndarray:
        """(J,) :func:`joint_radii` of the rest pose."""
        if self._radii is None:
            self._radii = joint_radii(self.scene, self.joint_positions)
        return self._radii

    @property
    def ancestors(self) -> np.ndarray:
        """(J, J) True where joint a (row) is joint j (column) or one of its ancestors."""
        if self._ancestors is None:
            self._ancestors = _ancestors(self.parents) > 0.0
        return self._ancestors

    @property
    def levels(self) -> list[np.ndarray]:
        if self._levels is None:
            self._levels = depth_levels(self.parents)
        return self._levels

    @property
    def corners(self) -> np.ndarray:
        """(J, 4, 8) each joint's box corners in its bind frame (built when measuring)."""
        if self._corners is None:
            inv_bind = rigid_inverse(self.rest)
            self._corners = inv_bind @ joint_boxes(self.scene, self.rest[:, :3, 3])
        return self._corners


def _rest_sources(scene: Scene) -> tuple[object, ...]:
    """The objects of ``scene`` a :class:`RestRig` is derived from."""
    vertex, point = scene.vertex_influences, scene.point_influences
    parts = [(j.rotation, j.translation, j.scale) for j in scene.joints] + \
        [(p.rotation, p.position, p.scale) for p in scene.points]
    return (scene.joints, scene.points, scene.positions, vertex, vertex.joints, point,
            point.joints, *scene.joints, *scene.points, *(a for part in parts for a in part))


class _Rig:
    """One clip's view of the :class:`RestRig`: the error limit (tolerance × the rest
    diagonal) and the reach (largest local offset over the samples) summed from the
    root down to each joint; the chain levers when first needed."""

    def __init__(self, scene: Scene, tolerance: float, translations: np.ndarray,
                 rest: RestRig | None = None) -> None:
        if rest is None or not rest.serves(scene):
            rest = RestRig(scene)
        self.shared = rest
        self.scaled, self.parents, self.rest = rest.scaled, rest.parents, rest.rest
        diagonal = rest.diagonal
        # a hair inside: the rest joints here are composed in another order
        self.limit = tolerance * (diagonal if diagonal > 0.0 else 1.0) * (1.0 - 1e-12)
        # Sample translations bound every lever: they move linearly between samples.
        self.reach = np.sqrt(np.einsum("njc,njc->jn", translations, translations).max(axis=1))
        self.reach_sum = rest.down_chain(self.reach)
        self._levers: np.ndarray | None = None

    def down_chain(self, values: np.ndarray) -> np.ndarray:
        """(J, ...) sums of ``values`` over each joint and its ancestors."""
        return self.shared.down_chain(values)

    def settles(self, joint_gap: np.ndarray) -> bool:
        """Whether no skinned vertex or point strays past the limit when each joint's
        local rotation is off by at most ``joint_gap`` (radians): a point p skinned to
        joint j strays at most Σ_a gap_a · (|p − j| + the chain's reach from a down to
        j) over j and its ancestors a, = |p − j| · turned_j + chain_j; checked for
        every influence of every vertex and point as |p − j|² ≤ ((limit − chain_j) /
        turned_j)²."""
        turned = self.down_chain(joint_gap)  # Σ of the gaps from the root down to j
        chain = (self.reach_sum * turned - self.down_chain(joint_gap * self.reach_sum)) \
            * (1.0 + 1e-9)
        turned *= 1.0 + 1e-9
        room = self.limit - chain
        if room.min(initial=0.0) < 0.0:
            return False
        reach2 = np.divide(room, turned, out=np.full_like(room, np.inf), where=turned > 0.0) ** 2
        influenced, farthest2 = self.shared.farthest_influences()
        return bool(np.all(farthest2 <= reach2[influenced]))

    @property
    def levers(self) -> np.ndarray:
        """(J, J) :func:`chain_levers` of the rig."""
        if self._levers is None:
            path = self.reach_sum[None, :] - self.reach_sum[:, None]
            self._levers = np.where(self.shared.ancestors, path + self.shared.radii[None, :],
                                    0.0)
        return self._levers

    @property
    def levels(self) -> list[np.ndarray]:
        return self.shared.levels

    @property
    def corners(self) -> np.ndarray:
        """(J, 4, 8) each joint's box corners in its bind frame."""
        return self.shared.corners


def refine_between_samples(
    scene: Scene, clip: SkeletalClip, times: np.ndarray, pose: LocalPose, world: np.ndarray,
    segments: Segments, fps: float, tolerance: float, legacy_loop: bool,
    rest: RestRig | None = None,
) -> tuple[np.ndarray, LocalPose, np.ndarray]:
    """Add samples inside frame intervals where players' slerp between per-frame
    samples strays from the program's NLERP between keys by more than ``tolerance`` ×
    the rest diagonal (fast turns over keys several frames apart). ``segments``: where
    the samples ``times`` (with their ``pose`` and model-space ``world``) sit between
    keys (:func:`~mm3d2x.anim.pose.skeletal_local_pose`).

    Intervals the analytic bound keeps within the tolerance are done; the others are
    measured at a quarter, half and three quarters — the skinning matrices of the
    joints the bound does not settle, at the corners of the box around what each
    moves; the worst failing point of an interval becomes a sample (its pose and
    world from the measurement), and the halves are checked again, until none fails.
    ``rest``: the scene's :class:`RestRig`, shared by the bakes of its clips (made
    here when absent or made for another scene). Returns the times, local pose and
    world transforms with the new samples."""
    min_span = JUMP_INTERVAL_FRAMES / fps  # shorter intervals are the first-key jumps
    if pose.scales is not None and pose.scales.shape != pose.translations.shape:
        # rest scales come broadcast over the times: one row per sample to insert into
        pose = LocalPose(pose.translations, pose.rotations,
                         np.broadcast_to(pose.scales, pose.translations.shape).copy())
    rig = _Rig(scene, tolerance, pose.translations, rest)
    # The bound's levers are rigid distances: scaled joints are measured instead.
    rigid = pose.scales is None and not rig.scaled and "rotation" in segments
    arcs = None
    on_frames = rigid and keys_on_frames(segments, int(clip.frame_count))
    if rigid:
        arcs = key_arcs(segments["rotation"][0], int(clip.frame_count),
                        effective_loop(scene, clip, legacy_loop=legacy_loop))
        if settled_by_key_segments(segments, rig, int(clip.frame_count), arcs,
                                   times.shape[0] == int(clip.frame_count) + 1, on_frames):
            return times, pose, world
    # Translations are linear in both; only rotation steps can bend differently. Where
    # the analytic bound applies every interval is bounded (an interval over a key
    # can turn away and back between two close samples); for scaled joints a step
    # below SMALL_TURN radians on every joint is taken to stray by far less than any
    # tolerance (the gap between the two curves shrinks with the square of the step)
    # and left out.
    dots = np.zeros((0, 0))
    if rigid:
        check = np.ones(times.shape[0] - 1, dtype=bool)
        if not on_frames:
            dots = np.abs(np.einsum("njc,njc->nj", pose.rotations[1:], pose.rotations[:-1]))
    else:
        dots = np.abs(np.einsum("njc,njc->nj", pose.rotations[1:], pose.rotations[:-1]))
        check = dots.min(axis=1) < math.cos(SMALL_TURN / 2)
        if not check.any():
            return times, pose, world
    first = True
    added_times: list[np.ndarray] = []
    added_world: list[np.ndarray] = []
    base_times = times
    for _ in range(MAX_SUBFRAME_PASSES):
        rows = np.flatnonzero(check & (np.diff(times) > min_span))
        if rows.size == 0:
            break
        if rigid and arcs is not None:  # what the analytic bound settles needs no measuring
            if on_frames:
                gaps = frame_gaps(segments["rotation"], rows, arcs[1], len(scene.joints))
            else:
                turns = dots[rows] if first else np.abs(np.einsum(
                    "njc,njc->nj", pose.rotations[rows], pose.rotations[rows + 1]))
                gaps = sample_gaps(scene, segments, pose, rows, turns=turns, key_cos=arcs[1])
            bound = joint_bounds(gaps, rig.levers)
            keep = bound.max(axis=1) > rig.limit
            rows, bound = rows[keep], bound[keep]
            if rows.size == 0:
                break
            analytic = np.isfinite(bound).all(axis=1)
        else:
            bound = np.full((rows.size, len(scene.joints)), np.inf)
            analytic = np.zeros(rows.size, dtype=bool)
        first = False
        probe = _measure(scene, clip, rig, times, pose, segments, rows, analytic, bound,
                         legacy_loop)
        bad = probe.error.max(axis=1) > rig.limit
        if not bad.any():
            break
        pick = np.flatnonzero(bad) * _PROBES.size + probe.error[bad].argmax(axis=1)
        new_times = probe.times[pick]
        new_pose = LocalPose(probe.translations[pick], probe.rotations[pick],
                             None if probe.scales is None else probe.scales[pick])
        added_times.append(new_times)
        added_world.append(probe.world[:, pick].swapaxes(0, 1) if rigid else
                           local_to_world(scene, new_pose))
        new_segments = {kind: (tracks, TrackSegments(*(f[pick] for f in (
            seg.cur, seg.nxt, seg.s, seg.span, seg.valid))))
            for kind, (tracks, seg) in probe.segments.items()}
        order = np.argsort(np.concatenate([times, new_times]), kind="stable")
        is_new = order >= times.shape[0]
        times = np.concatenate([times, new_times])[order]
        pose = _merged_pose(pose, new_pose, order)
        segments = {kind: (tracks, TrackSegments(*(np.concatenate([a, b])[order] for a, b in zip(
            (seg.cur, seg.nxt, seg.s, seg.span, seg.valid),
            (new.cur, new.nxt, new.s, new.span, new.valid), strict=True))))
            for kind, (tracks, seg) in segments.items()
            for new in (new_segments[kind][1],)}
        # Only the two halves of each split interval need another look.
        check = is_new[1:] | is_new[:-1]
    if not added_times:
        return times, pose, world
    order = np.argsort(np.concatenate([base_times, *added_times]), kind="stable")
    return times, pose, np.concatenate([world, *added_world])[order]


def keys_on_frames(segments: Segments, frame_count: int) -> bool:
    """Whether every key sits on a whole frame in [0, N), strictly after the one before
    in its track: then each interval between the dense bake's samples (frames, the
    jump samples before first keys, samples added inside frames) lies in one key
    segment of every track, or the track holds there."""
    kinds = [t for t, _ in segments.values()]
    if not kinds:
        return True
    frames = np.concatenate([t.frames for t in kinds]) if len(kinds) > 1 else kinds[0].frames
    if frames.size == 0:
        return True
    steps = np.diff(frames)
    offset = 0
    for t in kinds:  # a track's first key follows no key
        steps[offset + t.starts[int(offset == 0):] - 1] = 1.0
        offset += t.frames.shape[0]
    return bool(frames.min() >= 0.0 and frames.max() < frame_count
                and steps.min(initial=1.0) > 0.0 and (frames == np.floor(frames)).all())


def settled_by_key_segments(segments: Segments, rig: _Rig, frame_count: int,
                            arcs: tuple[np.ndarray, np.ndarray], frames_only: bool,
                            on_frames: bool | None = None) -> bool:
    """Whether the bound settles every frame interval at once, from the keys alone.

    With :func:`keys_on_frames` (``on_frames``, when the caller knows), each interval
    between samples lies in one key segment of every track (or the track holds), so
    its rotation gap is at most that of one frame's window anywhere in the segment:
    Ω the segment's arc and S its frames, the chord of θ over a window of width 1/S
    strays at most (1/S)²/8 · max|θ''| = (1/S)² sin Ω (1 − cos Ω) / (1 + cos Ω)²
    (|θ''| = 2 sin Ω (1 − cos Ω) |1 − 2s| / |v|⁴, |v|² ≥ (1 + cos Ω)/2), and where
    the window is the whole segment (S = 1, ``frames_only``: no jump samples split
    it) exactly :func:`_pace_gap` over [0, 1]. ``arcs``: :func:`key_arcs`."""
    tracks = segments["rotation"][0]
    if tracks.quats is None or tracks.joints.size == 0:
        return True
    if not (keys_on_frames(segments, frame_count) if on_frames is None else on_frames):
        return False
    span, cos = arcs
    sin = np.sqrt(1.0 - cos * cos)
    moving = span > 0.0
    across = span * (1.0 + cos)
    gap = np.divide((2.0 * sin) * (1.0 - cos), across * across, out=np.zeros_like(span),
                    where=moving)
    joint_gap = np.zeros(rig.parents.shape[0])
    for attempt in range(2):
        joint_gap[tracks.joints] = np.maximum.reduceat(gap, tracks.starts)
        if rig.settles(joint_gap):
            return True
        whole = moving & (span == 1.0)
        # The exact gap of a whole segment is about an eighth of the parabola's.
        if attempt or not frames_only or not whole.any() or not rig.settles(joint_gap / 16.0):
            return False
        exact = 2.0 * _pace_gap(cos, sin, np.zeros_like(cos), np.ones_like(cos))
        gap = np.where(whole, exact, gap)
    return False


def _merged_pose(pose: LocalPose, new: LocalPose, order: np.ndarray) -> LocalPose:
    scales = None
    if pose.scales is not None and new.scales is not None:
        scales = np.concatenate([pose.scales, new.scales])[order]
    return LocalPose(np.concatenate([pose.translations, new.translations])[order],
                     np.concatenate([pose.rotations, new.rotations])[order], scales)


class _Probes:
    """Measured points inside intervals (``_PROBES`` of each, interval-major): times,
    the program's local pose, model-space transforms (joint-major, rigid rigs only),
    where they sit between keys, and (k, 3) errors."""

    def __init__(self, times: np.ndarray, translations: np.ndarray, rotations: np.ndarray,
                 scales: np.ndarray | None, world: np.ndarray, segments: Segments,
                 error: np.ndarray) -> None:
        self.times, self.translations, self.rotations = times, translations, rotations
        self.scales, self.world, self.segments, self.error = scales, world, segments, error


def _measure(
    scene: Scene, clip: SkeletalClip, rig: _Rig, times: np.ndarray, pose: LocalPose,
    segments: Segments, rows: np.ndarray, analytic: np.ndarray, bound: np.ndarray,
    legacy_loop: bool,
) -> _Probes:
    """The error at ``_PROBES`` of each interval ``rows``: how far the box corners of
    each joint move between the program's skinning matrix and the one slerp/lerp of the
    samples gives. ``analytic`` intervals lie in one key segment of every track (or it
    holds), so the program's pose there is NLERP of the segment's keys; the others are
    evaluated from the keys. Only joints whose ``bound`` exceeds the limit somewhere
    can fail, so only they are measured."""
    count = rows.size
    frac = np.broadcast_to(_PROBES, (count, _PROBES.size))
    start, end = rows[:, None], rows[:, None] + 1
    at = (times[start] + (times[end] - times[start]) * frac).ravel()
    # Players: lerp translations, slerp rotations between the two samples.
    f = frac.reshape(-1, 1, 1)
    t0, t1 = pose.translations[rows], pose.translations[rows + 1]
    played_t = (np.repeat(t0, _PROBES.size, axis=0)
                + f * np.repeat(t1 - t0, _PROBES.size, axis=0))
    played_r = quat_slerp_repeated(pose.rotations[rows], pose.rotations[rows + 1], frac)
    exact_t, exact_r = played_t.copy(), played_r.copy()
    scales = None if pose.scales is None else np.repeat(pose.scales[rows], _PROBES.size, axis=0)
    # where every probe sits between keys (filled below): new samples keep it
    probe_segments: Segments = {kind: (k_tracks, TrackSegments(*(
        np.zeros((at.size,) + x.shape[1:], x.dtype)
        for x in (k_seg.cur, k_seg.nxt, k_seg.s, k_seg.span, k_seg.valid))))
        for kind, (k_tracks, k_seg) in segments.items()}
    one = np.repeat(analytic, _PROBES.size)
    if one.any():
        # Inside one segment translations are linear in both: only rotations differ.
        tracks, seg = segments["rotation"]
        sub = rows[analytic]
        _, _, s0, s1 = _one_segment(seg, sub)
        s = (np.repeat(s0, _PROBES.size, axis=0) + frac[analytic].reshape(-1, 1)
             * np.repeat(s1 - s0, _PROBES.size, axis=0))
        cur = np.repeat(seg.cur[sub], _PROBES.size, axis=0)
        nxt = np.repeat(seg.nxt[sub], _PROBES.size, axis=0)
        moving = np.repeat(seg.valid[sub] & (seg.span[sub] > 0.0), _PROBES.size, axis=0)
        q_rest = rest_local_trs(scene)[1][tracks.joints]
        quats = tracks.quats
        assert quats is not None  # rotation tracks carry quaternions
        turned = quat_multiply(q_rest[None], quat_nlerp(quats[cur], quats[nxt], s))
        start_r = np.repeat(pose.rotations[sub][:, tracks.joints], _PROBES.size, axis=0)
        exact_r[np.ix_(np.flatnonzero(one), tracks.joints)] = np.where(
            moving[..., None], turned, start_r)
        for kind, (_, k_seg) in segments.items():
            fields = [np.repeat(x[sub], _PROBES.size, axis=0) for x in (
                k_seg.cur, k_seg.nxt, k_seg.s, k_seg.span, k_seg.valid)]
            if kind == "rotation":
                fields[2] = s
            else:  # only the segment is needed later (translations move linearly in it)
                _, _, ts0, ts1 = _one_segment(k_seg, sub)
                fields[2] = (np.repeat(ts0, _PROBES.size, axis=0) + frac[analytic].reshape(-1, 1)
                             * np.repeat(ts1 - ts0, _PROBES.size, axis=0))
            target = probe_segments[kind][1]
            for name, values in zip(("cur", "nxt", "s", "span", "valid"), fields, strict=True):
                getattr(target, name)[one] = values
    if not one.all():
        other: Segments = {}
        exact = skeletal_local_pose(scene, clip, at[~one], legacy_loop=legacy_loop,
                                    segments=other)
        exact_t[~one], exact_r[~one] = exact.translations, exact.rotations
        if scales is not None and exact.scales is not None:
            scales[~one] = exact.scales
        for kind, (_, k_seg) in other.items():
            if kind in probe_segments:  # the same clip: the same kinds of track
                target = probe_segments[kind][1]
                for name in ("cur", "nxt", "s", "span", "valid"):
                    getattr(target, name)[~one] = getattr(k_seg, name)
    # Exact and played composed together, joint-major: (J, 2·probes, 4, 4).
    local = _local_matrices(np.concatenate([exact_t, played_t]),
                            np.concatenate([exact_r, played_r]))
    world = _compose(rig.parents, rig.levels, local)
    joints = np.flatnonzero((bound > rig.limit).any(axis=0))
    probes = at.size
    moved = (world[joints, probes:, :3, :] - world[joints, :probes, :3, :]) \
        @ rig.corners[joints][:, None]  # (j, probes, 3, 8)
    error = np.sqrt(np.einsum("jpac,jpac->jpc", moved, moved)).max(axis=(0, 2))
    return _Probes(at, exact_t, exact_r, scales, world[:, :probes], probe_segments,
                   error.reshape(count, _PROBES.size))
