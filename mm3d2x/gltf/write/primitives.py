"""Mesh JSON: primitives (attributes, indices, morph targets) from the welded mesh."""

from __future__ import annotations

from typing import Any

import numpy as np

from ... import anim
from ...naming import gltf_safe_name
from ...options import WriteOptions
from ...scene import Scene
from .animation import MorphPlan
from .buffer import ARRAY_BUFFER, GltfBuilder
from .mesh import WeldedMesh
from .skin import NodeLayout, skin_attributes
from .vertex_storage import PlainStorage, PrimitiveData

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
              skin_slots: NodeLayout | None, storage: PlainStorage) -> dict[str, Any]:
    """The glTF mesh: one primitive per welded primitive (POSITION with exact bounds,
    NORMAL, TEXCOORD_0, skin attributes, the vertex-id attribute, smallest index
    type; stored as ``storage`` says) and one morph target per exported frame on
    every primitive."""
    skin_data = None
    if skin_slots is not None:
        rest_slot = len(scene.joints) if skin_slots.rest_root is not None else None
        skin_data = skin_attributes(scene, welded.source_vertex, rest_slot,
                                    skin_slots.skin_joint_count)
    primitives = []
    bases = []
    for prim in welded.primitives:
        sl = slice(prim.start, prim.stop)
        extra: dict[str, np.ndarray] = {}
        if skin_data is not None:
            extra["JOINTS_0"] = skin_data[0][sl]
            extra["WEIGHTS_0"] = skin_data[1][sl]
        extra[VERTEX_ID_ATTRIBUTE] = encode_vertex_ids(welded.source_vertex[sl])
        stored = storage.primitive(b, PrimitiveData(
            welded.positions[sl], welded.normals[sl], welded.uvs[sl], extra, prim.indices))
        bases.append(stored.base)
        primitive: dict[str, Any] = {
            "attributes": stored.attributes,
            "indices": stored.indices,
            "material": material_index[prim.material] if prim.material is not None
            else default_index,
            "mode": 4,
            "extras": {"group": prim.group},
        }
        if stored.extensions:
            primitive["extensions"] = stored.extensions
        primitives.append(primitive)
    _add_targets(b, scene, welded, plans, options, primitives, storage, bases)
    mesh: dict[str, Any] = {"name": gltf_safe_name(scene.name, "mesh"), "primitives": primitives}
    if plans:
        mesh["weights"] = [0.0] * sum(p.count for p in plans)
        mesh["extras"] = {"targetNames": [f"{p.clip.name}:{f}" for p in plans
                                          for f in range(p.count)]}
    return mesh


def _add_targets(b: GltfBuilder, scene: Scene, welded: WeldedMesh, plans: list[MorphPlan],
                 options: WriteOptions, primitives: list[dict[str, Any]], storage: PlainStorage,
                 bases: list[np.ndarray]) -> None:
    """POSITION (and NORMAL) deltas from the stored base, one frame at a time."""
    base_normals = welded.normals.astype(np.float64)
    for plan in plans:
        for f in range(plan.count):
            frame = np.asarray(plan.clip.positions[f], np.float64)[welded.source_vertex]
            ndelta = None
            if options.morph_normals:
                n = anim.frame_vertex_normals(scene, plan.clip, f)[welded.source_vertex]
                ndelta = (np.nan_to_num(np.asarray(n, np.float64)) - base_normals
                          ).astype(np.float32)
            for prim, out, base in zip(welded.primitives, primitives, bases, strict=True):
                sl = slice(prim.start, prim.stop)
                target = {"POSITION": storage.target(b, base, frame[sl])}
                if ndelta is not None:
                    target["NORMAL"] = b.add_accessor(ndelta[sl], target=ARRAY_BUFFER)
                out.setdefault("targets", []).append(target)


def group_extras(scene: Scene) -> list[dict[str, Any]]:
    """Every group (empty ones too) for readers: name, material, smoothing."""
    return [{"name": g.name, "material": g.material, "smoothness": int(g.smoothness),
             "smooth_angle": int(g.smooth_angle)} for g in scene.groups]

