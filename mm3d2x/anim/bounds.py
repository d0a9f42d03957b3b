"""Bounds of a model over its poses: the box every frame of the given clips stays in."""

from __future__ import annotations

import numpy as np

from ..scene import FrameClip, Scene, SkeletalClip
from .clips import clip_duration, clip_fps
from .evaluate import vertex_positions
from .keyed import frame_times_of
from .pose import skeletal_world_matrices
from .skinning import effective_weights, skinning_matrices


def pose_times(clip: SkeletalClip | FrameClip) -> np.ndarray:
    """Every frame's time of a clip, in seconds, and its end."""
    fps = clip_fps(clip)
    frames = frame_times_of(clip.frame_times, max(int(clip.frame_count), 0)) / fps
    return np.append(frames, clip_duration(clip))


def posed_bounds(scene: Scene, clip_ids: list[str], scale: float = 1.0, *,
                 legacy_loop: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """A box holding the rest pose and each given clip at every frame time and at its
    end, times ``scale``; zeros for a model without vertices.

    Frame clips give the exact box of their poses. Skeletal clips give a containing
    box, as an extent hint needs (it costs frames × joints, not frames × vertices): a
    skinned vertex is a weighted mean of its joints' transforms of it, so it lies in
    the union of each joint's bind-space box of the vertices it moves, carried by the
    joint's skinning transform at that frame (on the shared samples at most 7 % larger
    than the exact box per axis, never smaller)."""
    if scene.vertex_count == 0:
        return np.zeros(3), np.zeros(3)
    rest = np.asarray(scene.positions, np.float64)
    lo, hi = rest.min(axis=0), rest.max(axis=0)
    clips = dict(scene.clips())
    rest_boxes = None
    for cid in clip_ids:
        clip = clips[cid]
        times = pose_times(clip)
        if isinstance(clip, SkeletalClip):
            world = skeletal_world_matrices(scene, clip, times, legacy_loop=legacy_loop)
            if clip.morph is not None:  # morphed first, then skinned: boxes of every morph pose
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
    # Weights on joints the skeleton lacks drop out of the blend unnormalised: such a
    # vertex is a weighted mean of its joints' transforms of it and the origin.
    partial = valid.any(axis=1) & (np.where(valid, weights, 0.0).sum(axis=1) < 1.0 - 1e-9)
    if partial.any():
        static_lo, static_hi = np.minimum(static_lo, 0.0), np.maximum(static_hi, 0.0)
    box_lo = np.full((joint_count, 3), np.inf)
    box_hi = np.full((joint_count, 3), -np.inf)
    rows, slots = np.nonzero(valid)  # every (vertex, joint) pair, grouped by joint
    if rows.size:
        slot_joints = joints[rows, slots]
        order = np.argsort(slot_joints, kind="stable")
        slot_joints, rows = slot_joints[order], rows[order]
        starts = np.flatnonzero(np.r_[True, slot_joints[1:] != slot_joints[:-1]])
        moved = points[:, rows]  # (sources, pairs, 3)
        box_lo[slot_joints[starts]] = np.minimum.reduceat(moved, starts, axis=1).min(axis=0)
        box_hi[slot_joints[starts]] = np.maximum.reduceat(moved, starts, axis=1).max(axis=0)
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
    # A box carried by an affine map x -> Rx + t is bounded by the box of centre
    # Rc + t and half-size |R|h: the same box as its 8 moved corners give.
    centre = (box_lo[used] + box_hi[used]) / 2.0
    half = (box_hi[used] - box_lo[used]) / 2.0
    skin = skinning_matrices(scene, world)[:, used]  # (F, J', 4, 4)
    moved_centre = (skin[..., :3, :3] @ centre[None, :, :, None])[..., 0] + skin[..., :3, 3]
    moved_half = (np.abs(skin[..., :3, :3]) @ half[None, :, :, None])[..., 0]
    flat_lo = (moved_centre - moved_half).reshape(-1, 3)
    flat_hi = (moved_centre + moved_half).reshape(-1, 3)
    return np.minimum(lo, flat_lo.min(axis=0)), np.maximum(hi, flat_hi.max(axis=0))
