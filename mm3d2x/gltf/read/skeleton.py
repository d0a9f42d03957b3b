"""glTF skin and nodes → scene joints (rest transforms relative to the parent joint),
bind-pose checks, and the writer's point nodes."""

from __future__ import annotations

from typing import Any

import numpy as np

from ... import anim
from ...scene import Influences, Joint, Point
from .base import ReaderBase


class SkeletonPart(ReaderBase):
    """Joints, skin slots, bind matrices and points."""

    # Chosen by the reader before the joints, geometry and clips are read.
    skin_index: int | None
    joint_nodes: list[int]
    point_nodes: list[int]

    def _chosen_skin(self) -> int | None:
        """The skin MM3D keeps: the first one a drawn mesh uses."""
        used = [int(self.nodes[i]["skin"]) for i in self.order
                if self.reachable[i] and "skin" in self.nodes[i] and "mesh" in self.nodes[i]]
        if not used:
            return None
        first = used[0]
        others = sorted(set(used) - {first})
        if others:
            self.report.warn("skeleton-extra-dropped",
                             f"{len(others)} more skin(s) used; MM3D has one skeleton: "
                             "their meshes are read unskinned (rest pose)")
        return first

    def _joint_nodes(self) -> list[int]:
        """Nodes that become scene joints, in scene joint order."""
        own = [i for i in range(len(self.nodes)) if self._role(i) == "joint"]
        if own and all("index" in self._extras(self.nodes[j]) for j in own):
            # The writer's joint nodes (a skin may be absent: no vertex weighted).
            return sorted(own, key=lambda j: int(self._extras(self.nodes[j])["index"]))
        joints: list[int] = []
        if self.skin_index is not None:
            skin = self.doc.items("skins")[self.skin_index]
            joints = [int(j) for j in skin["joints"] if self._role(int(j)) != "rest_root"]
            if self.own and all("index" in self._extras(self.nodes[j]) for j in joints):
                return sorted(joints, key=lambda j: int(self._extras(self.nodes[j])["index"]))
        if not self.own:
            joints += [n for n in self._rigid_animated_nodes() if n not in set(joints)]
        depth = {j: 0 for j in joints}
        for j in joints:
            p = self.parents[j]
            while p >= 0:
                depth[j] += 1
                p = self.parents[p]
        return sorted(joints, key=lambda j: depth[j])  # parents before children

    def _rigid_animated_nodes(self) -> list[int]:
        """Animated nodes that move meshes rigidly (the mesh node or an ancestor of an
        unskinned mesh): MM3D animates geometry only through joints, so each becomes
        a joint with the mesh bound to it."""
        animated = {int(c["target"]["node"]) for a in self.doc.items("animations")
                    for c in a.get("channels", [])
                    if c.get("target", {}).get("node") is not None
                    and c["target"].get("path") in ("translation", "rotation", "scale")}
        found: list[int] = []
        for i, n in enumerate(self.nodes):
            if "mesh" not in n or not self.reachable[i] or (
                    self.skin_index is not None and n.get("skin") == self.skin_index):
                continue
            p = i
            while p >= 0:
                if p in animated and p not in found:
                    found.append(p)
                p = self.parents[p]
        return sorted(found)

    def _joint_parent_index(self) -> np.ndarray:
        slot = {n: k for k, n in enumerate(self.joint_nodes)}
        parents = np.full(len(self.joint_nodes), -1, dtype=np.int64)
        for k, n in enumerate(self.joint_nodes):
            p = self.parents[n]
            while p >= 0 and p not in slot:
                p = self.parents[p]
            parents[k] = slot.get(p, -1) if p >= 0 else -1
        return parents

    def _joints(self) -> list[Joint]:
        """Scene joints: rest transforms relative to the parent joint, scale removed."""
        if not self.joint_nodes:
            return []
        self.joint_parent = self._joint_parent_index()
        world = self._rigid_world(self.rest_world[self.joint_nodes], "joint rest transforms")
        self.joint_rest_world = world
        parent_world = np.where(self.joint_parent[:, None, None] >= 0,
                                world[np.maximum(self.joint_parent, 0)], np.eye(4))
        local = anim.rigid_inverse(parent_world) @ world
        euler = anim.matrix_to_euler_exact(local[:, :3, :3])
        self.joint_rest_local = local
        joints = []
        for k, n in enumerate(self.joint_nodes):
            extras = self._extras(self.nodes[n])
            name = str(extras.get("name", self.nodes[n].get("name", f"joint_{k}")))
            joints.append(Joint(name, int(self.joint_parent[k]), euler[k].copy(),
                                local[k, :3, 3].copy()))
        return joints

    def _skin_slots(self) -> np.ndarray:
        if self.skin_index is None:
            return np.full(1, -1, np.int64)
        skin = self.doc.items("skins")[self.skin_index]
        index = {n: k for k, n in enumerate(self.joint_nodes)}
        slots = np.array([index.get(int(j), -1) for j in skin["joints"]], np.int64)
        self._check_ibms(skin)
        return slots

    def _check_ibms(self, skin: dict[str, Any]) -> None:
        """Bind matrices ``world_j · IBM_j`` per skin slot: the transform each joint
        applies to the mesh data at the rest pose. They agree (one common matrix) for
        files whose inverse bind matrices match the node rest pose."""
        joints = [int(j) for j in skin["joints"]]
        if "inverseBindMatrices" in skin:
            ibm = self.doc.accessor(int(skin["inverseBindMatrices"])).reshape(-1, 4, 4)
            ibm = np.swapaxes(ibm, -1, -2)[: len(joints)]
        else:
            ibm = np.repeat(np.eye(4)[None], len(joints), axis=0)
        self.bind_matrices = self.rest_world[joints] @ ibm
        size = max(1.0, float(np.abs(self.rest_world[joints][:, :3, 3]).max(initial=0.0)))
        spread = np.max(np.abs(self.bind_matrices - self.bind_matrices[:1]), axis=(1, 2))
        if np.any(spread > 1e-4 * size):
            self.report.warn("inverse-bind-mismatch",
                             f"{int((spread > 1e-4 * size).sum())} inverse bind matrice(s) "
                             "disagree with the joints' rest transforms; the rest shape is "
                             "the skin's rest-pose result, animation may differ slightly",
                             section=f"skins[{self.skin_index}]")
        mesh_nodes = [i for i, n in enumerate(self.nodes)
                      if n.get("skin") == self.skin_index and "mesh" in n]
        # Files binding in the mesh node's own space (the common case) keep the node
        # transform exactly; others follow the skin's rest-pose result.
        self.bind_in_node_space = bool(np.all(spread <= 1e-4 * size)) and all(
            np.max(np.abs(self.bind_matrices[0] - self.rest_world[m])) <= 1e-4 * size
            for m in mesh_nodes)
        if mesh_nodes and not self.bind_in_node_space:
            self.report.info("skin-bind-space",
                             "the skin binds the mesh in a space other than its node's "
                             "transform; rest geometry follows the skin, as renderers draw it",
                             section=f"skins[{self.skin_index}]")

    def _bind_positions(self, pos: np.ndarray, slots: np.ndarray, weights: np.ndarray,
                        node_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Skinned vertices where the skin puts them at the rest pose, and the
        per-vertex linear map (for morph deltas)."""
        bm = self.bind_matrices
        w = np.where((slots >= 0) & (slots < bm.shape[0]), np.maximum(weights, 0.0), 0.0)
        total = w.sum(axis=1, keepdims=True)
        w = np.where(total > 0, w / np.where(total > 0, total, 1.0), 0.0)
        mats = np.einsum("vk,vkab->vab", w, bm[np.clip(slots, 0, bm.shape[0] - 1)])
        none = total[:, 0] <= 0
        mats[none] = node_world
        out = np.einsum("vab,vb->va", mats[:, :3, :3], pos) + mats[:, :3, 3]
        return out, mats[:, :3, :3]

    def _joint_ancestor(self, node: int) -> int:
        """The joint a node moves with: itself when a joint, else its nearest joint
        ancestor (-1 for none)."""
        slot = {n: k for k, n in enumerate(self.joint_nodes)}
        p = node
        while p >= 0:
            if p in slot:
                return slot[p]
            p = self.parents[p]
        return -1

    def _point_nodes(self) -> list[int]:
        pts = [i for i in range(len(self.nodes)) if self.reachable[i]
               and self._role(i) == "point"]
        return sorted(pts, key=lambda i: int(self._extras(self.nodes[i]).get("index", 0)))

    def _points(self, joint_count: int) -> tuple[list[Point], Influences]:
        points, infl = [], Influences.empty(len(self.point_nodes))
        world = self.rest_world[self.point_nodes] if self.point_nodes else np.zeros((0, 4, 4))
        euler = anim.matrix_to_euler_exact(world[:, :3, :3]) if len(world) else np.zeros((0, 3))
        for k, n in enumerate(self.point_nodes):
            extras = self._extras(self.nodes[n])
            points.append(Point(str(extras.get("name", self.nodes[n].get("name", ""))),
                                euler[k].copy(), world[k, :3, 3].copy()))
            for slot, (j, w, kind) in enumerate(extras.get("influences", [])[:4]):
                if 0 <= int(j) < joint_count:
                    infl.joints[k, slot] = int(j)
                    infl.weights[k, slot] = float(w)
                    infl.kinds[k, slot] = int(kind)
        return points, infl
