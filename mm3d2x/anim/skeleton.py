"""The rest skeleton (spec section 4): parents checked, topological order, rest matrices.

The program composes joints in index order, which is only right when parents come
first; here the hierarchy is evaluated topologically instead. Forward references are
reported as warnings; self, cyclic and invalid parents become roots (error entries).
"""

from __future__ import annotations

import numpy as np

from ..limits import parent_depths
from ..report import Report
from ..scene import Scene
from .rotations import euler_matrix4


def _stored_parents(scene: Scene) -> np.ndarray:
    return np.array([int(j.parent) for j in scene.joints], dtype=np.int64)


def joint_parents(scene: Scene, report: Report | None = None) -> np.ndarray:
    """(J,) parent per joint, with self, cyclic and invalid parents made roots (-1),
    each reported.

    Invalid means < −1 or >= J. In a cycle, the joint with the lowest index becomes
    the root (one link removed per cycle, so the rest of the chain keeps its shape).
    """
    # Python lists while walking: indexing a numpy array one element at a time costs
    # several times more than a list.
    parents: list[int] = _stored_parents(scene).tolist()
    count = len(parents)
    names = [j.name for j in scene.joints]
    for j in range(count):
        p = parents[j]
        if p == -1:
            continue
        if p == j:
            parents[j] = -1
            if report is not None:
                report.error("joint-parent-self-rooted",
                             f"joint {j} ({names[j]!r}) is its own parent; made a root",
                             section="joints")
        elif p < -1 or p >= count:
            parents[j] = -1
            if report is not None:
                report.error("joint-parent-invalid-rooted",
                             f"joint {j} ({names[j]!r}) has parent index {p}; made a root",
                             section="joints")
        elif p > j and report is not None:
            report.warn("joint-parent-forward",
                        f"joint {j} ({names[j]!r}) has a later joint ({p}) as parent; "
                        "evaluated topologically", section="joints")
    # Cycle detection: colour walk along parent links.
    state = [0] * count  # 0 unvisited, 1 on current path, 2 done
    for start in range(count):
        path: list[int] = []
        j = start
        while j != -1 and state[j] == 0:
            state[j] = 1
            path.append(j)
            j = parents[j]
        if j != -1 and state[j] == 1:
            cycle = path[path.index(j):]
            root = min(cycle)
            parents[root] = -1
            if report is not None:
                report.error("joint-parent-cycle",
                             f"joints {sorted(cycle)} form a parent cycle; joint {root} "
                             f"({names[root]!r}) made a root", section="joints")
        for k in path:
            state[k] = 2
    return np.array(parents, dtype=np.int64)


def joint_depths(parents: np.ndarray) -> np.ndarray:
    """(J,) distance of each joint from its root, for acyclic ``parents`` (linear in
    the joint count, however deep the chain)."""
    return parent_depths(parents)


def depth_levels(parents: np.ndarray) -> list[np.ndarray]:
    """Joints grouped by depth, roots first: each level only needs earlier levels."""
    if parents.shape[0] == 0:
        return []
    depth = joint_depths(parents)
    return [np.flatnonzero(depth == d) for d in range(int(depth.max()) + 1)]


def joint_order(scene: Scene, report: Report | None = None) -> np.ndarray:
    """(J,) joint indices, every parent before its children."""
    parents = joint_parents(scene, report)
    return np.argsort(joint_depths(parents), kind="stable").astype(np.int64)


def rest_scales(scene: Scene) -> np.ndarray | None:
    """(J, 3) rest scales of the joints, ``None`` when every one is 1."""
    scales = np.array([getattr(j, "scale", np.ones(3)) for j in scene.joints],
                      dtype=np.float64).reshape(-1, 3)
    return None if bool((scales == 1.0).all()) else scales


def rest_local_matrices(scene: Scene) -> np.ndarray:
    """(J, 4, 4) ``T(translation) · R(rotation) · S(scale)`` of every joint."""
    if not scene.joints:
        return np.zeros((0, 4, 4), dtype=np.float64)
    rot = np.array([j.rotation for j in scene.joints], dtype=np.float64).reshape(-1, 3)
    trans = np.array([j.translation for j in scene.joints], dtype=np.float64).reshape(-1, 3)
    m = euler_matrix4(rot, trans)
    scales = rest_scales(scene)
    if scales is not None:
        m[:, :3, :3] = m[:, :3, :3] * scales[:, None, :]
    return m


def compose_hierarchy(parents: np.ndarray, local: np.ndarray) -> np.ndarray:
    """(..., J, 4, 4) model-space transforms from local ones, level by level."""
    world = np.array(local, dtype=np.float64, copy=True)
    for level in depth_levels(parents)[1:]:
        world[..., level, :, :] = world[..., parents[level], :, :] @ local[..., level, :, :]
    return world


def rest_world_matrices(scene: Scene, report: Report | None = None) -> np.ndarray:
    """(J, 4, 4) model-space rest (= bind) transforms, parents composed topologically."""
    return compose_hierarchy(joint_parents(scene, report), rest_local_matrices(scene))
