"""Joints → glTF node hierarchy and skin; points → nodes (spec 6.4, 6.5)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ... import anim
from ...report import Report
from ...scene import Scene
from ...skin import SkinWeights, usable_weights
from ...skin import needs_rest_root as shared_needs_rest_root

#: Node extras key naming what a node stands for ("joint", "point", "rest_root", "mesh").
ROLE = "mm3d_role"


@dataclass
class NodeLayout:
    """Node indices of everything the scene's skeleton and points became."""

    joint_nodes: list[int] = field(default_factory=list)
    point_nodes: list[int] = field(default_factory=list)
    #: Extra never-animated joint binding unweighted vertices / joining several roots.
    rest_root: int | None = None
    #: Scene joint → skin joint slot (scene order; the rest root comes last).
    skin_joint_count: int = 0
    root_nodes: list[int] = field(default_factory=list)
    #: For each point: joint it is attached to (single influence), else -1.
    point_parent_joint: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    #: Scaled model-space rest (bind) matrices of the joints.
    rest_world: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))


def unit_quats(q: np.ndarray) -> np.ndarray:
    """Quaternions normalised in float64, then stored as float32."""
    q = np.asarray(q, np.float64)
    # The Euclidean length summed left to right, as numpy's norm sums four values
    # (written out: a reduction over a length-4 axis runs one tiny loop per row).
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    n = np.sqrt(w * w + x * x + y * y + z * z)[..., None]
    n[n == 0] = 1.0
    return (q / n).astype(np.float32)


def trs_json(translation: np.ndarray, rotation: np.ndarray,
             scale: np.ndarray | None = None) -> dict[str, Any]:
    """Node ``translation``/``rotation``/``scale`` as float32 values, identity parts
    omitted."""
    out: dict[str, Any] = {}
    t = np.asarray(translation, np.float64).astype(np.float32)
    q = unit_quats(rotation)
    if np.any(t != 0):
        out["translation"] = [float(v) for v in t]
    if not (q[0] == 0 and q[1] == 0 and q[2] == 0 and q[3] == 1):
        out["rotation"] = [float(v) for v in q]
    if scale is not None and np.any(np.asarray(scale) != 1.0):
        out["scale"] = [float(v) for v in np.asarray(scale, np.float64).astype(np.float32)]
    return out


def trs_json_rows(translations: np.ndarray, rotations: np.ndarray,
                  scales: np.ndarray | None = None) -> list[dict[str, Any]]:
    """:func:`trs_json` of each row of (N, 3) translations, (N, 4) rotations and
    (N, 3) scales, in one pass over the arrays (the same values, row by row)."""
    t = np.asarray(translations, np.float64).reshape(-1, 3).astype(np.float32)
    q = unit_quats(np.asarray(rotations, np.float64).reshape(-1, 4))
    moved = (t != 0).any(axis=1).tolist()
    turned = (~((q[:, 0] == 0) & (q[:, 1] == 0) & (q[:, 2] == 0) & (q[:, 3] == 1))).tolist()
    t_rows, q_rows = t.tolist(), q.tolist()
    if scales is None:
        scaled = [False] * len(t_rows)
        s_rows: list[list[float]] = []
    else:
        s = np.asarray(scales, np.float64).reshape(-1, 3)
        scaled = (s != 1.0).any(axis=1).tolist()
        s_rows = s.astype(np.float32).tolist()
    out: list[dict[str, Any]] = []
    for i, t_row in enumerate(t_rows):
        row: dict[str, Any] = {}
        if moved[i]:
            row["translation"] = t_row
        if turned[i]:
            row["rotation"] = q_rows[i]
        if scaled[i]:
            row["scale"] = s_rows[i]
        out.append(row)
    return out


def needs_rest_root(scene: Scene, parents: np.ndarray, vertices: np.ndarray,
                    skin: SkinWeights | None = None) -> bool:
    """An extra root joint is needed for exported vertices without influence, or (glTF
    only) to give several root joints one common skeleton root."""
    if len(scene.joints) == 0:
        return False
    roots = int((parents < 0).sum())
    return roots > 1 or len(vertices) == 0 or shared_needs_rest_root(scene, vertices, skin)


def point_attachment(scene: Scene) -> np.ndarray:
    """Joint each point is rigidly attached to (exactly one influence with a positive
    weight on an existing joint), else -1."""
    infl = scene.point_influences
    n = len(scene.points)
    out = np.full(n, -1, dtype=np.int64)
    if len(infl) != n or n == 0:
        return out
    used = infl.joints >= 0
    single = used.sum(axis=1) == 1
    slot = np.argmax(used, axis=1)
    rows = np.arange(n)
    joint = infl.joints[rows, slot]
    weight = infl.weights[rows, slot]
    ok = single & (weight > 0) & (joint < len(scene.joints))
    out[ok] = joint[ok]
    return out


def point_influenced(scene: Scene) -> np.ndarray:
    """Whether each point has any influence (then skeletal clips move it)."""
    infl = scene.point_influences
    if len(infl) != len(scene.points):
        return np.zeros(len(scene.points), dtype=bool)
    return np.asarray((infl.joints >= 0).any(axis=1))


def point_influence_extras(scene: Scene, index: int) -> list[list[Any]]:
    """A point's influences as [joint, weight, kind] rows, for node extras."""
    infl = scene.point_influences
    if len(infl) != len(scene.points):
        return []
    return [[int(j), float(w), int(k)] for j, w, k in
            zip(infl.joints[index], infl.weights[index], infl.kinds[index], strict=True)
            if j >= 0]


def add_skeleton_nodes(nodes: list[dict[str, Any]], scene: Scene, names: list[str],
                       parents: np.ndarray, with_rest_root: bool,
                       report: Report) -> NodeLayout:
    """Append joint nodes (rest TRS), the rest root when asked, and link children."""
    layout = NodeLayout()
    order = anim.joint_order(scene)
    base = len(nodes)
    node_of = np.empty(len(scene.joints), dtype=np.int64)
    node_of[order] = base + np.arange(len(order))
    quats = anim.euler_to_quat(np.array([j.rotation for j in scene.joints], np.float64)
                               .reshape(-1, 3))
    trs = trs_json_rows(np.array([j.translation for j in scene.joints], np.float64),
                        quats, np.array([j.scale for j in scene.joints], np.float64))
    for j in order:
        joint = scene.joints[j]
        node = {"name": names[j]}
        node.update(trs[j])
        node["extras"] = {ROLE: "joint", "name": joint.name, "index": int(j)}
        nodes.append(node)
    layout.joint_nodes = [int(n) for n in node_of]
    for j in order:
        p = parents[j]
        if p >= 0:
            nodes[node_of[p]].setdefault("children", []).append(int(node_of[j]))
    roots = [int(node_of[j]) for j in order if parents[j] < 0]
    if with_rest_root:
        rest = len(nodes)
        nodes.append({"name": names[len(scene.joints)], "children": roots,
                      "extras": {ROLE: "rest_root"}})
        layout.rest_root = rest
        layout.root_nodes = [rest]
        layout.skin_joint_count = len(scene.joints) + 1
    else:
        layout.root_nodes = roots
        layout.skin_joint_count = len(scene.joints)
    layout.rest_world = anim.rest_world_matrices(scene)
    return layout


def inverse_bind_matrices(layout: NodeLayout) -> np.ndarray:
    """(J[+1], 16) float32 column-major inverse bind matrices (rest root: identity)."""
    inv = anim.affine_inverse(layout.rest_world)  # rigid unless joints have a rest scale
    if layout.rest_root is not None:
        inv = np.concatenate([inv, np.eye(4)[None]], axis=0)
    cols = np.swapaxes(inv, -1, -2).reshape(-1, 16).astype(np.float32)
    cols[:, [3, 7, 11]] = 0.0
    cols[:, 15] = 1.0
    return cols


def skin_attributes(scene: Scene, source_vertex: np.ndarray, rest_slot: int | None,
                    joint_count: int, skin: SkinWeights | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """JOINTS_0 (smallest unsigned type) and WEIGHTS_0 (float32 summing to 1 within
    2e-7) of every glTF vertex; unweighted vertices go to the rest root slot
    (``skin``: the scene's usable weights when the caller has them)."""
    if skin is None:
        skin = usable_weights(scene)
    joints = skin.joints[source_vertex].copy()
    weights = skin.weights[source_vertex].copy()
    total = weights.sum(axis=1)
    empty = total <= 0
    if empty.any():
        if rest_slot is None:
            raise ValueError("unweighted vertices need the rest root joint")
        joints[empty, 0] = rest_slot
        weights[empty, 0] = 1.0
        total[empty] = 1.0
    w32 = (weights / total[:, None]).astype(np.float32)
    # Put the float32 rounding residue on the largest weight (validators sum in f32).
    big = np.argmax(w32, axis=1)
    rows = np.arange(w32.shape[0])
    rest = w32.copy()
    rest[rows, big] = 0
    others = rest.sum(axis=1, dtype=np.float32)
    w32[rows, big] = np.float32(1.0) - others
    jtype = np.uint8 if joint_count <= 256 else np.uint16
    return joints.astype(jtype), w32
