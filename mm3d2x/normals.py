"""Normals as the reference program computes them (spec §7, §8).

The program works in single precision throughout: flat normals from the plane
equation of the f32 vertex coordinates, angle-limited sums accumulated in f32 in
triangle order. The same order and precision are used here so that the corner normals
match the triangle-normals section the program writes, bit for bit.

One deliberate difference (spec §13 #45): zero-area faces have no flat normal. The
program propagates NaN from them; here they are given the normalised sum of the
flat normals of the faces sharing one of their vertices (``+Z`` when there is none)
and they contribute nothing to the smoothing of other faces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import limits
from .arrays import sorted_unique
from .scene import Scene

#: The program's value of π (used for the degree → radian conversion of limits).
PROGRAM_PI = 3.1415926
_DEG = PROGRAM_PI / 180.0
#: Angle limit (degrees) of faces that belong to no group.
UNGROUPED_ANGLE = 45.0
#: Smallest group angle limit (degrees) the program uses.
MIN_GROUP_ANGLE = 0.5
#: Dot products at or above this count as angle 0 (guards acos against rounding).
_DOT_ONE = np.float32(0.99999)
#: Grouped faces fall back to the flat normal when the smoothed sum is this short.
_MIN_SUM = np.float32(1e-4)
#: Upper bound of (corner, neighbour) pairs processed at once (about 110 bytes of
#: temporaries each).
_PAIR_BUDGET = 1 << 18
#: Triangles blended at once (bounds the float64 temporaries of the blend).
_BLEND_CHUNK = 1 << 15
#: Neighbour ranks added for all corners at once; corners at vertices with more
#: corners take the rest as pairs.
_RANK_STEPS = 32
#: Smallest accepted dot product of every angle limit met so far (a few distinct ones
#: per model: the group angles and the ungrouped limit).
_MIN_DOT_OF_LIMIT: dict[int, float] = {}
_MIN_DOT_CACHE_SIZE = 4096
_PLUS_Z = np.array([0.0, 0.0, 1.0], dtype=np.float32)


@dataclass
class CornerNormals:
    """Per-corner normals of every triangle, ``(T, 3, 3)`` float64.

    ``vn``: angle-limited smoothing (what the program stores and exports);
    ``final``: ``vn`` blended with the flat normal by group smoothness (what the
    editor draws). ``flat`` (T, 3) are the face normals used, ``degenerate`` (T,)
    marks zero-area faces.
    """

    vn: np.ndarray
    final: np.ndarray
    flat: np.ndarray
    degenerate: np.ndarray


def _plane_normals32(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals (…, 3) f32 of corner coordinates ``p`` (…, 3, 3) f32 and the
    mask of faces whose normal is undefined."""
    x1, y1, z1 = p[..., 0, 0], p[..., 0, 1], p[..., 0, 2]
    x2, y2, z2 = p[..., 1, 0], p[..., 1, 1], p[..., 1, 2]
    x3, y3, z3 = p[..., 2, 0], p[..., 2, 1], p[..., 2, 2]
    a = y1 * (z2 - z3) + y2 * (z3 - z1) + y3 * (z1 - z2)
    b = z1 * (x2 - x3) + z2 * (x3 - x1) + z3 * (x1 - x2)
    c = x1 * (y2 - y3) + x2 * (y3 - y1) + x3 * (y1 - y2)
    length = np.sqrt(a * a + b * b + c * c)
    bad = ~(np.isfinite(length) & (length > 0))
    with np.errstate(divide="ignore", invalid="ignore"):
        n = np.stack([a / length, b / length, c / length], axis=-1)
    bad |= ~np.isfinite(n).all(axis=-1)
    return n.astype(np.float32, copy=False), bad


def _as_arrays(positions: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p32 = np.asarray(positions, dtype=np.float64).astype(np.float32)
    tris = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    return p32, tris


def _flat32(positions: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flat normals (T, 3) f32 with zero-area faces given a neighbour normal."""
    p32, tris = _as_arrays(positions, triangles)
    if tris.shape[0] == 0:
        return np.zeros((0, 3), np.float32), np.zeros(0, bool)
    flat, bad = _plane_normals32(p32[tris])
    if bad.any():
        good = ~bad
        # Sum of the valid flat normals at every vertex, then over the bad face's corners.
        per_vertex = np.zeros((p32.shape[0], 3), np.float64)
        np.add.at(per_vertex, tris[good].ravel(), np.repeat(flat[good], 3, axis=0))
        around = per_vertex[tris[bad]].sum(axis=1)
        length = np.linalg.norm(around, axis=1, keepdims=True)
        with np.errstate(divide="ignore", invalid="ignore"):
            unit = np.where(length > 1e-12, around / length, _PLUS_Z)
        flat[bad] = unit.astype(np.float32)
    return flat, bad


def face_normals(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(T, 3) unit face normals ``(p2−p1)×(p3−p1)``, computed as the program does:
    plane-equation form on f32 coordinates, in f32.

    Zero-area faces get the normalised sum of the normals of the faces sharing a
    vertex with them, or ``+Z`` when there is none (spec §13 #45), so the result is
    always finite.
    """
    return _flat32(positions, triangles)[0].astype(np.float64)


def _angle_limits(scene: Scene, tri_group: np.ndarray) -> np.ndarray:
    """Per-triangle angle limit in radians, rounded as the program rounds it."""
    angles = np.array([g.smooth_angle for g in scene.groups] + [0], dtype=np.float64)
    grouped = tri_group >= 0
    limit = np.full(tri_group.shape[0], UNGROUPED_ANGLE * _DEG, dtype=np.float64)
    deg = np.maximum(angles[tri_group[grouped]].astype(np.float32), np.float32(MIN_GROUP_ANGLE))
    # The program keeps the grouped limit in a float; the ungrouped one stays double.
    limit[grouped] = (deg.astype(np.float64) * _DEG).astype(np.float32)
    return limit


def _float32_ordinals(values: np.ndarray) -> np.ndarray:
    """float32 values → int64 ranks in the order of the values (−0 and +0 alike)."""
    bits = np.asarray(values, np.float32).view(np.int32).astype(np.int64)
    return np.where(bits >= 0, bits, -(bits & 0x7FFFFFFF))


def _float32_of_ordinals(ranks: np.ndarray) -> np.ndarray:
    """Inverse of :func:`_float32_ordinals`."""
    ranks = np.asarray(ranks, np.int64)
    bits = np.where(ranks >= 0, ranks, (-ranks) | 0x80000000)
    return bits.astype(np.uint32).view(np.float32)


def _within_limit(dot: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """The program's test of a corner pair: the f32 angle ``acos(dot)`` (0 from
    :data:`_DOT_ONE` up) is at most the face's limit (radians)."""
    dot = np.asarray(dot, np.float32)
    angle = np.zeros(dot.shape, np.float32)
    below = dot < _DOT_ONE
    with np.errstate(invalid="ignore"):
        angle[below] = np.abs(np.arccos(dot[below].astype(np.float64))).astype(np.float32)
    return angle.astype(np.float64) <= limit


def _min_dots(limit: np.ndarray) -> np.ndarray:
    """Per face, the smallest f32 dot product :func:`_within_limit` accepts (+inf when
    none): the f32 angle of f32 dots never grows with the dot, so a pair is within the
    limit exactly when its dot is at least this."""
    limit = np.asarray(limit, np.float64).reshape(-1)
    values = sorted_unique(limit)
    keys = values.view(np.int64).tolist()  # by bits: a NaN limit is a key too
    missing = [i for i, key in enumerate(keys) if key not in _MIN_DOT_OF_LIMIT]
    if missing:
        if len(_MIN_DOT_OF_LIMIT) + len(missing) > _MIN_DOT_CACHE_SIZE:
            _MIN_DOT_OF_LIMIT.clear()
        found = _bisect_min_dots(values[missing])
        _MIN_DOT_OF_LIMIT.update(zip([keys[i] for i in missing], found.tolist(), strict=True))
    firsts = np.array([_MIN_DOT_OF_LIMIT[key] for key in keys], np.float32)
    return firsts[np.searchsorted(values, limit)]


def _bisect_min_dots(values: np.ndarray) -> np.ndarray:
    """:func:`_min_dots` of distinct limits, by bisection over the f32 values."""
    bottom = int(_float32_ordinals(np.array(-1.0, np.float32)))
    top = int(_float32_ordinals(np.array(np.nextafter(_DOT_ONE, np.float32(-np.inf)))))
    lo = np.full(values.shape, bottom, np.int64)
    hi = np.full(values.shape, top, np.int64)
    # The first accepted value lies in [lo, hi], or there is none.
    while (lo < hi).any():
        open_ = lo < hi
        mid = (lo + hi) // 2
        ok = _within_limit(_float32_of_ordinals(mid), values)
        hi = np.where(open_ & ok, mid, hi)
        lo = np.where(open_ & ~ok, mid + 1, lo)
    first = _float32_of_ordinals(lo)
    first = np.where(_within_limit(first, values), first, _DOT_ONE)
    # From _DOT_ONE up the angle is 0: accepted unless the limit is below 0 (or NaN).
    first = np.where(_within_limit(np.full(values.shape, _DOT_ONE), values), first,
                     np.float32(np.inf))
    return first.astype(np.float32)


def _smoothed_sums(
    tris: np.ndarray, vertex_count: int, flat: np.ndarray, bad: np.ndarray, limit: np.ndarray
) -> np.ndarray:
    """(3T, 3) f32 sums over every corner of the flat normals of the corners sharing
    its vertex whose angle to the corner's own face is within the face's limit,
    accumulated in the program's order (triangle order).

    Every corner's k neighbours (the corners of its vertex, in corner order) are added
    rank by rank: the r-th neighbour of every corner with more than r at once. Corners
    at vertices with more than :data:`_RANK_STEPS` corners take their further
    neighbours as (corner, neighbour) pairs added in order.
    """
    corner_vertex = tris.ravel()
    corners = corner_vertex.shape[0]
    order = np.argsort(corner_vertex, kind="stable")
    counts = np.bincount(corner_vertex, minlength=vertex_count)
    starts = np.cumsum(counts) - counts
    k = counts[corner_vertex]
    first = starts[corner_vertex]
    # Every corner is compared with every corner of its vertex: Σ valence² pairs.
    limits.current().check("max_elements", int(k.sum()),
                           "corner pairs compared by normal smoothing (Σ vertex valence²)",
                           section="triangles")
    fx, fy, fz = (np.ascontiguousarray(flat[:, i]) for i in range(3))
    min_dot = _min_dots(limit)
    contributes = ~bad
    # Corners by falling neighbour count (radix sort of a small type), so the corners
    # having an r-th neighbour are a prefix.
    steps = min(int(k.max()), _RANK_STEPS)
    by_count = np.argsort(steps - np.minimum(k, steps).astype(np.uint8), kind="stable")
    active = np.bincount(np.minimum(k, steps), minlength=steps + 1)[::-1].cumsum()[::-1]
    own = by_count // 3
    own_x, own_y, own_z, own_min = fx[own], fy[own], fz[own], min_dot[own]
    neighbour_at = first[by_count]
    face_of_sorted = order // 3
    acc = np.zeros((3, corners), np.float32)
    # Corners in chunks of _PAIR_BUDGET (bounds the temporaries of one rank).
    for c0 in range(0, corners, _PAIR_BUDGET):
        for r in range(steps):
            c1 = min(c0 + _PAIR_BUDGET, int(active[r + 1]))
            if c1 <= c0:
                break
            nt = face_of_sorted[neighbour_at[c0:c1] + r]
            x, y, z = fx[nt], fy[nt], fz[nt]
            dot = own_x[c0:c1] * x + own_y[c0:c1] * y + own_z[c0:c1] * z
            take = (dot >= own_min[c0:c1]) & contributes[nt]
            for axis, values in enumerate((x, y, z)):
                row = acc[axis, c0:c1]
                np.add(row, values, out=row, where=take)
    sums = np.empty_like(acc)
    sums[:, by_count] = acc
    _add_far_neighbours(sums, k, first, order, fx, fy, fz, min_dot, contributes)
    return sums.T


def _add_far_neighbours(acc: np.ndarray, k: np.ndarray, first: np.ndarray,
                        order: np.ndarray, fx: np.ndarray, fy: np.ndarray, fz: np.ndarray,
                        min_dot: np.ndarray, contributes: np.ndarray) -> None:
    """The neighbours from rank :data:`_RANK_STEPS` on, as pairs (chunked so that they
    stay within :data:`_PAIR_BUDGET`), added in order."""
    many = np.flatnonzero(k > _RANK_STEPS)
    if not many.size:
        return
    kt_all = k[many] - _RANK_STEPS
    cum = np.cumsum(kt_all)
    marks = np.arange(1, int(cum[-1]) // _PAIR_BUDGET + 1) * _PAIR_BUDGET
    cuts = np.searchsorted(cum, marks, side="right")
    bounds = sorted_unique(np.concatenate([[0], cuts, [many.size]]))
    for i0, i1 in zip(bounds[:-1], bounds[1:], strict=True):
        kt = kt_all[i0:i1]
        total = int(kt.sum())
        rank = np.arange(total) - np.repeat(np.cumsum(kt) - kt, kt) + _RANK_STEPS
        target = np.repeat(many[i0:i1], kt)
        tt, nt = target // 3, order[first[target] + rank] // 3
        dot = fx[tt] * fx[nt] + fy[tt] * fy[nt] + fz[tt] * fz[nt]
        take = (dot >= min_dot[tt]) & contributes[nt]
        tgt, src = target[take], nt[take]
        # ufunc.at adds in index order: the program's sequential f32 accumulation.
        np.add.at(acc[0], tgt, fx[src])
        np.add.at(acc[1], tgt, fy[src])
        np.add.at(acc[2], tgt, fz[src])


def corner_normals(scene: Scene) -> CornerNormals:
    """Corner normals of the scene's rest mesh (spec §8.3).

    Every corner averages the flat normals of all corners sharing its vertex index
    (any group) whose angle to its own face is within the face's limit —
    ``max(group angle, 0.5)°`` for grouped faces (the last group wins), 45° for
    ungrouped ones. Grouped faces fall back to their flat normal when the sum is
    shorter than 1e-4. ``final`` then blends with the flat normal by the group's
    smoothness/255 (0 = flat); ungrouped faces keep ``vn``.
    """
    p32, tris = _as_arrays(scene.positions, scene.triangles)
    t_count = tris.shape[0]
    if t_count == 0:
        empty = np.zeros((0, 3, 3), np.float64)
        return CornerNormals(empty, empty.copy(), np.zeros((0, 3)), np.zeros(0, bool))
    flat, bad = _flat32(p32, tris)
    tri_group = scene.triangle_groups()
    limit = _angle_limits(scene, tri_group)
    sums = _smoothed_sums(tris, p32.shape[0], flat, bad, limit).reshape(t_count, 3, 3)
    sx, sy, sz = sums[..., 0], sums[..., 1], sums[..., 2]
    length = np.sqrt(sx * sx + sy * sy + sz * sz)
    grouped = tri_group >= 0
    flat_c = np.broadcast_to(flat[:, None, :], sums.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        vn32 = sums / length[..., None]
    # Grouped: the program's 1e-4 fallback. Ungrouped: only an empty sum (possible
    # for a zero-area face) needs one; the program would give NaN there.
    fallback = np.where(grouped[:, None], length < _MIN_SUM, ~(length > 0))
    finite = np.isfinite(vn32)
    fallback |= ~(finite[..., 0] & finite[..., 1] & finite[..., 2])
    if fallback.any():
        vn32 = np.where(fallback[..., None], flat_c, vn32)
    vn = vn32.astype(np.float64)
    flat64 = flat.astype(np.float64)
    final = _blend(scene, vn, flat64, tri_group)
    return CornerNormals(vn=vn, final=final, flat=flat64, degenerate=bad)


def _blend(scene: Scene, vn: np.ndarray, flat: np.ndarray, tri_group: np.ndarray) -> np.ndarray:
    """``normalise(flat + (vn − flat)·s/255)`` per grouped face, ``flat`` for s = 0."""
    grouped = np.flatnonzero(tri_group >= 0)
    if not grouped.size:
        return vn.copy()
    every = grouped.size == tri_group.size  # all grouped: rows as slices, no copies
    final = np.empty_like(vn) if every else vn.copy()
    smoothness = np.array([g.smoothness for g in scene.groups], dtype=np.float64)
    for start in range(0, grouped.size, _BLEND_CHUNK):
        faces: slice | np.ndarray = (slice(start, start + _BLEND_CHUNK) if every
                                     else grouped[start:start + _BLEND_CHUNK])
        smooth = smoothness[tri_group[faces]]
        f = flat[faces][:, None, :]
        mixed = np.subtract(vn[faces], f)
        mixed *= (smooth / 255.0)[:, None, None]
        mixed += f
        # The Euclidean length summed left to right (as numpy's norm sums three values).
        mx, my, mz = mixed[..., 0], mixed[..., 1], mixed[..., 2]
        length = np.sqrt(mx * mx + my * my + mz * mz)[..., None]
        if bool((length > 0).all()):
            mixed /= length
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                mixed = np.where(length > 0, mixed / length, f)
        flat_faces = smooth == 0
        if flat_faces.any():
            mixed = np.where(flat_faces[:, None, None], f, mixed)
        final[faces] = mixed
    return final


def frame_vertex_normals(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Per-vertex normals of one pose (V, 3) or of many frames (F, V, 3), as the
    program computes them in frame-animation mode (spec §7): the normalised,
    unweighted sum of the flat normals of every face using the vertex.

    Zero-area faces contribute nothing; a vertex whose sum is zero gets ``+Z``; a
    vertex no face uses gets (0, 0, 0), like the program.
    """
    pos = np.asarray(positions)
    single = pos.ndim == 2
    frames = pos[None] if single else pos
    tris = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    f_count, v_count = frames.shape[0], frames.shape[1]
    out = np.zeros((f_count, v_count, 3), np.float64)
    if tris.shape[0] == 0 or v_count == 0:
        return out[0] if single else out
    used = np.bincount(tris.ravel(), minlength=v_count) > 0
    per_frame = max(1, _PAIR_BUDGET // max(1, 3 * tris.shape[0]))
    corner_vertex = tris.ravel()
    for f0 in range(0, f_count, per_frame):
        chunk = frames[f0 : f0 + per_frame].astype(np.float32)
        n = chunk.shape[0]
        flat, bad = _plane_normals32(chunk[:, tris])  # (n, T, 3)
        flat[bad] = 0.0
        acc = np.zeros((n * v_count, 3), np.float32)
        target = (np.arange(n)[:, None] * v_count + corner_vertex[None, :]).ravel()
        values = np.repeat(flat, 3, axis=1).reshape(-1, 3)
        for axis in range(3):
            np.add.at(acc[:, axis], target, values[:, axis])
        acc = acc.reshape(n, v_count, 3)
        ax, ay, az = acc[..., 0], acc[..., 1], acc[..., 2]
        length = np.sqrt(ax * ax + ay * ay + az * az)
        with np.errstate(divide="ignore", invalid="ignore"):
            unit = (acc / length[..., None]).astype(np.float64)
        empty = ~(length > 0) | ~np.isfinite(unit).all(axis=-1)
        unit[empty] = _PLUS_Z
        unit[:, ~used] = 0.0
        out[f0 : f0 + n] = unit
    return out[0] if single else out
