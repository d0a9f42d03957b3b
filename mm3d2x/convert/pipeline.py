"""The one conversion pipeline: bytes → reader → Scene → scene transforms → checks →
writer → file. Policy lives here and nowhere else: readers return what the file holds,
the transforms (:mod:`.transforms`) apply the scene options once, :func:`check_scene`
enforces the invariants writers rely on, and writers translate the scene they get."""

from __future__ import annotations

import importlib
import os
from pathlib import Path
from typing import Protocol

from ..anim import report_loop_mode
from ..options import Options, ReadOptions, WriteOptions
from ..report import MM3DError, Report, UsageError
from ..scene import Scene
from .checks import check_scene
from .transforms import apply_transforms

#: Extension → backend module (relative to the mm3d2x package).
BACKENDS: dict[str, str] = {
    ".mm3d": ".mm3d",
    ".glb": ".gltf",
    ".gltf": ".gltf",
    ".usd": ".usd",
    ".usda": ".usd",
    ".usdc": ".usd",
    ".usdz": ".usd",
}

Source = str | os.PathLike[str] | bytes


class Backend(Protocol):
    def read_scene(
        self, source: Path | bytes, *, options: ReadOptions, report: Report,
        base_dir: Path | None,
    ) -> Scene: ...

    def write_scene(self, scene: Scene, path: Path, *, options: WriteOptions,
                    report: Report) -> None: ...


def backend_for(path: str | os.PathLike[str], *, role: str = "input") -> Backend:
    """The backend module handling a file name's extension."""
    ext = Path(path).suffix.lower()
    module = BACKENDS.get(ext)
    if module is None:
        known = ", ".join(sorted(BACKENDS))
        raise UsageError(f"unsupported {role} extension {ext or '(none)'!r} (known: {known})",
                         file=str(path))
    return importlib.import_module(module, "mm3d2x")  # type: ignore[return-value]


def format_extension(format: str) -> str:
    """``"glb"`` or ``".glb"`` → ``".glb"``."""
    return (format if format.startswith(".") else "." + format).lower()


def read_scene(source: Source, *, options: ReadOptions, report: Report,
               format: str = ".mm3d", base_dir: str | os.PathLike[str] | None = None) -> Scene:
    """Read a file (or its bytes, in ``format``) into a scene, as the file holds it."""
    if isinstance(source, (bytes, bytearray, memoryview)):
        backend = backend_for("x" + format_extension(format))
        data: Path | bytes = bytes(source)
        base = Path(base_dir) if base_dir is not None else None
    else:
        path = Path(source)
        backend = backend_for(path)
        data = path
        base = Path(base_dir) if base_dir is not None else path.parent
    try:
        return backend.read_scene(data, options=options, report=report, base_dir=base)
    except MM3DError as exc:
        exc.with_file(report.file or "")
        raise


def prepare_scene(scene: Scene, options: Options, report: Report) -> Scene:
    """The scene a writer gets: transforms applied, invariants checked."""
    return check_scene(apply_transforms(scene, options.for_scene(), report), report)


def write_scene(scene: Scene, path: str | os.PathLike[str], *, options: Options,
                report: Report) -> None:
    """Transform, check and write ``scene``; the format follows the extension."""
    target = Path(path)
    backend = backend_for(target, role="output")
    prepared = prepare_scene(scene, options, report)
    report_loop_mode(prepared, report, legacy_loop=options.legacy_loop,
                     keeps_loop_bits=target.suffix.lower() == ".mm3d")
    backend.write_scene(prepared, target, options=options.for_writing(), report=report)
