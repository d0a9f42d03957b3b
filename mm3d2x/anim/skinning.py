"""Skinning (spec section 6): vertices, corner normals and points under a pose."""

from __future__ import annotations

import numpy as np

from ..report import Report
from ..scene import Influences, Scene
from .rotations import (
    affine_inverse,
    euler_matrix4,
    euler_to_matrix,
    matrix_to_euler,
)
from .skeleton import rest_world_matrices

#: Influence weights at or below this are ignored when skinning vertices.
WEIGHT_EPSILON = 1e-5
#: Vertices skinned per block when many poses are evaluated at once (bounds memory).
_BLOCK_ELEMENTS = 4_000_000


def _valid_joints(joints: np.ndarray, joint_count: int) -> np.ndarray:
    return (joints >= 0) & (joints < joint_count)


def effective_weights(influences: Influences) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4) joints and (N, 4) weights normalised over entries > 1e-5 (others 0,
    joint kept); a row of zeros means "stays at rest"."""
    joints = np.asarray(influences.joints, dtype=np.int64)
    w = np.asarray(influences.weights, dtype=np.float64)
    used = (joints >= 0) & (w > WEIGHT_EPSILON)
    w = np.where(used, w, 0.0)
    total = w.sum(axis=1, keepdims=True)
    ok = total > WEIGHT_EPSILON
    return joints.copy(), np.where(ok, w / np.where(ok, total, 1.0), 0.0)


def skinning_matrices(scene: Scene, world: np.ndarray) -> np.ndarray:
    """(..., J, 4, 4) ``world · rest_world⁻¹``."""
    inv_bind = affine_inverse(rest_world_matrices(scene))
    return np.asarray(world, dtype=np.float64) @ inv_bind


def _gather_safe(joints: np.ndarray, joint_count: int) -> np.ndarray:
    return np.where(_valid_joints(joints, joint_count), joints, 0)


def _blend_slots(mats: np.ndarray, joints: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Σₖ weights[:, k] · mats[:, joints[:, k]] for (n, J, a, b) mats → (n, N, a, b)."""
    acc = np.zeros((mats.shape[0], joints.shape[0]) + mats.shape[2:])
    for k in range(joints.shape[1]):
        wk = weights[:, k]
        if not np.any(wk):
            continue
        acc += wk[None, :, None, None] * mats[:, joints[:, k]]
    return acc


def skin_positions(scene: Scene, world: np.ndarray, positions: np.ndarray | None = None
                   ) -> np.ndarray:
    """Linear-blend skinned vertex positions: (J,4,4) → (V,3), (n,J,4,4) → (n,V,3).
    ``positions``: the (V, 3) vertices to skin (default: the rest mesh)."""
    world = np.asarray(world, dtype=np.float64)
    single = world.ndim == 3
    if single:
        world = world[None]
    source = scene.positions if positions is None else positions
    rest = np.asarray(source, dtype=np.float64).reshape(-1, 3)
    n, v_count, j_count = world.shape[0], rest.shape[0], world.shape[1]
    out = np.broadcast_to(rest, (n, v_count, 3)).copy()
    if v_count == 0 or j_count == 0 or len(scene.vertex_influences) != v_count:
        return out[0] if single else out
    joints, weights = effective_weights(scene.vertex_influences)
    weights = np.where(_valid_joints(joints, j_count), weights, 0.0)
    moved = weights.sum(axis=1) > 0.0
    if moved.any():
        skin = skinning_matrices(scene, world)[..., :3, :]  # (n, J, 3, 4)
        rows_all = None if moved.all() else np.flatnonzero(moved)
        total = v_count if rows_all is None else rows_all.size
        block = max(1, _BLOCK_ELEMENTS // max(1, n * 12))
        for lo in range(0, total, block):
            rows = (slice(lo, min(lo + block, total)) if rows_all is None
                    else rows_all[lo:lo + block])
            jj = _gather_safe(joints[rows], j_count)
            # Blend the 3×4 matrices, then apply once: Σ wᵢ Mᵢ p = (Σ wᵢ Mᵢ) p.
            blended = _blend_slots(skin, jj, weights[rows])
            p = rest[rows]
            out[:, rows] = (blended[..., :3] @ p[None, :, :, None])[..., 0] + blended[..., 3]
    return out[0] if single else out


def skin_corner_normals(scene: Scene, world: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Rotate (T, 3, 3) corner normals by the blended joint rotations (spec 6.3).

    All influences count (no weight threshold); the blend is normalised, so dividing
    by Σw changes nothing. Vertices without influences, or whose blend cancels out,
    keep their normal. ``world`` (J,4,4) → (T,3,3); (n,J,4,4) → (n,T,3,3).
    """
    world = np.asarray(world, dtype=np.float64)
    single = world.ndim == 3
    if single:
        world = world[None]
    normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3, 3)
    n, j_count = world.shape[0], world.shape[1]
    out = np.broadcast_to(normals, (n,) + normals.shape).copy()
    if j_count == 0 or len(scene.vertex_influences) != scene.vertex_count:
        return out[0] if single else out
    inf = scene.vertex_influences
    valid = _valid_joints(inf.joints, j_count)
    w = np.where(valid, inf.weights, 0.0)
    rot = skinning_matrices(scene, world)[..., :3, :3]  # (n, J, 3, 3)
    vert_blend = _blend_slots(rot, _gather_safe(inf.joints, j_count), w)
    corner_vertices = np.asarray(scene.triangles, dtype=np.int64).reshape(-1)
    blend = vert_blend[:, corner_vertices].reshape(n, -1, 3, 3, 3)
    turned = np.einsum("ntcab,tcb->ntca", blend, normals)
    length = np.linalg.norm(turned, axis=-1, keepdims=True)
    has_inf = np.asarray(valid.any(axis=1))[corner_vertices].reshape(-1, 3)
    keep = (~has_inf)[None, ..., None] | (length <= 1e-12)
    out = np.where(keep, out, turned / np.where(length > 0.0, length, 1.0))
    return out[0] if single else out


def rest_point_matrices(scene: Scene) -> np.ndarray:
    """(P, 4, 4) model-space rest transforms of the points."""
    if not scene.points:
        return np.zeros((0, 4, 4), dtype=np.float64)
    rot = np.array([p.rotation for p in scene.points], dtype=np.float64).reshape(-1, 3)
    pos = np.array([p.position for p in scene.points], dtype=np.float64).reshape(-1, 3)
    m = euler_matrix4(rot, pos)
    scl = np.array([getattr(p, "scale", np.ones(3)) for p in scene.points],
                   dtype=np.float64).reshape(-1, 3)
    if not bool((scl == 1.0).all()):
        m[:, :3, :3] = m[:, :3, :3] * scl[:, None, :]
    return m


def pose_points(scene: Scene, world: np.ndarray, report: Report | None = None, *,
                base: np.ndarray | None = None) -> np.ndarray:
    """(P, 4, 4) or (n, P, 4, 4) model-space point transforms under a skeletal pose.

    One influence: rigid, ``S_j · P``. Several: translations averaged by weight and
    each rotation axis blended and normalised, then passed through Euler angles as the
    program does (a warning: no exact node equivalent). Σw ≤ 0: the program moves
    the point to the origin; here it keeps its rest pose (a warning). ``base``: the
    (P, 4, 4) point transforms to skin (default: the rest pose).
    """
    world = np.asarray(world, dtype=np.float64)
    single = world.ndim == 3
    if single:
        world = world[None]
    rest = rest_point_matrices(scene) if base is None else np.asarray(base, np.float64)
    n, j_count = world.shape[0], world.shape[1]
    out = np.broadcast_to(rest, (n,) + rest.shape).copy()
    if rest.shape[0] == 0 or j_count == 0 or len(scene.point_influences) != rest.shape[0]:
        return out[0] if single else out
    inf = scene.point_influences
    valid = _valid_joints(inf.joints, j_count)
    count = valid.sum(axis=1)
    w = np.where(valid, inf.weights, 0.0)
    total = w.sum(axis=1)
    skin = skinning_matrices(scene, world)
    jj = _gather_safe(inf.joints, j_count)
    per_inf = skin[:, jj] @ rest[None, :, None]  # (n, P, 4, 4, 4)

    rigid = np.flatnonzero(count == 1)
    if rigid.size:
        slot = np.argmax(valid[rigid], axis=1)
        out[:, rigid] = per_inf[:, rigid, slot]

    multi = count > 1
    bad = np.flatnonzero(multi & (total <= 0.0))
    blend = np.flatnonzero(multi & (total > 0.0))
    if report is not None:
        names = [p.name for p in scene.points]
        for i in np.flatnonzero(multi):
            report.warn("point-multi-influence",
                        f"point {i} ({names[i]!r}) follows {int(count[i])} joints; its "
                        "pose is blended per frame (no exact joint attachment)",
                        section="points")
        for i in bad:
            report.warn("point-weights-nonpositive",
                        f"point {i} ({names[i]!r}) has influence weights summing to "
                        f"{total[i]:g}; kept at its rest pose", section="points")
    if blend.size:
        wb = w[blend]
        m = per_inf[:, blend]  # (n, b, 4, 4, 4)
        pos = np.einsum("bk,nbka->nba", wb, m[..., :3, 3]) / total[blend][None, :, None]
        axes = np.einsum("bk,nbkac->nbac", wb, m[..., :3, :3])
        axes = axes / np.maximum(np.linalg.norm(axes, axis=-2, keepdims=True), 1e-300)
        rot = euler_to_matrix(matrix_to_euler(axes))
        out[:, blend, :3, :3] = rot
        out[:, blend, :3, 3:4] = pos[..., None]  # a slice keeps the (n, b) axes in place
    return out[0] if single else out
