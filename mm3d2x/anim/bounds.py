"""Bounds of a model over its poses: the box every frame of the given clips stays in."""

from __future__ import annotations

import numpy as np

from ..scene import FrameClip, Scene, SkeletalClip
from .clips import clip_duration, clip_fps
from .evaluate import vertex_positions
from .keyed import frame_times_of
from .pose import skeletal_world_matrices
from .skinning import effective_weights, skinning_matrices

#: Vertex poses (vertices × frames) evaluated exactly; past this, skeletal clips get a
#: cheaper bound that still contains every pose (see :func:`posed_bounds`).
EXACT_LIMIT = 1_000_000


def pose_times(clip: SkeletalClip | FrameClip) -> np.ndarray:
    """Every frame's time of a clip, in seconds, and its end."""
    fps = clip_fps(clip)
    frames = frame_times_of(clip.frame_times, max(int(clip.frame_count), 0)) / fps
    return np.append(frames, clip_duration(clip))


def posed_bounds(scene: Scene, clip_ids: list[str], scale: float = 1.0, *,
                 legacy_loop: bool = True, exact_limit: int = EXACT_LIMIT
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(min, max) over every vertex of the rest pose and of each given clip at every
    frame time and at its end, times ``scale``; zeros for a model without vertices.

    Exact while vertices × poses stays within ``exact_limit``. Past it, a skeletal
    clip's poses are bounded by each joint's box of the vertices it moves, carried by
    the joint's skinning transform at every frame: a skinned vertex is a weighted mean
    of its joints' transforms of it, so it lies in that box of boxes (larger than the
    exact bound, never smaller)."""
    if scene.vertex_count == 0:
        return np.zeros(3), np.zeros(3)
    rest = np.asarray(scene.positions, np.float64)
    lo, hi = rest.min(axis=0), rest.max(axis=0)
    clips = dict(scene.clips())
    plans = [(cid, clips[cid], pose_times(clips[cid])) for cid in clip_ids]
    exact = scene.vertex_count * sum(len(t) for _c, _k, t in plans) <= exact_limit
    rest_boxes = None
    for cid, clip, times in plans:
        if isinstance(clip, SkeletalClip) and not exact:
            world = skeletal_world_matrices(scene, clip, times, legacy_loop=legacy_loop)
            if clip.morph is not None:
                shapes = [rest] + [vertex_positions(scene, clip.morph, t, legacy_loop=legacy_loop)
                                   for t in pose_times(clip.morph)]
                boxes = _joint_boxes(scene, world.shape[1], shapes)
            else:
                rest_boxes = rest_boxes or _joint_boxes(scene, world.shape[1], [rest])
                boxes = rest_boxes
            if boxes is None:
                continue
            box_lo, box_hi = _skinned_box(scene, world, boxes)
        else:
            poses = [np.asarray(vertex_positions(scene, cid, float(t), legacy_loop=legacy_loop))
                     for t in times]
            box_lo = np.min([p.min(axis=0) for p in poses], axis=0)
            box_hi = np.max([p.max(axis=0) for p in poses], axis=0)
        lo, hi = np.minimum(lo, box_lo), np.maximum(hi, box_hi)
    return lo * scale, hi * scale


def _joint_boxes(scene: Scene, joint_count: int, sources: list[np.ndarray]
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """Per joint, the box of the ``sources`` vertices it moves ((J, 3) min and max,
    inf where it moves none), and the box of the vertices no joint moves; None when the
    model is not skinned."""
    points = np.stack([np.asarray(src, np.float64).reshape(-1, 3) for src in sources])
    if len(scene.vertex_influences) != scene.vertex_count or joint_count == 0:
        flat = points.reshape(-1, 3)
        return None if flat.size == 0 else (np.zeros((0, 3)), np.zeros((0, 3)),
                                            flat.min(axis=0), flat.max(axis=0))
    joints, weights = effective_weights(scene.vertex_influences)
    valid = (joints >= 0) & (joints < joint_count) & (weights > 0)
    still = ~valid.any(axis=1)
    static_lo, static_hi = np.full(3, np.inf), np.full(3, -np.inf)
    if still.any():
        static_lo = points[:, still].reshape(-1, 3).min(axis=0)
        static_hi = points[:, still].reshape(-1, 3).max(axis=0)
    box_lo = np.full((joint_count, 3), np.inf)
    box_hi = np.full((joint_count, 3), -np.inf)
    for k in range(joints.shape[1]):  # each influence slot: its joint's box grows
        rows = np.flatnonzero(valid[:, k])
        if rows.size:
            shapes = points[:, rows].reshape(-1, 3)
            slot_joints = np.tile(joints[rows, k], len(sources))
            np.minimum.at(box_lo, slot_joints, shapes)
            np.maximum.at(box_hi, slot_joints, shapes)
    return box_lo, box_hi, static_lo, static_hi


def _skinned_box(scene: Scene, world: np.ndarray,
                 boxes: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
                 ) -> tuple[np.ndarray, np.ndarray]:
    """A box holding every vertex skinned by each of the (F, J, 4, 4) world poses,
    from :func:`_joint_boxes`."""
    box_lo, box_hi, lo, hi = boxes
    used = np.flatnonzero(np.isfinite(box_lo[:, 0])) if len(box_lo) else np.zeros(0, np.int64)
    if used.size == 0:
        return lo, hi
    pick = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)], bool)  # (8, 3)
    corners = np.where(pick[None], box_hi[used, None, :], box_lo[used, None, :])
    skin = skinning_matrices(scene, world)[:, used]  # (F, J', 4, 4)
    moved_corners = np.einsum("fjab,jcb->fjca", skin[..., :3, :3], corners) \
        + skin[:, :, None, :3, 3]
    flat = moved_corners.reshape(-1, 3)
    return np.minimum(lo, flat.min(axis=0)), np.maximum(hi, flat.max(axis=0))
