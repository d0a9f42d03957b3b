"""Images a scene carries as bytes (read from a .glb, a data URI, a .usdz) become files
beside the written .mm3d, since MM3D only refers to image files."""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass
from pathlib import Path

from ...images import ImageError, export_image_from_bytes
from ...naming import unique_file_names
from ...outputs import texture_folder_name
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
    """The image files to write for textures that carry bytes and have no file on disk,
    used by a textured material: ``OUT_textures/NAME`` beside ``target``, a folder the
    output owns (see :mod:`mm3d2x.outputs`). PNG and JPEG bytes are kept as they are,
    other formats become PNG; names are file-safe and unique."""
    used = {m.texture for m in scene.materials
            if m.shading == MaterialShading.TEXTURED and m.texture is not None}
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
    folder = texture_folder_name(target)
    names = unique_file_names([name for _, name, _ in wanted])
    return [CarriedImage(index, f"{folder}/{name}", data)
            for (index, _, data), name in zip(wanted, names, strict=True)]


def with_image_paths(scene: Scene, images: list[CarriedImage]) -> Scene:
    """A shallow copy of ``scene`` whose carried textures name their new files the way
    the program stores paths (``.\\NAME``, relative to the model)."""
    if not images:
        return scene
    out = copy.copy(scene)
    out.textures = list(scene.textures)
    for img in images:
        out.textures[img.texture] = Texture(".\\" + img.file_name.replace("/", "\\"), None,
                                            scene.textures[img.texture].data)
    return out


def _has_file(tex: Texture) -> bool:
    return tex.resolved is not None and Path(tex.resolved).is_file()


def _real(folder: Path) -> str:
    return os.path.normcase(os.path.realpath(folder))
