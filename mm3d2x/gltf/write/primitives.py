"""Mesh JSON: primitives (attributes, indices, morph targets) from the welded mesh."""

from __future__ import annotations

from typing import Any

import numpy as np

from ... import anim
from ...naming import gltf_safe_name
from ...options import WriteOptions
from ...scene import Scene
from .animation import MorphPlan
from .buffer import ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER, GltfBuilder, smallest_index_dtype
from .mesh import WeldedMesh
from .skin import NodeLayout, skin_attributes

#: Custom vertex attribute holding the scene vertex index of every glTF vertex, so a
#: reader can rebuild shared vertices exactly (application-specific: leading "_").
VERTEX_ID_ATTRIBUTE = "_MM3D_VERTEX"
#: Attributes may not be UNSIGNED_INT: the index is stored as uint16 (low, high).


def encode_vertex_ids(ids: np.ndarray) -> np.ndarray:
    """(N,) vertex indices → (N, 2) uint16 (low 16 bits, high 16 bits)."""
    ids = np.asarray(ids, np.int64)
    return np.stack([ids & 0xFFFF, ids >> 16], axis=1).astype(np.uint16)


def decode_vertex_ids(pairs: np.ndarray) -> np.ndarray:
    """Inverse of :func:`encode_vertex_ids`."""
    p = np.asarray(pairs, np.int64).reshape(-1, 2)
    return p[:, 0] + (p[:, 1] << 16)


def mesh_json(b: GltfBuilder, scene: Scene, welded: WeldedMesh, material_index: list[int],
              default_index: int | None, plans: list[MorphPlan], options: WriteOptions,
              skin_slots: NodeLayout | None) -> dict[str, Any]:
    """The glTF mesh: one primitive per welded primitive (POSITION with exact bounds,
    NORMAL, TEXCOORD_0, skin attributes, the vertex-id attribute, smallest index
    type) and one morph target per exported frame on every primitive."""
    skin_data = None
    if skin_slots is not None:
        rest_slot = len(scene.joints) if skin_slots.rest_root is not None else None
        skin_data = skin_attributes(scene, welded.source_vertex, rest_slot,
                                    skin_slots.skin_joint_count)
    primitives = []
    for prim in welded.primitives:
        sl = slice(prim.start, prim.stop)
        attrs = {
            "POSITION": b.add_accessor(welded.positions[sl], target=ARRAY_BUFFER, min_max=True),
            "NORMAL": b.add_accessor(welded.normals[sl], target=ARRAY_BUFFER),
            "TEXCOORD_0": b.add_accessor(welded.uvs[sl], target=ARRAY_BUFFER),
        }
        if skin_data is not None:
            attrs["JOINTS_0"] = b.add_accessor(skin_data[0][sl], target=ARRAY_BUFFER)
            attrs["WEIGHTS_0"] = b.add_accessor(skin_data[1][sl], target=ARRAY_BUFFER)
        attrs[VERTEX_ID_ATTRIBUTE] = b.add_accessor(
            encode_vertex_ids(welded.source_vertex[sl]), target=ARRAY_BUFFER)
        idx_type = smallest_index_dtype(prim.stop - prim.start - 1)
        primitives.append({
            "attributes": attrs,
            "indices": b.add_accessor(prim.indices.reshape(-1).astype(idx_type),
                                      target=ELEMENT_ARRAY_BUFFER),
            "material": material_index[prim.material] if prim.material is not None
            else default_index,
            "mode": 4,
            "extras": {"group": prim.group},
        })
    _add_targets(b, scene, welded, plans, options, primitives)
    mesh: dict[str, Any] = {"name": gltf_safe_name(scene.name, "mesh"), "primitives": primitives}
    if plans:
        mesh["weights"] = [0.0] * sum(p.count for p in plans)
        mesh["extras"] = {"targetNames": [f"{p.clip.name}:{f}" for p in plans
                                          for f in range(p.count)]}
    return mesh


def _add_targets(b: GltfBuilder, scene: Scene, welded: WeldedMesh, plans: list[MorphPlan],
                 options: WriteOptions, primitives: list[dict[str, Any]]) -> None:
    """POSITION (and NORMAL) deltas from the base, one frame at a time."""
    base = welded.positions.astype(np.float64)
    base_normals = welded.normals.astype(np.float64)
    for plan in plans:
        for f in range(plan.count):
            frame = np.asarray(plan.clip.positions[f], np.float64)[welded.source_vertex]
            delta = (frame - base).astype(np.float32)
            ndelta = None
            if options.morph_normals:
                n = anim.frame_vertex_normals(scene, plan.clip, f)[welded.source_vertex]
                ndelta = (np.nan_to_num(np.asarray(n, np.float64)) - base_normals
                          ).astype(np.float32)
            for prim, out in zip(welded.primitives, primitives, strict=True):
                sl = slice(prim.start, prim.stop)
                target = {"POSITION": b.add_accessor(delta[sl], target=ARRAY_BUFFER,
                                                     min_max=True)}
                if ndelta is not None:
                    target["NORMAL"] = b.add_accessor(ndelta[sl], target=ARRAY_BUFFER)
                out.setdefault("targets", []).append(target)


def group_extras(scene: Scene) -> list[dict[str, Any]]:
    """Every group (empty ones too) for readers: name, material, smoothing."""
    return [{"name": g.name, "material": g.material, "smoothness": int(g.smoothness),
             "smooth_angle": int(g.smooth_angle)} for g in scene.groups]

