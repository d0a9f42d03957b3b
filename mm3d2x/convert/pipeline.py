"""The one conversion pipeline: bytes → reader → Scene → scene transforms → checks →
writer → file. Policy lives here and nowhere else: readers return what the file holds,
the transforms (:mod:`.transforms`) apply the scene options once, :func:`check_scene`
enforces the invariants writers rely on, and writers translate the scene they get."""

from __future__ import annotations

import dataclasses
import importlib
import os
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Protocol

from .. import limits
from ..anim import report_loop_mode
from ..detect import HEAD_SIZE, USD_FORMATS, sniff, sniff_file
from ..options import Options, ReadOptions, WriteOptions
from ..outputs import check_outputs, scene_inputs
from ..report import FormatError, InputError, MM3DError, Report, UsageError
from ..scene import Scene, scaled
from ..split import clip_paths, write_with_clip_files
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
    """Read a file (or its bytes, in ``format``) into a scene, as the file holds it. The
    backend follows the content (its first bytes) when it disagrees with the name."""
    data: Path | bytes
    if isinstance(source, (bytes, bytearray, memoryview)):
        raw = bytes(source)
        backend, data = _backend_by_content(format_extension(format), raw, raw[:HEAD_SIZE],
                                            report)
        base = Path(base_dir) if base_dir is not None else None
    else:
        path = Path(source)
        backend, data = _backend_by_content(path.suffix.lower(), path, None, report)
        base = Path(base_dir) if base_dir is not None else path.parent
    try:
        with limits.applied(options.limits), library_warnings(report):
            scene = backend.read_scene(data, options=options, report=report, base_dir=base)
            limits.check_scene(scene, options.limits)
        return scene
    except MM3DError as exc:
        exc.with_file(report.file or "")
        raise


@contextmanager
def library_warnings(report: Report) -> Iterator[None]:
    """Warnings the libraries raise (Pillow, numpy…) become report entries instead of
    text on stderr."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield
        finally:
            seen: set[str] = set()
            for w in caught:
                text = f"{w.category.__name__}: {w.message}"
                if text not in seen:
                    seen.add(text)
                    report.warn("library-warning", text)


def _backend_by_content(
    extension: str, data: Path | bytes, head: bytes | None, report: Report
) -> tuple[Backend, Path | bytes]:
    """The backend for what the file holds (its first bytes), whatever its name says;
    a disagreement with the extension is reported. USD content needs its own
    extension (the USD library picks its parser by it), so there it is an error."""
    content = sniff(head) if head is not None else sniff_file(Path(str(data)))
    if content is None or extension in content.extensions:
        return backend_for(data if isinstance(data, Path) else "x" + extension), data
    named = f"named {extension!r}" if extension else "without extension"
    if content in USD_FORMATS:
        raise FormatError(f"the file is {named} but holds {content.name} data; "
                          f"rename it to {content.extension} to read it", file=report.file,
                          section="header")
    report.warn("format-mismatch",
                f"the file is {named} but holds {content.name} data; read as {content.name}")
    if isinstance(data, Path):
        try:
            data = data.read_bytes()
        except OSError as exc:
            raise InputError(f"cannot read: {exc.strerror or exc}", file=str(data)) from exc
    return backend_for("x" + content.extension), data


def prepare_scene(scene: Scene, options: Options, report: Report) -> Scene:
    """The scene a writer gets: transforms applied, invariants checked."""
    return check_scene(apply_transforms(scene, options.for_scene(), report), report)


def write_scene(scene: Scene, path: str | os.PathLike[str], *, options: Options,
                report: Report, report_path: str | os.PathLike[str] | None = None) -> None:
    """Transform, check and write ``scene``; the format follows the extension. With
    ``split_clips`` each clip also gets a file of its own beside it, in the same
    all-or-nothing step. An output, side file or clip file that would replace a file
    the scene was read from, or ``report_path`` (where the caller writes the report)
    being one of those or one of the files written, is a usage error before anything is
    written; the limits hold while writing."""
    target = Path(path)
    backend = backend_for(target, role="output")
    inputs = scene_inputs(scene)
    report_file = Path(report_path) if report_path is not None else None
    check_outputs([target], inputs, report=report_file)
    declared = scene.meters_per_unit
    with limits.applied(options.limits), library_warnings(report):
        prepared = prepare_scene(scene, options, report)
        if options.split_clips:  # the clip files follow the clip selection
            check_outputs([target], inputs, report=report_file,
                          clip_files=clip_paths(target, prepared))
        limits.check_scene(prepared, options.limits, file=str(target))
        report_loop_mode(prepared, report, legacy_loop=options.legacy_loop,
                         keeps_loop_bits=target.suffix.lower() == ".mm3d")
        prepared, writing = in_output_units(prepared, options, declared, target)
        if not options.split_clips:
            backend.write_scene(prepared, target, options=writing, report=report)
            return
        write_with_clip_files(prepared, target, lambda part, file: backend.write_scene(
            part, file, options=writing, report=report))


def in_output_units(scene: Scene, options: Options, declared: float | None,
                    target: Path) -> tuple[Scene, WriteOptions]:
    """The scene and writer options for ``--units``: glTF outputs are scaled to metres,
    USD outputs keep the numbers and declare the metres per unit, MM3D outputs (which
    have no unit) keep the numbers. ``declared``: what the source declared."""
    meters = options.unit_meters(declared)
    writing = options.for_writing()
    suffix = target.suffix.lower()
    if BACKENDS.get(suffix) == ".gltf" and meters != 1.0:
        scene = scaled(scene, meters)
    if BACKENDS.get(suffix) == ".usd":
        writing = dataclasses.replace(writing, meters_per_unit=meters)
    return scene, writing
