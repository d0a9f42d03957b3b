"""The MM3D codec: bytes ⇄ scene graph (reads format 1.0–1.7, writes 1.7)."""

from __future__ import annotations

from pathlib import Path

from ..options import ReadOptions, WriteOptions
from ..report import Report
from ..scene import Scene


def read_scene(
    source: Path | bytes, *, options: ReadOptions, report: Report, base_dir: Path | None
) -> Scene:
    """Decode an MM3D file (path or bytes) into a scene; textures resolved from
    ``base_dir`` then ``options.texture_dir``."""
    from .read.reader import read_mm3d

    return read_mm3d(source, base_dir=base_dir, texture_dirs=options.texture_dir, report=report)


def write_scene(scene: Scene, path: Path, *, options: WriteOptions, report: Report) -> None:
    """Encode a scene as MM3D 1.7 and write it atomically."""
    from .write.writer import write_mm3d

    write_mm3d(scene, path, report=report)
