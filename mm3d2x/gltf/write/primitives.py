"""Mesh JSON: primitives (attributes, indices, morph targets) from the welded mesh."""

from __future__ import annotations

from typing import Any

import numpy as np

from ... import anim
from ...naming import gltf_safe_name
from ...options import WriteOptions
from ...scene import Scene
from ...skin import SkinWeights
from .animation import MorphPlan
from .buffer import ARRAY_BUFFER, GltfBuilder
from .mesh import WeldedMesh
from .skin import NodeLayout, skin_attributes
from .vertex_storage import PlainStorage, PrimitiveData

#: Custom vertex attribute holding the scene vertex index of every glTF vertex, so a
#: reader can rebuild shared vertices exactly (application-specific: leading "_").
VERTEX_ID_ATTRIBUTE = "_MM3D_VERTEX"
#: Attributes may not be UNSIGNED_INT: the index is stored as uint16 (low, high).
#: Frame values (frames × vertices × 3) turned into morph targets at once.
_FRAME_BUDGET = 1 << 21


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
              skin_slots: NodeLayout | None, storage: PlainStorage,
              skin: SkinWeights | None = None) -> dict[str, Any]:
    """The glTF mesh: one primitive per welded primitive (POSITION with exact bounds,
    NORMAL, TEXCOORD_0, skin attributes, the vertex-id attribute, smallest index
    type; stored as ``storage`` says) and one morph target per exported frame on
    every primitive."""
    skin_data = None
    if skin_slots is not None:
        rest_slot = len(scene.joints) if skin_slots.rest_root is not None else None
        skin_data = skin_attributes(scene, welded.source_vertex, rest_slot,
                                    skin_slots.skin_joint_count, skin)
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
    """POSITION (and NORMAL) deltas from the stored base: every frame of a run of
    frames at once where the storage allows it, else one frame at a time."""
    if not plans:
        return
    base_normals = welded.normals.astype(np.float64)
    base = np.concatenate(bases) if bases else np.zeros((0, 3))
    spans = [(prim.start, prim.stop) for prim in welded.primitives]
    targets: list[list[dict[str, int]]] = [[] for _ in primitives]
    for run in _frame_runs(plans, welded.source_vertex.shape[0]):
        used = welded.source_vertex
        # Gathered in the stored type (np.take: faster than fancy indexing).
        frames = np.concatenate([np.take(np.asarray(plan.clip.positions[f0:f1]), used, axis=1)
                                 for plan, f0, f1 in run])
        ndelta = None
        if options.morph_normals:
            n = np.concatenate([anim.frame_range_vertex_normals(scene, plan.clip, f0, f1)[:, used]
                                for plan, f0, f1 in run])
            ndelta = (np.nan_to_num(n) - base_normals).astype(np.float32)
        deltas = storage.target_deltas(base, frames)
        if deltas is None:
            _targets_one_by_one(b, storage, bases, spans, frames.astype(np.float64), ndelta,
                                targets)
        else:
            _targets_at_once(b, spans, deltas, ndelta, targets)
    for out, prim_targets in zip(primitives, targets, strict=True):
        out["targets"] = prim_targets


def _frame_runs(plans: list[MorphPlan], vertices: int
                ) -> list[list[tuple[MorphPlan, int, int]]]:
    """The exported frames in target order, as runs of (plan, first, end) pieces of
    about :data:`_FRAME_BUDGET` values each."""
    step = max(1, _FRAME_BUDGET // max(1, 3 * vertices))
    runs: list[list[tuple[MorphPlan, int, int]]] = [[]]
    room = step
    for plan in plans:
        f0 = 0
        while f0 < plan.count:
            if room == 0:
                runs.append([])
                room = step
            f1 = min(plan.count, f0 + room)
            runs[-1].append((plan, f0, f1))
            room -= f1 - f0
            f0 = f1
    return [run for run in runs if run]


def _targets_one_by_one(b: GltfBuilder, storage: PlainStorage, bases: list[np.ndarray],
                        spans: list[tuple[int, int]], frames: np.ndarray,
                        ndelta: np.ndarray | None, targets: list[list[dict[str, int]]]) -> None:
    for f in range(frames.shape[0]):
        for (start, stop), base, out in zip(spans, bases, targets, strict=True):
            target = {"POSITION": storage.target(b, base, frames[f, start:stop])}
            if ndelta is not None:
                target["NORMAL"] = b.add_accessor(ndelta[f, start:stop], target=ARRAY_BUFFER)
            out.append(target)


def _targets_at_once(b: GltfBuilder, spans: list[tuple[int, int]], deltas: np.ndarray,
                     ndelta: np.ndarray | None, targets: list[list[dict[str, int]]]) -> None:
    """(n, N, 3) float32 deltas of n frames as one write, laid out frame by frame,
    primitive by primitive, POSITION then NORMAL (as the one-by-one order)."""
    n = deltas.shape[0]
    sizes = [stop - start for start, stop in spans]
    if ndelta is None:
        rows, per_frame, bounds = deltas, sizes, [True] * len(spans)
    else:
        parts = [part for start, stop in spans
                 for part in (deltas[:, start:stop], ndelta[:, start:stop])]
        rows = np.concatenate(parts, axis=1)
        per_frame = [size for size in sizes for _ in (0, 1)]
        bounds = [True, False] * len(spans)
    ids = b.add_accessor_runs(rows.reshape(-1, 3), per_frame * n, bounds * n,
                              target=ARRAY_BUFFER)
    per = len(per_frame)
    for f in range(n):
        row = ids[f * per:(f + 1) * per]
        for p, out in enumerate(targets):
            if ndelta is None:
                out.append({"POSITION": row[p]})
            else:
                out.append({"POSITION": row[2 * p], "NORMAL": row[2 * p + 1]})


def group_extras(scene: Scene) -> list[dict[str, Any]]:
    """Every group (empty ones too) for readers: name, material, smoothing."""
    return [{"name": g.name, "material": g.material, "smoothness": int(g.smoothness),
             "smooth_angle": int(g.smooth_angle)} for g in scene.groups]

