"""Images a scene carries as bytes (read from a .glb, a data URI, a .usdz) become files
beside the written .mm3d, since MM3D only refers to image files."""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass
from pathlib import Path

from ...images import ImageError, export_image_from_bytes
from ...naming import unique_file_names
from ...scene import MaterialShading, Scene, Texture
from .base import Ctx

_SECTION = "external textures"


@dataclass(frozen=True)
class CarriedImage:
    """One image file to write beside the model: its scene texture and file name."""

    texture: int
    file_name: str
    data: bytes


def carried_images(ctx: Ctx, scene: Scene, target: Path) -> list[CarriedImage]:
    """The image files to write beside ``target`` for textures that carry bytes and
    have no file on disk, used by a textured material. PNG and JPEG bytes are kept as
    they are, other formats become PNG; names are file-safe and unique, never the
    model's own name, another texture's file in the same folder, nor a file there
    that holds other content (images never replace the user's files)."""
    used = {m.texture for m in scene.materials
            if m.shading == MaterialShading.TEXTURED and m.texture is not None}
    folder = _real(target.parent)
    reserved = [target.name] + [
        Path(t.resolved).name for t in scene.textures
        if t.resolved is not None and _real(Path(t.resolved).parent) == folder]
    wanted: list[tuple[int, str, bytes]] = []
    for index, tex in enumerate(scene.textures):
        if index not in used or tex.data is None or _has_file(tex):
            continue
        try:
            image = export_image_from_bytes(tex.data, tex.path or f"texture {index}")
        except ImageError as exc:
            ctx.warn("texture-unreadable", f"texture {index} {tex.path!r}: its image "
                     f"cannot be decoded ({exc.reason}); only its path is stored", _SECTION)
            continue
        stem = Path(tex.path.replace("\\", "/")).stem or f"texture_{index}"
        wanted.append((index, stem + image.suffix, image.data))
    out = []
    for index, name, data in wanted:
        file_name = _free_name(target.parent, reserved, name, data)
        reserved.append(file_name)
        out.append(CarriedImage(index, file_name, data))
    return out


def _free_name(folder: Path, taken: list[str], wanted: str, data: bytes) -> str:
    """A safe name for ``wanted`` not in ``taken`` (case-insensitively) and not an
    existing file of other content (a file holding these very bytes may be replaced)."""
    skipped = list(taken)
    while True:
        name = unique_file_names(skipped + [wanted])[-1]
        existing = folder / name
        if not existing.exists() or _holds(existing, data):
            return name
        skipped.append(name)


def _holds(path: Path, data: bytes) -> bool:
    try:
        return path.is_file() and path.stat().st_size == len(data) and path.read_bytes() == data
    except OSError:
        return False


def with_image_paths(scene: Scene, images: list[CarriedImage]) -> Scene:
    """A shallow copy of ``scene`` whose carried textures name their new files the way
    the program stores paths (``.\\NAME``, relative to the model)."""
    if not images:
        return scene
    out = copy.copy(scene)
    out.textures = list(scene.textures)
    for img in images:
        out.textures[img.texture] = Texture(".\\" + img.file_name, None,
                                            scene.textures[img.texture].data)
    return out


def _has_file(tex: Texture) -> bool:
    return tex.resolved is not None and Path(tex.resolved).is_file()


def _real(folder: Path) -> str:
    return os.path.normcase(os.path.realpath(folder))
