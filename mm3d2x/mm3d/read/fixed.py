"""Decoders of the fixed-size (Type B) sections: whole-array numpy work, no per-record
loops except for the text of names."""

from __future__ import annotations

import numpy as np

from ...arrays import empty_in_huge_pages, widened
from ...scene import DEFAULT_SMOOTH_ANGLE, Joint, Point, Projection
from .. import layout as L
from .records import read_records
from .stream import ReadContext
from .table import Entry

#: Corner texture coordinates of a triangle without a record: (s, t) per corner.
DEFAULT_CORNER_UVS = np.array([[0.0, 1.0], [0.0, 0.0], [1.0, 0.0]])
#: Largest smoothing angle the program uses (degrees).
MAX_SMOOTH_ANGLE = 180


def _first_bad(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def last_occurrences(keys: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """Of the record positions ``candidates`` (ascending), the last one of each key."""
    reversed_ = candidates[::-1]
    _, first = np.unique(keys[reversed_], return_index=True)
    return reversed_[first]


def read_vertices(ctx: ReadContext, entry: Entry) -> tuple[np.ndarray, np.ndarray]:
    """Positions (V, 3) float64 and flags (V,)."""
    rec = read_records(ctx, entry, L.VERTEX_DTYPE).array
    return widened(rec["xyz"], np.float64), widened(rec["flags"], np.int64)


def read_triangles(ctx: ReadContext, entry: Entry, vertex_count: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Vertex indices (T, 3) and flags (T,); an index past the vertices is an error."""
    recs = read_records(ctx, entry, L.TRIANGLE_DTYPE)
    tris = widened(recs.array["v"], np.int64)  # then bounds on aligned words: faster
    if tris.size and int(tris.max()) >= vertex_count:
        i = _first_bad(np.asarray((tris >= vertex_count).any(axis=1)))
        raise ctx.corrupt(f"triangle {i} uses vertex {int(tris[i].max())} but there are "
                          f"only {vertex_count} vertices", recs.offset_of(i))
    return tris, widened(recs.array["flags"], np.int64)


def read_texcoords(ctx: ReadContext, entry: Entry | None, triangle_count: int) -> np.ndarray:
    """Per-corner (T, 3, 2) coordinates; triangles without a record keep the defaults."""
    if entry is None:
        return np.broadcast_to(DEFAULT_CORNER_UVS, (triangle_count, 3, 2)).copy()
    rec = read_records(ctx, entry, L.TEXCOORD_DTYPE).array
    stored = rec["triangle"]
    if stored.shape[0] == triangle_count and triangle_count and int(stored[0]) == 0 and (
            int(stored[-1]) == triangle_count - 1 and bool((stored[1:] > stored[:-1]).all())):
        # One record per triangle, in order (what the program writes): every corner set.
        uvs = empty_in_huge_pages((triangle_count, 3, 2), np.float64)
        uvs[:, :, 0], uvs[:, :, 1] = rec["s"], rec["t"]
        return uvs
    uvs = np.broadcast_to(DEFAULT_CORNER_UVS, (triangle_count, 3, 2)).copy()
    tri = stored.astype(np.int64)
    valid = tri < triangle_count
    if not valid.all():
        ctx.warn("texcoord-triangle-missing", f"{int((~valid).sum())} records name "
                 "triangles that do not exist; ignored", entry.offset)
    # Missing or repeated triangles: the last record wins.
    keep = last_occurrences(tri, np.flatnonzero(valid))
    uvs[tri[keep], :, 0] = rec["s"][keep]
    uvs[tri[keep], :, 1] = rec["t"][keep]
    return uvs


def read_joints(ctx: ReadContext, entry: Entry, *, v2: bool = False, with_scale: bool = False
                ) -> tuple[list[Joint], np.ndarray]:
    """Joints with parents checked (byte-swap retry, 1.x only), and their flags.

    ``v2``: an MM3D2020 file (record size by version, parents may follow their
    children); ``with_scale``: 2.0 records, which end with the rest scale.
    """
    dtype = L.JOINT_2020_DTYPE if with_scale else L.JOINT_DTYPE
    recs = read_records(ctx, entry, dtype, by_version=v2)
    rec = recs.array
    count = len(recs)
    parents = rec["parent"].astype(np.int64)
    too_big = parents >= count
    if v2 and too_big.any():
        i = _first_bad(too_big)
        raise ctx.corrupt(f"joint {i} has parent {int(parents[i])} but there are only "
                          f"{count} joints", recs.offset_of(i) + 42)
    if too_big.any():
        swapped = rec["parent"].astype("<i4").byteswap().astype(np.int64)
        fixable = too_big & (swapped >= -1) & (swapped < count)
        if (too_big & ~fixable).any():
            i = _first_bad(too_big & ~fixable)
            raise ctx.corrupt(f"joint {i} has parent {int(parents[i])} but there are only "
                              f"{count} joints", recs.offset_of(i) + 42)
        parents[fixable] = swapped[fixable]
        ctx.warn("joint-parent-byteswapped", f"{int(fixable.sum())} joint parents were "
                 "stored big-endian (old Misfit Model 3D); byte-swapped", entry.offset)
    below = parents < -1
    if below.any():
        ctx.warn("joint-parent-invalid", f"{int(below.sum())} joints have a negative parent "
                 "other than -1; made roots", recs.offset_of(_first_bad(below)) + 42)
        parents[below] = -1
    index = np.arange(count)
    if (parents == index).any():
        ctx.warn("joint-parent-self", "a joint is its own parent; kept as stored",
                 recs.offset_of(_first_bad(parents == index)) + 42)
    forward = parents > index
    if forward.any() and not v2:  # the fork reorders its hierarchy freely
        ctx.warn("joint-parent-forward", f"{int(forward.sum())} joints name a parent stored "
                 "after them (the program expects parents first); kept as stored",
                 recs.offset_of(_first_bad(forward)) + 42)
    rotations = rec["rotation"].astype(np.float64)
    translations = rec["translation"].astype(np.float64)
    scales = rec["scale"].astype(np.float64) if with_scale else np.ones((count, 3))
    joints = [
        Joint(name=ctx.fixed_name(rec["name"][i], recs.offset_of(i) + 2, 39),
              parent=int(parents[i]), rotation=rotations[i], translation=translations[i],
              scale=scales[i])
        for i in range(count)
    ]
    return joints, rec["flags"].astype(np.int64)


def read_joint_vertices(ctx: ReadContext, entry: Entry, vertex_count: int,
                        joint_count: int) -> tuple[np.ndarray, np.ndarray]:
    """(vertex, joint) pairs of the deprecated section; any out-of-range pair is an error."""
    recs = read_records(ctx, entry, L.JOINT_VERTEX_DTYPE)
    vertex = recs.array["vertex"].astype(np.int64)
    joint = recs.array["joint"].astype("<i4").view("<u4").astype(np.int64)
    bad = (vertex >= vertex_count) | (joint >= joint_count)
    if bad.any():
        i = _first_bad(bad)
        raise ctx.corrupt(f"record {i} links vertex {int(vertex[i])} to joint "
                          f"{int(joint[i])} (vertices {vertex_count}, joints {joint_count})",
                          recs.offset_of(i))
    return vertex, joint


def read_points(ctx: ReadContext, entry: Entry, joint_count: int, *, v2: bool = False,
                with_scale: bool = False
                ) -> tuple[list[Point], np.ndarray, np.ndarray, np.ndarray]:
    """Points, their flags, stored type fields and stored (deprecated) joint indices.

    A joint index past the joints (which the program answers by dropping the point and
    shifting every later one) keeps the point, unattached, with a warning. MM3D2020
    files (``v2``) store -1 there and nothing reads it. ``with_scale`` as for joints.
    """
    dtype = L.POINT_2020_DTYPE if with_scale else L.POINT_DTYPE
    recs = read_records(ctx, entry, dtype, by_version=v2)
    rec = recs.array
    joint_idx = rec["joint"].astype(np.int64)
    bad = joint_idx >= joint_count
    if bad.any() and v2:
        joint_idx = np.where(bad, -1, joint_idx)
    elif bad.any():
        ctx.warn("point-joint-out-of-range", f"{int(bad.sum())} points name joint indices "
                 f"past the {joint_count} joints; kept unattached",
                 recs.offset_of(_first_bad(bad)) + 46)
    rotations = rec["rotation"].astype(np.float64)
    positions = rec["position"].astype(np.float64)
    scales = rec["scale"].astype(np.float64) if with_scale else np.ones((len(recs), 3))
    points = [
        Point(name=ctx.fixed_name(rec["name"][i], recs.offset_of(i) + 2, 39),
              rotation=rotations[i], position=positions[i], scale=scales[i])
        for i in range(len(recs))
    ]
    return points, rec["flags"].astype(np.int64), rec["type"].astype(np.int64), joint_idx


def read_smooth_angles(ctx: ReadContext, entry: Entry, group_count: int) -> np.ndarray:
    """Angle per group (default 89°, > 180 clamped; out-of-range groups ignored)."""
    angles = np.full(group_count, DEFAULT_SMOOTH_ANGLE, dtype=np.int64)
    rec = read_records(ctx, entry, L.SMOOTH_ANGLE_DTYPE).array
    group = rec["group"].astype(np.int64)
    valid = group < group_count
    if not valid.all():
        ctx.warn("smooth-angle-group-missing", f"{int((~valid).sum())} records name groups "
                 "that do not exist; ignored", entry.offset)
    value = np.minimum(rec["angle"].astype(np.int64), MAX_SMOOTH_ANGLE)
    if (rec["angle"] > MAX_SMOOTH_ANGLE).any():
        ctx.warn("smooth-angle-clamped", "smoothing angles above 180° clamped to 180°",
                 entry.offset)
    keep = last_occurrences(group, np.flatnonzero(valid))
    angles[group[keep]] = value[keep]
    return angles


def read_projections(ctx: ReadContext, entry: Entry) -> list[Projection]:
    """Texture projections (editor tools); names may fill all 40 bytes."""
    recs = read_records(ctx, entry, L.PROJECTION_DTYPE)
    rec = recs.array
    pos = rec["position"].astype(np.float64)
    up = rec["up"].astype(np.float64)
    seam = rec["seam"].astype(np.float64)
    rng = rec["range"].astype(np.float64)
    return [
        Projection(name=ctx.fixed_name(bytes(rec["name"][i]), recs.offset_of(i) + 2, 40),
                   type=int(rec["type"][i]), position=pos[i], up=up[i], seam=seam[i],
                   range=rng[i])
        for i in range(len(recs))
    ]

