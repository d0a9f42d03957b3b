"""MM3D reader: file bytes → :class:`~mm3d2x.scene.Scene`.

Sections are found through the offset table and decoded in the program's dependency
order (not file order). Every count is bounded by its section's bytes before anything
is allocated; damaged input raises a :class:`~mm3d2x.report.FormatError` subclass naming
file, section and offset, and recoverable oddities become warnings in the report.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ...arrays import empty_in_huge_pages
from ...confine import DEFAULT_MAX_FILE_SIZE, Confinement, read_input_buffer
from ...report import CorruptDataError, MM3DError, Report
from ...scene import EditorData, Influences, Scene, SourceInfo, Texture
from ...textures import TextureLookup, find_texture, texture_problem
from .. import layout as L
from .anims import read_frame_clips, read_frame_points, read_skeletal
from .anims_2020 import (
    read_animations_2021,
    read_frame_clips_2020,
    read_frame_points_2020,
    read_skeletal_2020,
)
from .elements import (
    read_canvas_backgrounds,
    read_groups,
    read_materials,
    read_meta,
    read_projection_triangles,
    read_texture_paths,
    resolve_group_materials,
)
from .fixed import (
    read_joint_vertices,
    read_joints,
    read_points,
    read_projections,
    read_smooth_angles,
    read_texcoords,
    read_triangles,
    read_vertices,
)
from .influences import from_joint_vertices, from_weighted
from .records import read_records
from .sections_2020 import (
    apply_scale_factors,
    read_object_colors,
    read_triangle_colors,
    read_utilities,
    read_uv_animations,
)
from .stream import ReadContext
from .table import (
    LEGACY_ANIMATION_CODES,
    Entry,
    Table,
    declared_counts,
    raw_sections,
    read_table,
    section_infos,
)

__all__ = ["read_mm3d"]


def read_mm3d(
    source: Path | bytes,
    *,
    base_dir: Path | None = None,
    texture_dirs: Sequence[Path] = (),
    report: Report | None = None,
    policy: Confinement | None = None,
) -> Scene:
    """Decode an MM3D file into a scene: format 1.x (``MISFIT3D`` magic) or the fork's
    2.0 / 2.1 (``MM3D2020`` magic).

    ``source`` is a path or the file's bytes. Textures are resolved against
    ``base_dir`` (default: the file's folder) and then ``texture_dirs``; missing ones
    are kept with ``resolved=None`` and a ``texture-missing`` warning. ``policy``
    decides which files may be opened (default: the model's folder and
    ``texture_dirs``); a refused texture is kept unresolved with a
    ``texture-refused`` warning.
    Raises a :class:`~mm3d2x.report.FormatError` subclass on bad input.
    """
    path: Path | None = None
    data: bytes | memoryview
    if isinstance(source, (bytes, bytearray, memoryview)):
        data = bytes(source)
    else:
        path = Path(source)
        data = read_input_buffer(path, policy.max_file_size if policy else DEFAULT_MAX_FILE_SIZE,
                                 head=_TABLE_LIMIT, unread=_unread_bodies)
        if base_dir is None:
            base_dir = path.parent
    if policy is None:
        policy = Confinement.build(base_dir, texture_dirs)
    if report is None:
        report = Report(file=str(path) if path is not None else None)
    ctx = ReadContext(data=data, file=report.file or (str(path) if path else None),
                      report=report)
    try:
        # Signalling NaNs and the like are data here, not numerical accidents.
        with np.errstate(all="ignore"):
            scene = _decode(ctx, base_dir, texture_dirs, policy)
    except MM3DError:
        raise
    except (MemoryError, RecursionError) as exc:
        raise CorruptDataError(f"the file describes more data than can be held "
                               f"({type(exc).__name__})", file=ctx.file,
                               section=ctx.section) from exc
    except Exception as exc:  # noqa: BLE001 - last line of defence for hostile bytes
        raise CorruptDataError(f"undecodable data ({type(exc).__name__}: {exc})",
                               file=ctx.file, section=ctx.section) from exc
    scene.name = path.stem if path is not None else "model"
    scene.source.path = path
    return scene


#: Bytes of the largest header and offset table (the count is one byte).
_TABLE_LIMIT = L.HEADER_SIZE + L.TABLE_ENTRY_SIZE * 255
#: Bytes of a section header: flags, count and (Type B) element size.
_SECTION_HEAD = 10


def _unread_bodies(data: memoryview) -> list[tuple[int, int]]:
    """Ranges of the file the decoder never looks at, given its header and table: the
    bodies (not the headers, which ``mm3d2x info`` shows) of sections the program never
    reads, of sections a newer one supersedes and of repeated sections."""
    try:
        table = read_table(ReadContext(data=data, file=None, report=Report()))
    except MM3DError:
        return []  # the decode proper reports it
    unknown = {e.index for e in table.unknown}
    superseded = set(L.KNOWN_UNREAD)
    if L.WEIGHTED_INFLUENCES in table.sections:
        superseded.add(L.JOINT_VERTICES)
    if table.v21:
        superseded |= LEGACY_ANIMATION_CODES
    return [(e.offset + _SECTION_HEAD, e.end) for e in table.entries
            if e.index not in unknown and e.code != L.END_OF_FILE
            and (e.code in superseded or table.sections.get(e.code) is not e)]


def _decode(ctx: ReadContext, base_dir: Path | None, texture_dirs: Sequence[Path],
            policy: Confinement) -> Scene:
    table = read_table(ctx)
    sec = table.sections
    scene = Scene()
    editor = EditorData(model_flags=table.model_flags)
    scene.editor = editor
    scene.source = SourceInfo(format="mm3d", version=f"{table.major}.{table.minor}",
                              magic=table.magic, sections=section_infos(ctx, table),
                              declared_counts=declared_counts(ctx, table))
    v2, v20 = table.v2, table.v2 and not table.v21

    def at(code: int) -> Entry | None:
        entry = sec.get(code)
        if entry is not None:
            ctx.section = entry.name
        return entry

    if e := at(L.META):
        scene.metadata = read_meta(ctx, e)
    if e := at(L.VERTICES):
        scene.positions, editor.vertex_flags = read_vertices(ctx, e)
    if e := at(L.TRIANGLES):
        scene.triangles, editor.triangle_flags = read_triangles(ctx, e, scene.vertex_count)
    stored_groups = []
    if e := at(L.GROUPS):
        stored_groups = read_groups(ctx, e, scene.triangle_count)
        scene.groups = [g.group for g in stored_groups]
        editor.group_flags = np.array([g.flags for g in stored_groups], dtype=np.int64)
        _warn_shared_triangles(ctx, scene)
    if e := at(L.EXTERNAL_TEXTURES):
        scene.textures = _textures(ctx, read_texture_paths(ctx, e), base_dir, texture_dirs, policy,
                                   e.offset)
    if e := at(L.MATERIALS):
        scene.materials, editor.material_texture_indices = read_materials(
            ctx, e, len(scene.textures), additive_bit=table.v21)
    if stored_groups:
        ctx.section = L.section_name(L.GROUPS)
        resolve_group_materials(ctx, stored_groups, len(scene.materials))
    ctx.section = L.section_name(L.TEXTURE_COORDINATES)
    scene.uvs = read_texcoords(ctx, at(L.TEXTURE_COORDINATES), scene.triangle_count)
    if e := at(L.CANVAS_BACKGROUNDS):
        editor.canvas_backgrounds = read_canvas_backgrounds(ctx, e, fork=v2)
    if e := at(L.JOINTS):
        scene.joints, editor.joint_flags = read_joints(ctx, e, v2=v2, with_scale=v20)
    if e := at(L.POINTS):
        scene.points, editor.point_flags, editor.point_types, editor.point_joint_indices = \
            read_points(ctx, e, len(scene.joints), v2=v2, with_scale=v20)
    if v20:
        _refuse_prototype(ctx, editor, sec)
    if e := at(L.SCALE_FACTORS):
        apply_scale_factors(ctx, e, scene.joints, scene.points)
    if e := at(L.SMOOTHNESS_ANGLES):
        angles = read_smooth_angles(ctx, e, len(scene.groups))
        for group, angle in zip(scene.groups, angles, strict=True):
            group.smooth_angle = int(angle)
    _read_influences(ctx, scene, sec)
    if e := at(L.TEXTURE_PROJECTIONS):
        editor.projections = read_projections(ctx, e)
    editor.triangle_projections = empty_in_huge_pages(scene.triangle_count, np.int64)
    editor.triangle_projections.fill(-1)
    if e := at(L.PROJECTION_TRIANGLES):
        editor.triangle_projections = read_projection_triangles(
            ctx, e, len(editor.projections), scene.triangle_count)
    if v2:
        _read_2020_sections(ctx, scene, table)
    else:
        if e := at(L.SKELETAL_ANIMS):
            scene.skeletal_clips = read_skeletal(ctx, e, len(scene.joints))
        if e := at(L.FRAME_ANIMS):
            scene.frame_clips = read_frame_clips(ctx, e, scene.vertex_count, scene.points)
        if e := at(L.FRAME_ANIM_POINTS):
            read_frame_points(ctx, e, scene.frame_clips, len(scene.points))
    ctx.section = None
    editor.unknown_sections = raw_sections(ctx, table)
    _note_unknown(ctx, table)
    return scene


def _textures(ctx: ReadContext, paths: list[str], base_dir: Path | None,
              texture_dirs: Sequence[Path], policy: Confinement, offset: int) -> list[Texture]:
    textures = []
    looked_up: dict[str, TextureLookup] = {}  # old writers repeat paths
    for i, stored in enumerate(paths):
        if stored not in looked_up:
            try:
                looked_up[stored] = find_texture(stored, base_dir, policy, texture_dirs)
            except (OSError, ValueError):
                looked_up[stored] = TextureLookup(None)  # the file system cannot look it up
        lookup = looked_up[stored]
        if lookup.path is None:
            refused, message = texture_problem(lookup, f"texture {i}", stored, base_dir,
                                               texture_dirs)
            if refused:
                ctx.warn("texture-refused", message, offset)
            else:
                ctx.warn("texture-missing", message, offset)
        textures.append(Texture(path=stored, resolved=lookup.path))
    return textures


def _warn_shared_triangles(ctx: ReadContext, scene: Scene) -> None:
    if len(scene.groups) < 2:
        return
    # Groups hold ascending lists: lists whose spans do not overlap share nothing.
    spans = sorted((int(g.triangles[0]), int(g.triangles[-1]))
                   for g in scene.groups if g.triangles.size)
    if all(last < first for (_, last), (first, _) in zip(spans, spans[1:], strict=False)):
        return
    members = np.concatenate([g.triangles for g in scene.groups])
    if members.size and np.bincount(members).max() > 1:
        ctx.warn("triangle-in-several-groups", "some triangles belong to more than one "
                 "group; each group draws them", None)


#: Joint and point flag of the 2020-04 development builds: "scale bytes follow".
_PROTOTYPE_SCALE_FLAG = 0x0010


def _refuse_prototype(ctx: ReadContext, editor: EditorData, sec: dict[int, Entry]) -> None:
    for code, flags in ((L.JOINTS, editor.joint_flags), (L.POINTS, editor.point_flags)):
        if flags.size and bool((flags & _PROTOTYPE_SCALE_FLAG).any()):
            ctx.section = sec[code].name
            raise ctx.corrupt("flag 0x0010 is set: a development version of MM3D2020 2.0 "
                              "(2020-03/04) that no released program reads", sec[code].offset)


def _read_2020_sections(ctx: ReadContext, scene: Scene, table: Table) -> None:
    """Animations, colours and utilities of an MM3D2020 file (by its minor version)."""
    sec = table.sections

    def at(code: int) -> Entry | None:
        entry = sec.get(code)
        if entry is not None:
            ctx.section = entry.name
        return entry

    base = np.asarray(scene.positions, dtype=np.float64)
    if table.v21:
        for code in sorted(LEGACY_ANIMATION_CODES & set(sec)):
            ctx.section = sec[code].name
            ctx.warn("section-ignored", f"{sec[code].name} section in a 2.1 file; ignored, "
                     "as the program does (2.1 keeps animations in one section)",
                     sec[code].offset)
        if e := at(L.ANIMATIONS):
            scene.skeletal_clips, scene.frame_clips = read_animations_2021(
                ctx, e, base, len(scene.joints), scene.points)
        # One section holds every kind: the kinds are known only once read.
        scene.source.declared_counts["skeletal_clips"] = len(scene.skeletal_clips)
        scene.source.declared_counts["frame_clips"] = len(scene.frame_clips)
    else:
        if e := at(L.SKELETAL_ANIMS):
            scene.skeletal_clips = read_skeletal_2020(ctx, e, len(scene.joints))
        if e := at(L.FRAME_ANIMS):
            scene.frame_clips = read_frame_clips_2020(ctx, e, base, scene.points)
        if e := at(L.FRAME_ANIM_POINTS):
            read_frame_points_2020(ctx, e, scene.frame_clips, scene.points)
    if e := at(L.TRIANGLE_COLORS):
        scene.corner_colors = read_triangle_colors(ctx, e, scene.triangle_count)
    if e := at(L.OBJECT_COLORS):
        scene.editor.object_colors = read_object_colors(ctx, e)
    utilities = []
    if e := at(L.UTILITIES):
        utilities = read_utilities(ctx, e, len(scene.groups))
    if e := at(L.UV_ANIMATIONS):
        scene.uv_animations = read_uv_animations(ctx, e, utilities)


def _read_influences(ctx: ReadContext, scene: Scene, sec: dict[int, Entry]) -> None:
    vertex_count, point_count = scene.vertex_count, len(scene.points)
    joint_count = len(scene.joints)
    weighted = sec.get(L.WEIGHTED_INFLUENCES)
    if weighted is not None:
        # Weighted influences supersede the deprecated joint-vertex records entirely.
        ctx.section = weighted.name
        recs = read_records(ctx, weighted, L.INFLUENCE_DTYPE)
        scene.vertex_influences, scene.point_influences = from_weighted(
            ctx, recs, vertex_count, point_count, joint_count, weighted.offset)
        return
    scene.point_influences = Influences.empty(point_count)
    jv = sec.get(L.JOINT_VERTICES)
    if jv is not None:
        ctx.section = jv.name
        vertex, joint = read_joint_vertices(ctx, jv, vertex_count, joint_count)
        scene.vertex_influences = from_joint_vertices(ctx, vertex, joint, vertex_count,
                                                      joint_count, jv.offset)
    else:
        scene.vertex_influences = Influences.empty(vertex_count)


def _note_unknown(ctx: ReadContext, table: Table) -> None:
    for e in table.unknown:
        ctx.report.info("section-unknown", f"unknown section 0x{e.type_word:04X} kept as "
                        f"{e.end - e.offset if e.index < len(table.entries) - 1 else 0} "
                        "raw bytes", section=e.name, offset=e.offset)
