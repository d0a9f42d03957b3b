"""glTF skin and nodes → scene joints (rest transforms relative to the parent joint),
bind-pose checks, and the writer's point nodes."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ... import anim
from ...scene import Influences, Joint, Point
from .context import ReadContext


@dataclass(frozen=True)
class Rig:
    """The skeleton MM3D keeps and how the chosen skin binds meshes to it."""

    skin_index: int | None  # the skin kept (None: no skinned mesh drawn)
    joint_nodes: list[int]  # node of each scene joint, in scene joint order
    joints: list[Joint]
    joint_parent: np.ndarray  # (J,) parent joint, -1 for roots
    joint_rest_world: np.ndarray  # (J, 4, 4) rigid
    joint_rest_local: np.ndarray  # (J, 4, 4) relative to the parent joint
    skin_slots: np.ndarray  # scene joint of each slot of the kept skin (-1: none)
    bind_matrices: np.ndarray  # (slots, 4, 4) ``world_j · IBM_j`` at rest
    bind_in_node_space: bool  # the skin binds meshes in their node's own space

    def joint_ancestor(self, ctx: ReadContext, node: int) -> int:
        """The joint a node moves with: itself when a joint, else its nearest joint
        ancestor (-1 for none)."""
        slot = {n: k for k, n in enumerate(self.joint_nodes)}
        p = node
        while p >= 0:
            if p in slot:
                return slot[p]
            p = ctx.parents[p]
        return -1


@dataclass(frozen=True)
class Points:
    """The writer's point nodes and the scene points they hold."""

    nodes: list[int]
    points: list[Point]
    influences: Influences


def read_rig(ctx: ReadContext) -> Rig:
    """Joints, joint hierarchy and the kept skin's bind matrices."""
    skin_index = _chosen_skin(ctx)
    joint_nodes = _joint_nodes(ctx, skin_index)
    if joint_nodes:
        joint_parent = _joint_parent_index(ctx, joint_nodes)
        world = ctx.rigid_world(ctx.rest_world[joint_nodes], "joint rest transforms")
        parent_world = np.where(joint_parent[:, None, None] >= 0,
                                world[np.maximum(joint_parent, 0)], np.eye(4))
        local = anim.rigid_inverse(parent_world) @ world
        joints = _joints(ctx, joint_nodes, joint_parent, local)
    else:
        joint_parent = np.zeros(0, np.int64)
        world = local = np.zeros((0, 4, 4))
        joints = []
    slots = np.full(1, -1, np.int64)
    bind_matrices, bind_in_node_space = np.zeros((0, 4, 4)), False
    if skin_index is not None:
        skin = ctx.doc.items("skins")[skin_index]
        index = {n: k for k, n in enumerate(joint_nodes)}
        slots = np.array([index.get(int(j), -1) for j in skin["joints"]], np.int64)
        bind_matrices, bind_in_node_space = _check_ibms(ctx, skin, skin_index)
    return Rig(skin_index, joint_nodes, joints, joint_parent, world, local, slots,
               bind_matrices, bind_in_node_space)


def read_points(ctx: ReadContext, rig: Rig) -> Points:
    """The writer's points: rest pose in world space and their joint influences."""
    nodes = sorted((i for i in range(len(ctx.nodes))
                    if ctx.reachable[i] and ctx.role(i) == "point"),
                   key=lambda i: int(ctx.extras(ctx.nodes[i]).get("index", 0)))
    joint_count = len(rig.joints)
    points, infl = [], Influences.empty(len(nodes))
    world = ctx.rest_world[nodes] if nodes else np.zeros((0, 4, 4))
    euler = anim.matrix_to_euler_exact(world[:, :3, :3]) if len(world) else np.zeros((0, 3))
    for k, n in enumerate(nodes):
        extras = ctx.extras(ctx.nodes[n])
        points.append(Point(str(extras.get("name", ctx.nodes[n].get("name", ""))),
                            euler[k].copy(), world[k, :3, 3].copy()))
        for slot, (j, w, kind) in enumerate(extras.get("influences", [])[:4]):
            if 0 <= int(j) < joint_count:
                infl.joints[k, slot] = int(j)
                infl.weights[k, slot] = float(w)
                infl.kinds[k, slot] = int(kind)
    return Points(nodes, points, infl)


def _chosen_skin(ctx: ReadContext) -> int | None:
    """The skin MM3D keeps: the first one a drawn mesh uses."""
    used = [int(ctx.nodes[i]["skin"]) for i in ctx.order
            if ctx.reachable[i] and "skin" in ctx.nodes[i] and "mesh" in ctx.nodes[i]]
    if not used:
        return None
    first = used[0]
    others = sorted(set(used) - {first})
    if others:
        ctx.report.warn("skeleton-extra-dropped",
                        f"{len(others)} more skin(s) used; MM3D has one skeleton: "
                        "their meshes are read unskinned (rest pose)")
    return first


def _joint_nodes(ctx: ReadContext, skin_index: int | None) -> list[int]:
    """Nodes that become scene joints, in scene joint order."""
    own = [i for i in range(len(ctx.nodes)) if ctx.role(i) == "joint"]
    if own and all("index" in ctx.extras(ctx.nodes[j]) for j in own):
        # The writer's joint nodes (a skin may be absent: no vertex weighted).
        return sorted(own, key=lambda j: int(ctx.extras(ctx.nodes[j])["index"]))
    joints: list[int] = []
    if skin_index is not None:
        skin = ctx.doc.items("skins")[skin_index]
        joints = [int(j) for j in skin["joints"] if ctx.role(int(j)) != "rest_root"]
        if ctx.own and all("index" in ctx.extras(ctx.nodes[j]) for j in joints):
            return sorted(joints, key=lambda j: int(ctx.extras(ctx.nodes[j])["index"]))
    if not ctx.own:
        joints += [n for n in _rigid_animated_nodes(ctx, skin_index) if n not in set(joints)]
    depth = {j: 0 for j in joints}
    for j in joints:
        p = ctx.parents[j]
        while p >= 0:
            depth[j] += 1
            p = ctx.parents[p]
    return sorted(joints, key=lambda j: depth[j])  # parents before children


def _rigid_animated_nodes(ctx: ReadContext, skin_index: int | None) -> list[int]:
    """Animated nodes that move meshes rigidly (the mesh node or an ancestor of an
    unskinned mesh): MM3D animates geometry only through joints, so each becomes
    a joint with the mesh bound to it."""
    animated = {int(c["target"]["node"]) for a in ctx.doc.items("animations")
                for c in a.get("channels", [])
                if c.get("target", {}).get("node") is not None
                and c["target"].get("path") in ("translation", "rotation", "scale")}
    found: list[int] = []
    for i, n in enumerate(ctx.nodes):
        if "mesh" not in n or not ctx.reachable[i] or (
                skin_index is not None and n.get("skin") == skin_index):
            continue
        p = i
        while p >= 0:
            if p in animated and p not in found:
                found.append(p)
            p = ctx.parents[p]
    return sorted(found)


def _joint_parent_index(ctx: ReadContext, joint_nodes: list[int]) -> np.ndarray:
    slot = {n: k for k, n in enumerate(joint_nodes)}
    parents = np.full(len(joint_nodes), -1, dtype=np.int64)
    for k, n in enumerate(joint_nodes):
        p = ctx.parents[n]
        while p >= 0 and p not in slot:
            p = ctx.parents[p]
        parents[k] = slot.get(p, -1) if p >= 0 else -1
    return parents


def _joints(ctx: ReadContext, joint_nodes: list[int], joint_parent: np.ndarray,
            local: np.ndarray) -> list[Joint]:
    """Scene joints: rest transforms relative to the parent joint, scale removed."""
    euler = anim.matrix_to_euler_exact(local[:, :3, :3])
    joints = []
    for k, n in enumerate(joint_nodes):
        extras = ctx.extras(ctx.nodes[n])
        name = str(extras.get("name", ctx.nodes[n].get("name", f"joint_{k}")))
        joints.append(Joint(name, int(joint_parent[k]), euler[k].copy(),
                            local[k, :3, 3].copy()))
    return joints


def _check_ibms(ctx: ReadContext, skin: dict[str, Any],
                skin_index: int) -> tuple[np.ndarray, bool]:
    """Bind matrices ``world_j · IBM_j`` per skin slot (the transform each joint applies
    to the mesh data at the rest pose), and whether meshes are bound in their node's
    space. The matrices agree (one common matrix) for files whose inverse bind
    matrices match the node rest pose."""
    joints = [int(j) for j in skin["joints"]]
    if "inverseBindMatrices" in skin:
        ibm = ctx.doc.accessor(int(skin["inverseBindMatrices"])).reshape(-1, 4, 4)
        ibm = np.swapaxes(ibm, -1, -2)[: len(joints)]
    else:
        ibm = np.repeat(np.eye(4)[None], len(joints), axis=0)
    bind_matrices = ctx.rest_world[joints] @ ibm
    size = max(1.0, float(np.abs(ctx.rest_world[joints][:, :3, 3]).max(initial=0.0)))
    spread = np.max(np.abs(bind_matrices - bind_matrices[:1]), axis=(1, 2))
    if np.any(spread > 1e-4 * size):
        ctx.report.warn("inverse-bind-mismatch",
                        f"{int((spread > 1e-4 * size).sum())} inverse bind matrice(s) "
                        "disagree with the joints' rest transforms; the rest shape is "
                        "the skin's rest-pose result, animation may differ slightly",
                        section=f"skins[{skin_index}]")
    mesh_nodes = [i for i, n in enumerate(ctx.nodes)
                  if n.get("skin") == skin_index and "mesh" in n]
    # Files binding in the mesh node's own space (the common case) keep the node
    # transform exactly; others follow the skin's rest-pose result.
    in_node_space = bool(np.all(spread <= 1e-4 * size)) and all(
        np.max(np.abs(bind_matrices[0] - ctx.rest_world[m])) <= 1e-4 * size
        for m in mesh_nodes)
    if mesh_nodes and not in_node_space:
        ctx.report.info("skin-bind-space",
                        "the skin binds the mesh in a space other than its node's "
                        "transform; rest geometry follows the skin, as renderers draw it",
                        section=f"skins[{skin_index}]")
    return bind_matrices, in_node_space


def bind_positions(rig: Rig, pos: np.ndarray, slots: np.ndarray, weights: np.ndarray,
                   node_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Skinned vertices where the skin puts them at the rest pose, and the
    per-vertex linear map (for morph deltas)."""
    bm = rig.bind_matrices
    w = np.where((slots >= 0) & (slots < bm.shape[0]), np.maximum(weights, 0.0), 0.0)
    total = w.sum(axis=1, keepdims=True)
    w = np.where(total > 0, w / np.where(total > 0, total, 1.0), 0.0)
    mats = np.einsum("vk,vkab->vab", w, bm[np.clip(slots, 0, bm.shape[0] - 1)])
    none = total[:, 0] <= 0
    mats[none] = node_world
    out = np.einsum("vab,vb->va", mats[:, :3, :3], pos) + mats[:, :3, 3]
    return out, mats[:, :3, :3]
