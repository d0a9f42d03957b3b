"""Bounds of a model over its poses: the box every frame of the given clips stays in."""

from __future__ import annotations

import numpy as np

from ..scene import Scene, SkeletalClip
from .clips import clip_fps
from .evaluate import vertex_positions
from .pose import skeletal_world_matrices
from .skinning import effective_weights, skinning_matrices

#: Skinned vertex positions computed per block of frames (bounds the memory used).
_BLOCK_POSITIONS = 2_000_000


def posed_bounds(scene: Scene, clip_ids: list[str], scale: float = 1.0, *,
                 legacy_loop: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(min, max) over every vertex of the rest pose and of each given clip at every
    frame time ``f / fps`` and at its end, times ``scale``; zeros for no vertices."""
    if scene.vertex_count == 0:
        return np.zeros(3), np.zeros(3)
    rest = np.asarray(scene.positions, np.float64)
    lo, hi = rest.min(axis=0), rest.max(axis=0)
    clips = dict(scene.clips())
    for cid in clip_ids:
        clip = clips[cid]
        fps = clip_fps(clip)
        times = np.arange(max(int(clip.frame_count), 0) + 1) / fps
        if isinstance(clip, SkeletalClip) and clip.morph is None:
            # The same poses vertex_positions gives, a block of frames per call.
            world = skeletal_world_matrices(scene, clip, times, legacy_loop=legacy_loop)
            block = max(1, _BLOCK_POSITIONS // max(1, scene.vertex_count))
            for start in range(0, times.shape[0], block):
                p = _skinned(scene, world[start:start + block])
                if p is not None:
                    lo = np.minimum(lo, p.min(axis=(0, 2)))
                    hi = np.maximum(hi, p.max(axis=(0, 2)))
            continue
        for t in times:
            p = np.asarray(vertex_positions(scene, cid, float(t), legacy_loop=legacy_loop),
                           np.float64)
            lo = np.minimum(lo, p.min(axis=0))
            hi = np.maximum(hi, p.max(axis=0))
    return lo * scale, hi * scale


def _skinned(scene: Scene, world: np.ndarray) -> np.ndarray | None:
    """(n, 3, M) coordinates of the M vertices some joint moves, skinned as
    :func:`~mm3d2x.anim.skinning.skin_positions` does (Σ wₖ Mₖ p), one matrix product
    per joint and influence slot instead of one small product per vertex; None when no
    vertex moves (the rest pose is already counted)."""
    rest = np.asarray(scene.positions, np.float64).reshape(-1, 3)
    joint_count = world.shape[1]
    if len(scene.vertex_influences) != rest.shape[0] or joint_count == 0:
        return None
    joints, weights = effective_weights(scene.vertex_influences)
    weights = np.where((joints >= 0) & (joints < joint_count), weights, 0.0)
    moved = np.flatnonzero(weights.sum(axis=1) > 0.0)
    if moved.size == 0:
        return None
    joints, weights = joints[moved], weights[moved]
    homogeneous = np.concatenate([rest[moved], np.ones((moved.size, 1))], axis=1)  # (M, 4)
    skin = skinning_matrices(scene, world)[..., :3, :]  # (n, J, 3, 4)
    n = world.shape[0]
    out = np.zeros((moved.size, n * 3))  # a row per vertex: whole rows gather fast
    for slot in range(joints.shape[1]):
        rows = np.flatnonzero(weights[:, slot] > 0.0)
        if rows.size == 0:
            continue
        # Vertices of one joint side by side: one (m, 4) @ (4, n·3) product each.
        order = rows[np.argsort(joints[rows, slot], kind="stable")]
        by_joint = joints[order, slot]
        cuts = np.concatenate([[0], np.flatnonzero(np.diff(by_joint)) + 1, [order.size]])
        points = homogeneous[order]  # (m, 4)
        part = np.empty((order.size, n * 3))
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            part[a:b] = points[a:b] @ skin[:, int(by_joint[a])].reshape(n * 3, 4).T
        part *= weights[order, slot][:, None]
        out[order] += part
    return out.T.reshape(n, 3, -1)
