"""glTF 2.0 backend (.glb, .gltf + .bin + images): scene → glTF and glTF → scene."""

from __future__ import annotations

from pathlib import Path

from ..options import ReadOptions, WriteOptions
from ..report import Report
from ..scene import Scene


def read_scene(
    source: Path | bytes, *, options: ReadOptions, report: Report, base_dir: Path | None
) -> Scene:
    """Read a .glb/.gltf file (path) or GLB bytes into a scene; what MM3D cannot hold
    is listed in ``report``."""
    from .read.reader import read_gltf

    return read_gltf(source, options=options, report=report, base_dir=base_dir)


def write_scene(scene: Scene, path: Path, *, options: WriteOptions, report: Report) -> None:
    """Write a scene as .glb (everything embedded) or .gltf with its .bin and image
    files beside it; all files appear together or not at all."""
    from .write.writer import write_scene as _write

    _write(scene, Path(path), options=options, report=report)


__all__ = ["read_scene", "write_scene"]
