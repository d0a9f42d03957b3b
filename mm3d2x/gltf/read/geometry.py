"""glTF mesh primitives → scene vertices, triangles, UVs, groups and influences."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...scene import Group, InfluenceKind, Influences
from ..write.primitives import VERTEX_ID_ATTRIBUTE, decode_vertex_ids
from .context import ReadContext
from .document import GltfFormatError
from .materials import Materials
from .skeleton import Rig, bind_positions

_KNOWN_ATTRIBUTES = {"POSITION", "NORMAL", "TEXCOORD_0", "JOINTS_0", "WEIGHTS_0",
                     VERTEX_ID_ATTRIBUTE}


@dataclass
class _Instance:
    """One drawn primitive: where its vertices went in the scene's vertex list."""

    node: int
    mesh: int
    primitive: int
    vertex_ids: np.ndarray  # scene vertex of each glTF vertex
    deltas: np.ndarray | None = None  # (K, n, 3) world-space POSITION deltas


@dataclass(frozen=True)
class Geometry:
    """The welded vertex list, its triangles, UVs and groups, and where each drawn
    primitive's vertices went (for morph targets)."""

    positions: np.ndarray
    triangles: np.ndarray
    uvs: np.ndarray
    groups: list[Group]
    influences: Influences
    instances: list[_Instance] = field(default_factory=list)


def read_geometry(ctx: ReadContext, rig: Rig, materials: Materials) -> Geometry:
    """Every drawn triangle primitive, node transforms (or the skin's rest result) baked
    in, welded into one vertex list."""
    meshes = ctx.doc.items("meshes")
    skin_slot_to_joint = rig.skin_slots
    parts = []  # per primitive: dict of arrays
    dropped_attrs: set[str] = set()
    dropped_modes = 0
    for node in ctx.order:
        n = ctx.nodes[node]
        if "mesh" not in n or not ctx.reachable[node]:
            continue
        mesh = meshes[int(n["mesh"])]
        skinned = rig.skin_index is not None and n.get("skin") == rig.skin_index
        world = ctx.rest_world[node]
        rigid_joint = -1 if skinned else rig.joint_ancestor(ctx, node)
        for pi, prim in enumerate(mesh.get("primitives", [])):
            mode = int(prim.get("mode", 4))
            if mode not in (4, 5, 6):
                dropped_modes += 1
                continue
            attrs = prim.get("attributes", {})
            dropped_attrs.update(k for k in attrs if k not in _KNOWN_ATTRIBUTES)
            pos = ctx.doc.accessor(int(attrs["POSITION"])).reshape(-1, 3)
            count = pos.shape[0]
            tris = _triangles(ctx, prim, mode, count)
            uv = (ctx.doc.accessor(int(attrs["TEXCOORD_0"])).reshape(-1, 2)
                  if "TEXCOORD_0" in attrs else np.zeros((count, 2)))
            world_pos = pos @ world[:3, :3].T + world[:3, 3]
            joints = np.full((count, 4), -1, np.int64)
            weights = np.zeros((count, 4))
            linear = np.broadcast_to(world[:3, :3], (count, 3, 3))
            if skinned and "JOINTS_0" in attrs and "WEIGHTS_0" in attrs:
                slots = ctx.doc.accessor(int(attrs["JOINTS_0"])).reshape(-1, 4)
                weights = ctx.doc.accessor(int(attrs["WEIGHTS_0"])).reshape(-1, 4).copy()
                if not rig.bind_in_node_space:
                    world_pos, linear = bind_positions(rig, pos, slots, weights, world)
                joints = skin_slot_to_joint[np.clip(slots, 0, len(skin_slot_to_joint) - 1)]
                weights[joints < 0] = 0.0
                joints[weights <= 0] = -1
                weights[joints < 0] = 0.0
                if "JOINTS_1" in attrs:
                    ctx.report.warn("influence-limit",
                                    "JOINTS_1/WEIGHTS_1 dropped: MM3D keeps 4 influences "
                                    "per vertex", section=f"meshes[{n['mesh']}]")
            elif rigid_joint >= 0:
                joints[:, 0] = rigid_joint
                weights[:, 0] = 1.0
            deltas = None
            targets = prim.get("targets") or []
            if targets:
                deltas = np.stack([
                    np.einsum("vab,vb->va", linear,
                              ctx.doc.accessor(int(t["POSITION"])).reshape(-1, 3))
                    if "POSITION" in t else np.zeros((count, 3)) for t in targets])
            ids = (decode_vertex_ids(ctx.doc.accessor(int(attrs[VERTEX_ID_ATTRIBUTE])))
                   if VERTEX_ID_ATTRIBUTE in attrs and ctx.own else None)
            material = prim.get("material")
            parts.append(dict(node=node, mesh=int(n["mesh"]), prim=pi, pos=world_pos,
                              tris=tris, uv=uv, joints=joints, weights=weights,
                              deltas=deltas, ids=ids, material=material,
                              extras=ctx.extras(prim), mesh_name=mesh.get("name"),
                              node_name=n.get("name"), n_prims=len(mesh["primitives"])))
    if dropped_modes:
        ctx.report.warn("primitives-dropped",
                        f"{dropped_modes} point/line primitive(s) dropped (MM3D holds "
                        "triangles only)")
    dropped_attrs.discard("TANGENT")
    if dropped_attrs:
        ctx.report.info("attributes-dropped",
                        "vertex attributes MM3D cannot hold dropped: "
                        + ", ".join(sorted(dropped_attrs)))
    if parts and not ctx.own:
        ctx.report.info("normals-recomputed",
                        "normals are not stored in MM3D; they are recomputed")
    return _assemble_geometry(ctx, rig, materials, parts)

def _triangles(ctx: ReadContext, prim: dict[str, Any], mode: int, count: int) -> np.ndarray:
    idx = (ctx.doc.accessor(int(prim["indices"])).astype(np.int64).reshape(-1)
           if "indices" in prim else np.arange(count, dtype=np.int64))
    if idx.size and (idx.min() < 0 or idx.max() >= count):
        raise GltfFormatError("index out of range", file=ctx.doc.name,
                              section="meshes (indices)")
    if mode == 4:
        return idx[: idx.size // 3 * 3].reshape(-1, 3)
    k = np.arange(max(idx.size - 2, 0))
    if mode == 5:  # strip: alternate winding
        a, b, c = idx[k], idx[k + 1], idx[k + 2]
        odd = (k % 2) == 1
        a, b = np.where(odd, b, a), np.where(odd, a, b)
    else:  # fan
        a, b, c = np.full(k.shape, idx[0] if idx.size else 0), idx[k + 1], idx[k + 2]
    return np.stack([a, b, c], axis=1)

def _assemble_geometry(ctx: ReadContext, rig: Rig, materials: Materials,
                       parts: list[dict[str, Any]]) -> Geometry:
    """Concatenate primitives, weld vertices (exactly by the writer's vertex ids, else by identical data), build groups."""
    if not parts:
        return Geometry(np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros((0, 3, 2)),
                        [], Influences.empty(0))
    pos = np.concatenate([p["pos"] for p in parts])
    joints = np.concatenate([p["joints"] for p in parts])
    weights = np.concatenate([p["weights"] for p in parts])
    counts = np.array([p["pos"].shape[0] for p in parts])
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    if all(p["ids"] is not None for p in parts):
        raw_ids = np.concatenate([p["ids"] for p in parts])
        used, first, vid = np.unique(raw_ids, return_index=True, return_inverse=True)
    else:
        # Weld identical vertices; morph-animated ones are never merged.
        part_of = np.repeat(np.arange(len(parts)), counts)
        local = np.arange(pos.shape[0]) - np.repeat(starts, counts)
        has_targets = np.array([p["deltas"] is not None for p in parts])[part_of]
        key = np.zeros(pos.shape[0], dtype=[("p", "<i8"), ("l", "<i8"), ("x", "<f8", 3),
                                            ("j", "<i8", 4), ("w", "<f8", 4)])
        key["p"] = np.where(has_targets, part_of, -1)
        key["l"] = np.where(has_targets, local, -1)
        key["x"] = pos + 0.0
        key["j"] = joints
        key["w"] = weights + 0.0
        packed = key.view(np.dtype((np.void, key.dtype.itemsize)))
        _, first, vid = np.unique(packed, return_index=True, return_inverse=True)
        # Keep first-appearance order.
        rank = np.empty(first.shape[0], np.int64)
        order = np.argsort(first, kind="stable")
        rank[order] = np.arange(first.shape[0])
        first = first[order]
        vid = rank[vid.reshape(-1)]
    vid = vid.reshape(-1)
    positions = pos[first]
    infl = Influences.empty(positions.shape[0])
    infl.joints[:] = joints[first]
    infl.weights[:] = weights[first]
    infl.kinds[:] = int(InfluenceKind.CUSTOM)
    if not rig.joint_nodes:
        infl = Influences.empty(positions.shape[0])

    tri_list, uv_list, groups, instances = [], [], [], []
    own_groups = _own_groups(ctx, parts)
    group_tris: dict[int, list[np.ndarray]] = {}
    tri_base = 0
    for k, p in enumerate(parts):
        gl = starts[k] + p["tris"]
        tri_list.append(vid[gl])
        uv = p["uv"][p["tris"]]
        uv_list.append(np.stack([uv[..., 0], 1.0 - uv[..., 1]], axis=-1))
        rows = np.arange(tri_base, tri_base + p["tris"].shape[0])
        tri_base += p["tris"].shape[0]
        instances.append(_Instance(p["node"], p["mesh"], p["prim"],
                                   vid[starts[k]:starts[k] + counts[k]], p["deltas"]))
        if own_groups is not None:
            g = int(p["extras"].get("group", -1))
            if g >= 0:
                group_tris.setdefault(g, []).append(rows)
            continue
        mat = p["material"]
        material = (None if mat is None or int(mat) in materials.defaults
                    else materials.scene_index.get(int(mat)))
        name = p["mesh_name"] or p["node_name"] or f"mesh_{p['mesh']}"
        if p["n_prims"] > 1:
            name = f"{name}_{p['prim']}"
        groups.append(Group(str(name), rows, material=material))
    if own_groups is not None:
        for gi, stored in enumerate(own_groups):
            tris = np.concatenate(group_tris.get(gi, [np.zeros(0, np.int64)]))
            groups.append(Group(str(stored.get("name", "")), np.sort(tris).astype(np.int64),
                                material=stored.get("material"),
                                smoothness=int(stored.get("smoothness", 255)),
                                smooth_angle=int(stored.get("smooth_angle", 89))))
    triangles = np.concatenate(tri_list).astype(np.int64)
    uvs = np.concatenate(uv_list)
    return Geometry(positions, triangles, uvs, groups, infl, instances)

def _own_groups(ctx: ReadContext, parts: list[dict[str, Any]]) -> list[dict[str, Any]] | None:
    if not ctx.own:
        return None
    nodes = {p["node"] for p in parts}
    for n in nodes:
        groups = ctx.extras(ctx.nodes[n]).get("groups")
        if isinstance(groups, list):
            return groups
    return None
