"""MM3D 1.7 writer: a scene as Maverick Model 3D 1.3.13+ lays it out (spec §11).

Sections come in the program's order, each only under the program's condition, with
its element sizes; the table lists them in data order and ends with the end-of-file
entry. The whole file is built in memory first, so a scene that cannot be stored
raises :class:`UnwritableSceneError` before anything is written.

Where the program writes values no reader uses, this writer writes: zeros after the
NUL of fixed names, the scene's point types (0 when unknown), and the recomputed
angle-limited corner normals. Background paths are written whole (the 1.3.13 writer
lost their last character). Stored texture indices of untextured materials are 0, as
1.3.13+ writes them; the model-flags header byte is 0.
"""

from __future__ import annotations

import os
from pathlib import Path

from ...anim.retime import classic_scene
from ...atomic import staged_output
from ...outputs import side_file_names
from ...report import OutputError, Report
from ...scene import Scene
from ...textures import resolve_texture
from .. import layout as L
from . import mesh, rig
from .base import Ctx, Section, UnwritableSceneError
from .images import carried_images, with_image_paths

__all__ = ["UnwritableSceneError", "encode_mm3d", "write_mm3d"]

_TABLE_LIMIT = 255
_OFFSET_LIMIT = 0xFFFFFFFF


def encode_mm3d(scene: Scene, report: Report | None = None, *,
                base_dir: Path | None = None, file: str | None = None) -> bytes:
    """The MM3D 1.7 bytes of ``scene``.

    ``base_dir`` is the folder the file will live in: a texture whose stored path does
    not lead from there to the file it was resolved to is stored relative to it
    instead. ``file`` only names the output in diagnostics. Raises
    :class:`UnwritableSceneError` (an :class:`~mm3d2x.report.MM3DError`) when the
    scene cannot be stored.
    """
    ctx = Ctx(report, file)
    # Per-key clips (MM3D2020), scale keys and the like become what 1.7 holds.
    scene = classic_scene(scene, report if report is not None else Report())
    paths = _texture_paths(ctx, scene, base_dir)
    table, stored_texture = mesh.texture_table(ctx, scene, paths)
    per_triangle_projection = mesh.triangle_projection_of(ctx, scene)
    vertex_infl = rig.influence_table(ctx, scene.vertex_influences, scene.vertex_count,
                                      "vertex", len(scene.joints), skinned=True)
    point_infl = rig.influence_table(ctx, scene.point_influences, len(scene.points),
                                     "point", len(scene.joints), skinned=False)
    if scene.editor.model_flags:
        ctx.info("model-flags-dropped", "the reserved model flags are written as 0, "
                 "as the program writes them", "header")
    sections: list[Section] = [
        *mesh.meta(ctx, scene),
        *mesh.vertices(ctx, scene),
        *mesh.triangles(ctx, scene),
        *mesh.triangle_normals(ctx, scene),
        *mesh.groups(ctx, scene),
        *mesh.materials(ctx, scene, stored_texture),
        *mesh.external_textures(ctx, table),
        *mesh.texture_coordinates(ctx, scene),
        *mesh.projection_triangles(ctx, scene, per_triangle_projection),
        *mesh.canvas_backgrounds(ctx, scene),
        *rig.joints(ctx, scene),
        *rig.joint_vertices(ctx, scene, vertex_infl),
        *rig.points(ctx, scene, point_infl),
        *mesh.smoothness_angles(ctx, scene),
        *rig.weighted_influences(ctx, scene, vertex_infl, point_infl),
        *mesh.texture_projections(ctx, scene),
        *rig.skeletal_animations(ctx, scene),
        *rig.frame_animations(ctx, scene),
        *rig.frame_animation_points(ctx, scene),
        *rig.unknown_sections(ctx, scene),
    ]
    return _assemble(ctx, sections)


def write_mm3d(scene: Scene, path: Path | str, report: Report | None = None) -> None:
    """Encode ``scene`` as MM3D 1.7 and write it to ``path`` atomically.

    Textures whose image the scene carries as bytes (and no file on disk) are written
    as image files beside the model and stored as ``.\\NAME``; the model and its images
    appear together, complete, or not at all.
    """
    target = Path(path)
    ctx = Ctx(report, str(target))
    images = carried_images(ctx, scene, target)
    data = encode_mm3d(with_image_paths(scene, images), report, base_dir=target.parent,
                       file=str(target))
    with staged_output(target, replaces=side_file_names(target)) as staging:
        try:
            staging.write_bytes(target.name, data)
            for image in images:
                staging.write_bytes(image.file_name, image.data)
        except OSError as exc:
            raise OutputError(f"cannot write output: {exc.strerror or exc}",
                              file=str(target)) from exc
    if images:
        ctx.info("images-written-beside", "images the source carried written beside the "
                 "model: " + ", ".join(i.file_name for i in images), "external textures")


def _assemble(ctx: Ctx, sections: list[Section]) -> bytes:
    """Header, table (data order, end-of-file entry last) and section data."""
    entries = len(sections) + 1
    if entries > _TABLE_LIMIT:
        raise ctx.fail("header", f"{entries} sections; the table holds at most {_TABLE_LIMIT}")
    offset = L.HEADER_SIZE + L.TABLE_ENTRY_SIZE * entries
    table = bytearray()
    for s in sections:
        if offset > _OFFSET_LIMIT:
            break
        table += s.type_word.to_bytes(2, "little") + offset.to_bytes(4, "little")
        offset += s.size
    if offset > _OFFSET_LIMIT:
        raise ctx.fail("header", f"the file would be {offset} bytes; offsets are 32-bit")
    table += L.END_OF_FILE.to_bytes(2, "little") + offset.to_bytes(4, "little")
    header = L.MAGIC + bytes([L.WRITE_VERSION[0], L.WRITE_VERSION[1], 0, entries])
    return b"".join([header, bytes(table), *(p for s in sections for p in s.parts)])


def _texture_paths(ctx: Ctx, scene: Scene, base_dir: Path | None) -> list[str]:
    """Stored path of every scene texture as it will be written (``\\`` separated).

    With a target folder, a texture resolved to a file that its stored path does not
    reach from that folder is re-stored relative to the folder (``.\\name``,
    ``..\\dir\\name``), as the program stores paths relative to the model.
    """
    out = []
    for i, tex in enumerate(scene.textures):
        stored = tex.path
        if base_dir is not None and tex.resolved is not None:
            target = Path(tex.resolved)
            found = resolve_texture(stored, base_dir)
            if found is None or not _same_file(found, target):
                rel = _relative(target, Path(base_dir))
                ctx.info("texture-path-rewritten", f"texture {i} {stored!r} stored as "
                         f"{rel!r} (relative to the output folder)", "external textures")
                stored = rel
        out.append(stored.replace("/", "\\"))
    return out


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _relative(target: Path, base_dir: Path) -> str:
    try:
        rel = os.path.relpath(Path(target).resolve(), Path(base_dir).resolve())
    except ValueError:  # another drive: keep the absolute path, as the program does
        return str(target)
    rel = rel.replace(os.sep, "/")
    return "./" + rel
