"""Scene triangles → glTF vertices: de-index per corner, weld identical corners, one
primitive per non-empty group (ungrouped triangles last)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...report import Report
from ...scene import Scene


@dataclass
class Primitive:
    """One glTF primitive: its group (-1 = ungrouped), the scene material it draws
    with (``None`` = default grey), its vertex range and local triangle indices."""

    group: int
    material: int | None
    start: int
    stop: int
    indices: np.ndarray  # (t, 3) int64, local to [start, stop)
    triangles: np.ndarray  # (t,) scene triangle index of each row


@dataclass
class WeldedMesh:
    """glTF vertex arrays (float32) with the scene vertex each one came from."""

    positions: np.ndarray  # (N, 3) float32
    uvs: np.ndarray  # (N, 2) float32, V flipped
    normals: np.ndarray  # (N, 3) float32, unit length
    source_vertex: np.ndarray  # (N,) int64
    primitives: list[Primitive]


def corner_normals(scene: Scene, mode: str) -> np.ndarray:
    """(T, 3, 3) corner normals: the editor's ``final`` ones or the exporters' ``vn``."""
    from ... import normals

    result = normals.corner_normals(scene)
    return np.asarray(result.vn if mode == "vn" else result.final, dtype=np.float64)


def weld_mesh(scene: Scene, normals: np.ndarray, report: Report) -> WeldedMesh:
    """De-index corners and weld equal (primitive, vertex, UV, normal) tuples (the
    scene is checked: every index is in range)."""
    tris = np.asarray(scene.triangles, dtype=np.int64).reshape(-1, 3)
    groups = scene.triangle_groups()
    # Primitive order: groups in scene order, then the ungrouped triangles.
    prim_rank = np.where(groups >= 0, groups, len(scene.groups))
    order = np.argsort(prim_rank, kind="stable")
    ranks = prim_rank[order]

    vertex = tris[order].reshape(-1)
    uv = _corner_uvs(scene, order)
    normal = _clean_normals(scene, normals, order, report)
    rank_c = np.repeat(ranks, 3)

    # Packed key: big-endian (rank, vertex) first so byte order sorts primitives
    # contiguously, then the raw float32 bits of UV and normal (-0.0 folded to 0.0).
    key = np.empty(vertex.shape[0], dtype=[("rv", ">u8"), ("uv", "<u4", 2), ("n", "<u4", 3)])
    key["rv"] = (rank_c.astype(np.uint64) << np.uint64(32)) | vertex.astype(np.uint64)
    key["uv"] = (uv + np.float32(0)).view(np.uint32)
    key["n"] = (normal + np.float32(0)).view(np.uint32)
    packed = key.view(np.dtype((np.void, key.dtype.itemsize)))
    _, first, inverse = np.unique(packed, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)

    source_vertex = vertex[first]
    positions = (np.asarray(scene.positions, np.float64)[source_vertex]).astype(np.float32)
    uvs, nrm = uv[first], normal[first]
    vert_rank = rank_c[first]

    prims: list[Primitive] = []
    tri_rank_bounds = np.searchsorted(ranks, np.arange(len(scene.groups) + 2))
    vert_bounds = np.searchsorted(vert_rank, np.arange(len(scene.groups) + 2))
    corner_index = inverse.reshape(-1, 3)
    for r in range(len(scene.groups) + 1):
        t0, t1 = tri_rank_bounds[r], tri_rank_bounds[r + 1]
        if t1 == t0:
            continue
        v0, v1 = int(vert_bounds[r]), int(vert_bounds[r + 1])
        group = r if r < len(scene.groups) else -1
        material = scene.groups[group].material if group >= 0 else None
        prims.append(Primitive(group, material, v0, v1,
                               corner_index[t0:t1] - v0, order[t0:t1]))
    return WeldedMesh(positions, uvs, nrm, source_vertex, prims)


def _corner_uvs(scene: Scene, order: np.ndarray) -> np.ndarray:
    uvs = np.asarray(scene.uvs, dtype=np.float64)
    if uvs.shape != (scene.triangle_count, 3, 2):
        uvs = np.zeros((scene.triangle_count, 3, 2))
    st = uvs[order].reshape(-1, 2)
    out = np.empty_like(st)
    out[:, 0] = st[:, 0]
    out[:, 1] = 1.0 - st[:, 1]  # glTF's origin is the top-left corner
    out[~np.isfinite(out)] = 0.0
    return out.astype(np.float32)


def _clean_normals(scene: Scene, normals: np.ndarray, order: np.ndarray,
                   report: Report) -> np.ndarray:
    """Corner normals as unit float32 vectors; unusable ones (NaN, zero: degenerate
    triangles) fall back to the face normal, then to +Y."""
    n = np.asarray(normals, dtype=np.float64)[order].reshape(-1, 3)
    length = _lengths(n)
    bad = ~np.isfinite(length) | (length < 1e-12)
    if bad.any():
        p = np.asarray(scene.positions, np.float64)[scene.triangles[order]]
        face = np.repeat(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), 3, axis=0)
        n[bad] = face[bad]
        length = _lengths(n)
        still = ~np.isfinite(length) | (length < 1e-30)
        n[still] = (0.0, 1.0, 0.0)
        length[still] = 1.0
        report.info("normal-fallback",
                    f"{int(bad.sum())} corner normal(s) undefined (degenerate triangles); "
                    "face normal or +Y used")
    return (n / length[:, None]).astype(np.float32)


def _lengths(v: np.ndarray) -> np.ndarray:
    """(N,) Euclidean lengths of (N, 3) rows, summed left to right as numpy's norm sums
    three values (written out: a reduction over a length-3 axis runs one loop per row)."""
    x, y, z = v[:, 0], v[:, 1], v[:, 2]
    return np.sqrt(x * x + y * y + z * z)


def per_vertex(welded: WeldedMesh, values: np.ndarray) -> np.ndarray:
    """Scene per-vertex data (V, …) gathered for the glTF vertices."""
    return np.asarray(values)[welded.source_vertex]
