"""Joint influences of vertices and points, resolved exactly as the program loads them.

Per object, records are added in file order: a joint already listed is overwritten in
place, a new joint is appended while fewer than 4 are listed, otherwise dropped. After
every add, remainder weights are recomputed (order-dependent, see ``_remainders``).

Objects without remainder records are resolved with whole-array operations; only the
objects that have a remainder record are replayed record by record.
"""

from __future__ import annotations

import numpy as np

from ...arrays import TEMPORARY_HUGE_PAGES_FROM, empty_in_huge_pages, widened
from ...scene import MAX_INFLUENCES, InfluenceKind, Influences
from .. import layout as L
from .records import Records
from .stream import ReadContext

_REMAINDER = int(InfluenceKind.REMAINDER)


def resolve(ctx: ReadContext, count: int, joint_count: int, obj: np.ndarray,
            joint: np.ndarray, kind: np.ndarray, weight: np.ndarray, what: str,
            offset: int | None) -> Influences:
    """Influence lists of ``count`` objects from records in file order (all in range)."""
    out = Influences.empty(count)
    if obj.size == 0:
        return out
    has_remainder = np.zeros(count, dtype=bool)
    has_remainder[obj[kind == _REMAINDER]] = True
    slow = has_remainder[obj]
    dropped = _resolve_plain(out, joint_count, obj[~slow], joint[~slow], kind[~slow],
                             weight[~slow])
    if slow.any():
        dropped += _replay(out, obj[slow], joint[slow], kind[slow], weight[slow])
    if dropped:
        ctx.warn("influence-limit", f"{dropped} {what} influences beyond the limit of "
                 f"{MAX_INFLUENCES} per object dropped", offset)
    return out


def _resolve_plain(out: Influences, joint_count: int, obj: np.ndarray, joint: np.ndarray,
                   kind: np.ndarray, weight: np.ndarray) -> int:
    """No remainders: each object keeps its first 4 distinct joints in order of first
    appearance, each with the values of that joint's last record."""
    if obj.size == 0:
        return 0
    key = obj * max(joint_count, 1) + joint
    if _assign_in_file_order(out, obj, key, joint, kind, weight):
        return 0
    # One stable sort: each run of equal keys starts at its first record, ends at its last.
    by_key = np.argsort(key, kind="stable")
    sorted_key = key[by_key]
    run_start = np.ones(key.size, dtype=bool)
    run_start[1:] = sorted_key[1:] != sorted_key[:-1]
    starts = np.flatnonzero(run_start)
    ends = np.append(starts[1:], key.size) - 1
    first, last = by_key[starts], by_key[ends]
    order = np.lexsort((first, obj[first]))
    first, last = first[order], last[order]
    owners = obj[first]
    new_owner = np.ones(owners.size, dtype=bool)
    new_owner[1:] = owners[1:] != owners[:-1]
    run_start = np.flatnonzero(new_owner)
    run_len = np.diff(np.append(run_start, owners.size))
    slot = np.arange(owners.size) - np.repeat(run_start, run_len)
    kept = slot < MAX_INFLUENCES
    o, s = owners[kept], slot[kept]
    out.joints[o, s] = joint[first[kept]]
    out.kinds[o, s] = kind[last[kept]]
    out.weights[o, s] = weight[last[kept]]
    return int((~kept).sum())


def _assign_in_file_order(out: Influences, obj: np.ndarray, key: np.ndarray,
                          joint: np.ndarray, kind: np.ndarray, weight: np.ndarray) -> bool:
    """The usual layout, without sorting: records grouped by object in ascending order,
    at most 4 per object, no joint twice in one object — so every record is appended
    and its slot is its place in the object's run. False (nothing written) otherwise."""
    step = np.diff(obj)
    if (step < 0).any():
        return False
    new_owner = np.ones(obj.size, dtype=bool)
    new_owner[1:] = step != 0
    run_start = np.flatnonzero(new_owner)
    slot = np.arange(obj.size) - np.repeat(run_start, np.diff(np.append(run_start, obj.size)))
    if slot.max(initial=0) >= MAX_INFLUENCES:
        return False
    for back in range(1, MAX_INFLUENCES):
        if (key[back:] == key[:-back])[slot[back:] >= back].any():
            return False  # a joint listed again in its object
    out.joints[obj, slot] = joint
    out.kinds[obj, slot] = kind
    out.weights[obj, slot] = weight
    return True


def _replay(out: Influences, obj: np.ndarray, joint: np.ndarray, kind: np.ndarray,
            weight: np.ndarray) -> int:
    """Record-by-record replay of the program's add rule for objects with remainders."""
    dropped = 0
    lists: dict[int, list[list]] = {}
    for o, j, k, w in zip(obj.tolist(), joint.tolist(), kind.tolist(), weight.tolist(),
                              strict=True):
        entries = lists.setdefault(o, [])
        for e in entries:
            if e[0] == j:
                e[1], e[2] = k, w
                break
        else:
            if len(entries) >= MAX_INFLUENCES:
                dropped += 1
                continue
            entries.append([j, k, w])
        _remainders(entries)
    for o, entries in lists.items():
        for s, (j, k, w) in enumerate(entries):
            out.joints[o, s], out.kinds[o, s], out.weights[o, s] = j, k, w
    return dropped


def _remainders(entries: list[list]) -> None:
    """Share what the other weights leave of 1.0 among the remainder entries, scanning
    in order and stopping once nothing remains; otherwise leave them unchanged."""
    remaining = 1.0
    n = 0
    for _, k, w in entries:
        if remaining <= 0:
            break
        if k == _REMAINDER:
            n += 1
        else:
            remaining -= w
    if n > 0 and remaining > 0:
        share = remaining / n
        for e in entries:
            if e[1] == _REMAINDER:
                e[2] = share


def from_weighted(ctx: ReadContext, recs: Records, vertex_count: int, point_count: int,
                  joint_count: int, offset: int) -> tuple[Influences, Influences]:
    """Vertex and point influences of the weighted-influences section."""
    rec = recs.array
    plain = _plain_vertex_records(rec, vertex_count, joint_count)
    if plain is not None:
        return plain, Influences.empty(point_count)
    obj_type = rec["object"].astype(np.int64)
    index = rec["index"].astype(np.int64)
    joint = rec["joint"].astype(np.int64)
    kind = rec["kind"].astype(np.int64)
    kind[(kind < 0) | (kind > _REMAINDER)] = int(InfluenceKind.CUSTOM)
    weight = rec["weight"].astype(np.float64) / 100.0
    other = (obj_type != L.OBJECT_VERTEX) & (obj_type != L.OBJECT_POINT)
    if other.any():
        ctx.warn("influence-object-unknown", f"{int(other.sum())} records are for object "
                 "types other than vertex (0) or point (2); ignored", offset)
    results = []
    for code, count, what in ((L.OBJECT_VERTEX, vertex_count, "vertex"),
                              (L.OBJECT_POINT, point_count, "point")):
        mine = obj_type == code
        valid = mine & (index < count) & (joint < joint_count)
        bad = int((mine & ~valid).sum())
        if bad:
            ctx.warn("influence-out-of-range", f"{bad} {what} influence records name a "
                     f"{what} or joint that does not exist; ignored", offset)
        results.append(resolve(ctx, count, joint_count, index[valid], joint[valid],
                               kind[valid], weight[valid], what, offset))
    points = results[1]
    listed = points.joints >= 0
    total = np.where(listed, points.weights, 0.0).sum(axis=1)
    unusable = listed.any(axis=1) & ~(total > 0)
    if unusable.any():
        ctx.warn("point-influence-sum-nonpositive", f"{int(unusable.sum())} points have "
                 "influence weights summing to zero or less (the program moves them to "
                 "the origin when animated)", offset)
    return results[0], points


def _plain_vertex_records(rec: np.ndarray, vertex_count: int, joint_count: int
                          ) -> Influences | None:
    """The layout the program writes, resolved without the general machinery: every
    record for a vertex, in range, custom or automatic, grouped by ascending vertex with
    at most 4 distinct joints each (so each record is appended in turn). None otherwise;
    then the general path decides, warnings included."""
    n = rec.size
    if n == 0 or rec["object"].any():
        return None  # empty, or a record for a point or an unknown object type
    # Packed fields are unaligned and strided: contiguous copies make every pass cheaper.
    vertex, joint, kind = (widened(rec[f], rec.dtype[f], from_bytes=TEMPORARY_HUGE_PAGES_FROM)
                           for f in ("index", "joint", "kind"))
    if int(vertex.max()) >= vertex_count or int(joint.max()) >= joint_count:
        return None
    if int(kind.max()) >= _REMAINDER:
        return None  # remainders, or kinds the general path maps to custom
    if n > 1 and bool((vertex[1:] < vertex[:-1]).any()):
        return None
    per_vertex, rest = divmod(n, vertex_count)
    if rest == 0 and per_vertex <= MAX_INFLUENCES and _every_vertex_has(vertex, per_vertex):
        # The same number of records for every vertex: whole columns, no scatter.
        rows = (vertex_count, per_vertex)
        joints = joint.reshape(rows)
        for a in range(per_vertex):
            for b in range(a + 1, per_vertex):
                if (joints[:, a] == joints[:, b]).any():
                    return None  # a joint listed again for its vertex
        out = _empty_influences(vertex_count)
        out.joints[:, :per_vertex] = joints
        out.kinds[:, :per_vertex] = kind.reshape(rows)
        np.divide(rec["weight"].reshape(rows), 100.0, out=out.weights[:, :per_vertex])
        return out
    # In ascending runs of at most 4, a record's slot is the number of b for which its
    # b-th predecessor is for the same vertex.
    slot = np.zeros(n, np.int8)
    for b in range(1, MAX_INFLUENCES + 1):
        same = vertex[b:] == vertex[:-b]
        if b == MAX_INFLUENCES:
            if same.any():
                return None  # a fifth record for one vertex
            break
        if (same & (joint[b:] == joint[:-b])).any():
            return None  # a joint listed again for its vertex
        slot[b:] += same
        del same
    at = empty_in_huge_pages(n, np.intp, from_bytes=TEMPORARY_HUGE_PAGES_FROM)
    at[...] = vertex
    del vertex
    at *= MAX_INFLUENCES
    at += slot
    del slot
    out = _empty_influences(vertex_count)
    out.joints.reshape(-1)[at] = joint
    out.kinds.reshape(-1)[at] = kind
    out.weights.reshape(-1)[at] = np.ascontiguousarray(rec["weight"])
    out.weights /= 100.0  # the empty slots stay 0
    return out


def _every_vertex_has(vertex: np.ndarray, per_vertex: int) -> bool:
    """Whether the (ascending) vertex column is 0, 0, …, 1, 1, … with ``per_vertex``
    records each."""
    heads = vertex[::per_vertex]
    if int(heads[0]) != 0 or (heads.size > 1 and not bool((heads[1:] - heads[:-1] == 1).all())):
        return False
    rows = vertex.reshape(-1, per_vertex)
    return bool((rows[:, 1:] == rows[:, :1]).all())


def _empty_influences(count: int) -> Influences:
    """:meth:`Influences.empty` as views of one block in huge pages (see
    :func:`~mm3d2x.arrays.empty_in_huge_pages`)."""
    block = empty_in_huge_pages((3, count, MAX_INFLUENCES), np.int64)
    block[0] = -1
    block[1:] = 0  # kinds CUSTOM, weights 0.0
    return Influences(joints=block[0], kinds=block[1], weights=block[2].view(np.float64))


def from_joint_vertices(ctx: ReadContext, vertex: np.ndarray, joint: np.ndarray,
                        vertex_count: int, joint_count: int, offset: int) -> Influences:
    """Influences of the deprecated joint-vertices section: custom, weight 1.0 each."""
    n = vertex.size
    return resolve(ctx, vertex_count, joint_count, vertex, joint,
                   np.full(n, int(InfluenceKind.CUSTOM), np.int64), np.ones(n), "vertex",
                   offset)
