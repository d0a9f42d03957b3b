"""Writer sections of the static model: meta data, vertices, triangles, normals,
groups, materials, textures, texture coordinates, projections, canvas backgrounds
(spec §2.1–2.12, §11.1)."""

from __future__ import annotations

import struct

import numpy as np

from ...normals import corner_normals
from ...scene import MaterialShading, Scene
from .. import layout as L
from .base import (
    PATH_LIMIT,
    Ctx,
    Section,
    asciiz,
    f32,
    fixed_names,
    flags,
    indices,
    type_a,
    type_b,
    u32,
)

_GROUP_TAIL = struct.Struct("<BI")
_MATERIAL_HEAD = struct.Struct("<HI")
_MATERIAL_FLOATS = struct.Struct("<17f")
_TEXTURE_FLAGS = struct.Struct("<H")
_CANVAS_HEAD = struct.Struct("<HBffff")
_NO_MATERIAL = 0xFFFFFFFF
_CANVAS_VIEWS = 6
#: (s, t) of corners 1–3 of a triangle without stored coordinates.
DEFAULT_UVS = np.array([[0.0, 1.0], [0.0, 0.0], [1.0, 0.0]])
_SHADING_CODES = {s.value for s in MaterialShading}


def meta(ctx: Ctx, scene: Scene) -> list[Section]:
    if not scene.metadata:
        return []
    sec = "meta"
    elements = []
    for i, pair in enumerate(scene.metadata):
        key, value = pair
        elements.append(asciiz(ctx, key, f"meta key {i}", sec, clip=True)
                        + asciiz(ctx, value, f"meta value {i} ({key!r})", sec, clip=True))
    return [type_a(L.META, elements)]


def vertices(ctx: Ctx, scene: Scene) -> list[Section]:
    v = scene.vertex_count
    if v == 0:
        return []
    sec = "vertices"
    if scene.positions.shape != (v, 3):
        raise ctx.fail(sec, f"positions have shape {scene.positions.shape}, not (V, 3)")
    rec = np.zeros(v, L.VERTEX_DTYPE)
    rec["flags"] = flags(ctx, scene.editor.vertex_flags, v, "vertex", sec)
    rec["xyz"] = f32(ctx, scene.positions, "vertex coordinate", sec)
    return [type_b(L.VERTICES, rec)]


def triangles(ctx: Ctx, scene: Scene) -> list[Section]:
    t = scene.triangle_count
    if t == 0:
        return []
    sec = "triangles"
    rec = np.zeros(t, L.TRIANGLE_DTYPE)
    rec["flags"] = flags(ctx, scene.editor.triangle_flags, t, "triangle", sec)
    rec["v"] = indices(ctx, scene.triangles, scene.vertex_count, "triangle vertex", sec)
    return [type_b(L.TRIANGLES, rec)]


def triangle_normals(ctx: Ctx, scene: Scene) -> list[Section]:
    """The angle-limited corner normals (``vn``), as the program stores them."""
    t = scene.triangle_count
    if t == 0:
        return []
    rec = np.zeros(t, L.TRIANGLE_NORMAL_DTYPE)
    rec["triangle"] = np.arange(t, dtype=np.uint32)
    rec["normals"] = corner_normals(scene).vn.astype(np.float32)
    return [type_b(L.TRIANGLE_NORMALS, rec)]


def groups(ctx: Ctx, scene: Scene) -> list[Section]:
    if not scene.groups:
        return []
    sec = "groups"
    gflags = flags(ctx, scene.editor.group_flags, len(scene.groups), "group", sec)
    elements = []
    for i, g in enumerate(scene.groups):
        what = f"group {i} ({g.name!r})"
        name = asciiz(ctx, g.name, f"{what} name", sec)
        tris = indices(ctx, np.asarray(g.triangles).ravel(), scene.triangle_count,
                       f"{what} triangle", sec)
        # The program keeps a sorted set: ascending, each triangle once.
        tris = np.unique(tris)
        if not 0 <= int(g.smoothness) <= 255:
            raise ctx.fail(sec, f"{what} smoothness {g.smoothness} is not in 0..255")
        if g.material is None:
            material = _NO_MATERIAL
        else:
            material = int(indices(ctx, np.array([g.material]), len(scene.materials),
                                   f"{what} material", sec)[0])
        elements.append(struct.pack("<H", int(gflags[i])) + name + u32(tris.size)
                        + tris.astype("<u4").tobytes()
                        + _GROUP_TAIL.pack(int(g.smoothness), material))
    return [type_a(L.GROUPS, elements)]


def smoothness_angles(ctx: Ctx, scene: Scene) -> list[Section]:
    if not scene.groups:
        return []
    sec = "smoothness angles"
    angles = np.array([g.smooth_angle for g in scene.groups], dtype=np.int64)
    bad = (angles < 0) | (angles > 255)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ctx.fail(sec, f"group {i} smoothing angle {int(angles[i])} is not in 0..255")
    rec = np.zeros(len(scene.groups), L.SMOOTH_ANGLE_DTYPE)
    rec["group"] = np.arange(len(scene.groups), dtype=np.uint32)
    rec["angle"] = angles.astype(np.uint8)
    return [type_b(L.SMOOTHNESS_ANGLES, rec)]


def texture_table(ctx: Ctx, scene: Scene, paths: list[str]) -> tuple[list[str], np.ndarray]:
    """The external-texture list (distinct paths of textured materials, in material
    order, as the 1.3.13+ writer builds it) and every material's stored index (0 for
    untextured materials)."""
    sec = "materials"
    table: list[str] = []
    where: dict[str, int] = {}
    stored = np.zeros(len(scene.materials), np.int64)
    unbound = []
    for m, mat in enumerate(scene.materials):
        if int(mat.shading) not in _SHADING_CODES:
            raise ctx.fail(sec, f"material {m} ({mat.name!r}) has shading {mat.shading!r}")
        if mat.shading != MaterialShading.TEXTURED:
            continue
        if mat.texture is None:
            unbound.append(m)
            continue
        t = int(indices(ctx, np.array([mat.texture]), len(scene.textures),
                        f"material {m} ({mat.name!r}) texture", sec)[0])
        path = paths[t]
        if path not in where:
            where[path] = len(table)
            table.append(path)
        stored[m] = where[path]
    # A textured material without image keeps an index past the end of the list.
    kept = np.asarray(scene.editor.material_texture_indices)
    for m in unbound:
        old = int(kept[m]) if kept.shape == (len(scene.materials),) else -1
        stored[m] = old if len(table) <= old <= 0xFFFFFFFF else len(table)
        ctx.warn("material-no-texture", f"material {m} ({scene.materials[m].name!r}) "
                 "is textured but has no texture; stored with an index past the texture "
                 "list", sec)
    return table, stored


def materials(ctx: Ctx, scene: Scene, stored: np.ndarray) -> list[Section]:
    if not scene.materials:
        return []
    sec = "materials"
    elements = []
    for m, mat in enumerate(scene.materials):
        what = f"material {m} ({mat.name!r})"
        code = int(mat.shading) | (L.CLAMP_S_BIT if mat.clamp_s else 0) | (
            L.CLAMP_T_BIT if mat.clamp_t else 0)
        colours = [np.asarray(c, dtype=np.float64).ravel()
                   for c in (mat.ambient, mat.diffuse, mat.specular, mat.emissive)]
        if any(c.shape != (4,) for c in colours):
            raise ctx.fail(sec, f"{what} colours must be RGBA")
        values = f32(ctx, np.concatenate(colours + [np.array([mat.shininess])]),
                     f"{what} colour", sec)
        elements.append(_MATERIAL_HEAD.pack(code, int(stored[m]))
                        + asciiz(ctx, mat.name, f"{what} name", sec)
                        + values.astype("<f4").tobytes())
    return [type_a(L.MATERIALS, elements)]


def external_textures(ctx: Ctx, table: list[str]) -> list[Section]:
    if not table:
        return []
    sec = "external textures"
    elements = [_TEXTURE_FLAGS.pack(0) + asciiz(ctx, p, f"texture path {i}", sec,
                                                limit=PATH_LIMIT)
                for i, p in enumerate(table)]
    return [type_a(L.EXTERNAL_TEXTURES, elements)]


def texture_coordinates(ctx: Ctx, scene: Scene) -> list[Section]:
    """Always written, one record per triangle (count 0 without triangles)."""
    t = scene.triangle_count
    sec = "texture coordinates"
    uvs = np.asarray(scene.uvs, dtype=np.float64)
    if uvs.shape != (t, 3, 2):
        if uvs.size == 0:
            uvs = np.broadcast_to(DEFAULT_UVS, (t, 3, 2))
            if t:
                ctx.info("texcoords-default", "the scene has no texture coordinates; the "
                         "program's defaults are written", sec)
        else:
            raise ctx.fail(sec, f"uvs have shape {uvs.shape}, not ({t}, 3, 2)")
    rec = np.zeros(t, L.TEXCOORD_DTYPE)
    rec["triangle"] = np.arange(t, dtype=np.uint32)
    st = f32(ctx, uvs, "texture coordinate", sec)
    rec["s"] = st[..., 0]
    rec["t"] = st[..., 1]
    return [type_b(L.TEXTURE_COORDINATES, rec)]


def triangle_projection_of(ctx: Ctx, scene: Scene) -> np.ndarray:
    """Projection index per triangle (-1 none), validated."""
    sec = "projection triangles"
    t = scene.triangle_count
    arr = np.asarray(scene.editor.triangle_projections)
    if arr.size == 0:
        return np.full(t, -1, np.int64)
    if arr.shape != (t,):
        raise ctx.fail(sec, f"{arr.shape[0]} triangle projections for {t} triangles")
    return indices(ctx, arr, len(scene.editor.projections), "triangle projection", sec,
                   allow_none=True)


def projection_triangles(ctx: Ctx, scene: Scene, per_triangle: np.ndarray) -> list[Section]:
    """One entry per projection (empty ones included) when any triangle has one."""
    if not (per_triangle >= 0).any():
        return []
    order = np.argsort(per_triangle, kind="stable")
    sorted_proj = per_triangle[order]
    elements = []
    for p in range(len(scene.editor.projections)):
        lo, hi = np.searchsorted(sorted_proj, [p, p + 1])
        tris = order[lo:hi].astype("<u4")
        elements.append(u32(p) + u32(tris.size) + tris.tobytes())
    return [type_a(L.PROJECTION_TRIANGLES, elements)]


def texture_projections(ctx: Ctx, scene: Scene) -> list[Section]:
    projs = scene.editor.projections
    if not projs:
        return []
    sec = "texture projections"
    rec = np.zeros(len(projs), L.PROJECTION_DTYPE)
    names = fixed_names(ctx, [p.name for p in projs], "projection", sec)
    rec["name"] = names.view("V40")
    types = np.array([p.type for p in projs], dtype=np.int64)
    if (types < -(2**31)).any() or (types >= 2**31).any():
        raise ctx.fail(sec, "projection type does not fit in 32 bits")
    rec["type"] = types
    for field in ("position", "up", "seam", "range"):
        values = np.array([np.asarray(getattr(p, field), dtype=np.float64).ravel()
                           for p in projs])
        width = 4 if field == "range" else 3
        if values.shape != (len(projs), width):
            raise ctx.fail(sec, f"projection {field} must have {width} values")
        rec[field] = f32(ctx, values, f"projection {field}", sec)
    return [type_b(L.TEXTURE_PROJECTIONS, rec)]


def canvas_backgrounds(ctx: Ctx, scene: Scene) -> list[Section]:
    """Non-empty views in view order; a later entry for a view replaces an earlier."""
    sec = "canvas backgrounds"
    by_view = {}
    for i, bg in enumerate(scene.editor.canvas_backgrounds):
        if not 0 <= int(bg.view) < _CANVAS_VIEWS:
            raise ctx.fail(sec, f"background {i} is for view {bg.view}; views are 0..5")
        if int(bg.view) in by_view:
            ctx.warn("background-replaced", f"background {i} replaces an earlier one "
                     f"for view {bg.view}", sec)
        by_view[int(bg.view)] = bg
    elements = []
    for view in range(_CANVAS_VIEWS):
        found = by_view.get(view)
        if found is None or not found.path:
            continue
        bg = found
        center = np.asarray(bg.center, dtype=np.float64).ravel()
        if center.shape != (3,):
            raise ctx.fail(sec, f"background for view {view}: centre must have 3 values")
        vals = f32(ctx, np.concatenate([[bg.scale], center]), "background", sec)
        path = asciiz(ctx, bg.path.replace("/", "\\"), f"background {view} path", sec,
                      limit=PATH_LIMIT)
        elements.append(_CANVAS_HEAD.pack(0, view, *(float(x) for x in vals)) + path)
    return [type_a(L.CANVAS_BACKGROUNDS, elements)] if elements else []
