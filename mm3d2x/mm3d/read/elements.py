"""Decoders of the variable-size (Type A) sections: meta data, groups, external
textures, materials, projection triangles and canvas backgrounds. One Python step per
element; the arrays inside an element are numpy slices of the file bytes."""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from ...arrays import sorted_unique, widened
from ...scene import CanvasBackground, Group, Material, MaterialShading
from .. import layout as L
from .records import Elements
from .stream import PATH_LIMIT, ReadContext
from .table import Entry

_MATERIAL_FLOATS = struct.Struct("<17f")
_CANVAS_FIELDS = struct.Struct("<Bffff")
_NO_MATERIAL = 0xFFFFFFFF
#: Views a canvas background may belong to (front, back, left, right, top, bottom).
CANVAS_VIEWS = 6


def read_meta(ctx: ReadContext, entry: Entry) -> list[tuple[str, str]]:
    """Key/value pairs in file order (duplicates and empty keys kept)."""
    pairs = []
    for el in Elements(ctx, entry):
        key = el.span.asciiz("meta key")
        value = el.span.asciiz("meta value")
        pairs.append((key, value))
        el.done()
    return pairs


@dataclass
class StoredGroup:
    """A group as stored; ``material`` is the raw index (checked once materials exist)."""

    group: Group
    flags: int
    material: int
    offset: int


def read_groups(ctx: ReadContext, entry: Entry, triangle_count: int) -> list[StoredGroup]:
    """Groups with their triangle sets (sorted, unique); bad triangle indices → error."""
    out = []
    for el in Elements(ctx, entry):
        span = el.span
        flags = span.u16("group flags")
        name = span.asciiz("group name")
        n = span.u32("group triangle count")
        tris_at = span.pos
        stored = span.array("<u4", n, "group triangle index")
        smoothness = span.u8("group smoothness")
        material = span.u32("group material")
        el.done()
        if n and int(stored.max()) >= triangle_count:
            i = int(np.flatnonzero(stored >= triangle_count)[0])
            raise ctx.corrupt(f"group {el.index} ({name!r}) lists triangle {int(stored[i])} "
                              f"but there are only {triangle_count}", tris_at + 4 * i)
        # The program writes ascending lists; only other writers need sorting.
        ascending = n < 2 or bool((stored[1:] > stored[:-1]).all())
        tris = widened(stored, np.int64)
        unique = tris if ascending else sorted_unique(tris)
        if unique.size != tris.size:
            ctx.warn("group-duplicate-triangle", f"group {el.index} ({name!r}) lists a "
                     "triangle more than once; duplicates merged", tris_at)
        group = Group(name=name, triangles=unique, smoothness=smoothness)
        out.append(StoredGroup(group, flags, material, el.size_at))
    return out


def resolve_group_materials(ctx: ReadContext, groups: list[StoredGroup],
                            material_count: int) -> None:
    """Turn stored material indices into ``Group.material`` (0xFFFFFFFF = none)."""
    for i, g in enumerate(groups):
        if g.material == _NO_MATERIAL:
            g.group.material = None
        elif g.material < material_count:
            g.group.material = g.material
        else:
            raise ctx.corrupt(f"group {i} ({g.group.name!r}) uses material {g.material} but "
                              f"there are only {material_count}", g.offset)


def read_texture_paths(ctx: ReadContext, entry: Entry) -> list[str]:
    """Texture paths as stored. Old writers stored the material count here with fewer
    entries, so reading stops where the section ends."""
    paths = []
    walker = Elements(ctx, entry, bound_count=False)
    for index in range(walker.count):
        if walker.at_end:
            ctx.warn("texture-count-overstated", f"the section says {walker.count} "
                     f"textures but holds {index} (an old writer's bug)", entry.offset + 2)
            break
        el = walker.next_element(index)
        el.span.u16("texture flags")
        paths.append(el.span.asciiz("texture path", PATH_LIMIT))
        el.done()
    return paths


def read_materials(ctx: ReadContext, entry: Entry, texture_count: int, *,
                   additive_bit: bool = False) -> tuple[list[Material], np.ndarray]:
    """Materials and the texture index each stores. ``additive_bit``: flag 0x100 means
    additive blending (MM3D2020 2.1)."""
    materials = []
    stored_indices = []
    for el in Elements(ctx, entry):
        span = el.span
        flags = span.u16("material flags")
        texture_at = span.pos
        texture = span.u32("material texture index")
        name = span.asciiz("material name")
        values = span.unpack(_MATERIAL_FLOATS, "material colours")
        el.done()
        kind = flags & L.MATERIAL_TYPE_MASK
        mat = Material(
            name=name,
            ambient=np.array(values[0:4], dtype=np.float64),
            diffuse=np.array(values[4:8], dtype=np.float64),
            specular=np.array(values[8:12], dtype=np.float64),
            emissive=np.array(values[12:16], dtype=np.float64),
            shininess=float(values[16]),
            clamp_s=bool(flags & L.CLAMP_S_BIT),
            clamp_t=bool(flags & L.CLAMP_T_BIT),
            additive=additive_bit and bool(flags & L.MATERIAL_ADDITIVE_BIT),
        )
        if kind == MaterialShading.TEXTURED:
            mat.shading = MaterialShading.TEXTURED
            if texture < texture_count:
                mat.texture = texture
            else:
                ctx.warn("texture-index-out-of-range", f"material {el.index} ({name!r}) "
                         f"uses texture {texture} but there are {texture_count}; "
                         "left untextured", texture_at)
        elif kind in (MaterialShading.COLOR, MaterialShading.GRADIENT, MaterialShading.BLANK):
            mat.shading = MaterialShading(kind)
        else:
            ctx.warn("material-type-unknown", f"material {el.index} ({name!r}) has type "
                     f"{kind}; treated as blank", el.start)
            mat.shading = MaterialShading.BLANK
        materials.append(mat)
        stored_indices.append(texture)
    return materials, np.array(stored_indices, dtype=np.int64)


def read_projection_triangles(ctx: ReadContext, entry: Entry, projection_count: int,
                              triangle_count: int) -> np.ndarray:
    """Projection per triangle (-1 none). Indices ≥ 2³¹ mean "none", as in the program."""
    out = np.full(triangle_count, -1, dtype=np.int64)
    for el in Elements(ctx, entry):
        span = el.span
        proj = span.i32("projection index")
        n = span.u32("projection triangle count")
        tris = span.array("<u4", n, "projection triangle index").astype(np.int64)
        el.done()
        if proj >= projection_count:
            ctx.warn("projection-index-out-of-range", f"entry {el.index} names projection "
                     f"{proj} but there are {projection_count}; ignored", el.start)
            continue
        valid = tris < triangle_count
        if not valid.all():
            ctx.warn("projection-triangle-missing", f"entry {el.index} names triangles that "
                     "do not exist; ignored", el.start)
        out[tris[valid]] = max(proj, -1)
    return out


def read_canvas_backgrounds(ctx: ReadContext, entry: Entry, *, fork: bool = False
                            ) -> list[CanvasBackground]:
    """Background images per view (a later one for a view replaces the earlier).

    The 1.3.13 writer dropped each path's last character and added a NUL while the
    element size still counted the full path; resynchronising on the size recovers
    every following entry (the lost character cannot be recovered).
    """
    by_view: dict[int, CanvasBackground] = {}
    for el in Elements(ctx, entry):
        span = el.span
        span.u16("background flags")
        view, scale, cx, cy, cz = span.unpack(_CANVAS_FIELDS, "background fields")
        path_at = span.pos
        path = span.asciiz("background image path", PATH_LIMIT)
        consumed_end = span.pos
        surplus = el.done(warn=False)
        if surplus:
            tail = ctx.bytes_at(consumed_end, consumed_end + surplus)
            if tail.strip(b"\0") == b"":
                writer = "the MM3D2020 writer's bug" if fork else "1.3.13 writer bug"
                ctx.warn("background-path-cut", f"background {el.index} path {path!r} lost "
                         f"its last character ({writer}); resynchronised on the "
                         "element size", path_at)
            else:
                ctx.warn("element-size-larger", f"background {el.index} declares {surplus} "
                         "bytes more than its fields; skipped", el.size_at)
        if view >= CANVAS_VIEWS:
            ctx.warn("background-view-invalid", f"background {el.index} is for view {view} "
                     "(0–5 exist); ignored", el.start)
            continue
        by_view[view] = CanvasBackground(view=view, scale=float(scale),
                                         center=np.array([cx, cy, cz], dtype=np.float64),
                                         path=path)
    return list(by_view.values())
