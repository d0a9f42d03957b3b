"""The library entry points: read, write and convert, dispatching on file extensions.

Each backend package (``mm3d2x.mm3d``, ``mm3d2x.gltf``, ``mm3d2x.usd``) provides
``read_scene(source, *, options, report, base_dir)`` and
``write_scene(scene, path, *, options, report)``; this module only picks one.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
from pathlib import Path
from typing import Any, Protocol

from .detect import HEAD_SIZE, USD_FORMATS, sniff, sniff_file
from .options import Options
from .report import FormatError, InputError, MM3DError, Report, UsageError
from .scene import Scene

#: Extension → backend module (relative to this package).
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
        self, source: Path | bytes, *, options: Options, report: Report, base_dir: Path | None
    ) -> Scene: ...

    def write_scene(self, scene: Scene, path: Path, *, options: Options, report: Report) -> None: ...


def backend_for(path: str | os.PathLike[str], *, role: str = "input") -> Backend:
    """The backend module handling a file name's extension."""
    ext = Path(path).suffix.lower()
    module = BACKENDS.get(ext)
    if module is None:
        known = ", ".join(sorted(BACKENDS))
        raise UsageError(f"unsupported {role} extension {ext or '(none)'!r} (known: {known})",
                         file=str(path))
    return importlib.import_module(module, __package__)  # type: ignore[return-value]


def _options(options: Options | None, kwargs: dict[str, Any]) -> Options:
    if options is not None and kwargs:
        raise UsageError("pass either options= or keyword options, not both")
    if options is not None:
        options.validate()
        return options
    return Options.from_kwargs(**kwargs)


def read(
    source: Source,
    *,
    base_dir: str | os.PathLike[str] | None = None,
    format: str = ".mm3d",
    options: Options | None = None,
    **kwargs: Any,
) -> tuple[Scene, Report]:
    """Read a model into a :class:`~mm3d2x.scene.Scene`.

    ``source`` is a path, or the file's bytes (then ``format`` names the format by
    extension, MM3D by default, and ``base_dir`` is where textures are looked up).
    Returns the scene and the :class:`~mm3d2x.report.Report` of what was noticed.
    Raises :class:`~mm3d2x.report.MM3DError` on bad input.
    """
    opts = _options(options, kwargs)
    data: Path | bytes
    if isinstance(source, (bytes, bytearray, memoryview)):
        report = Report(file="<bytes>")
        raw = bytes(source)
        named = format if format.startswith(".") else "." + format
        backend, data = _backend_by_content(named, raw, raw[:HEAD_SIZE], report)
        base = Path(base_dir) if base_dir is not None else None
    else:
        path = Path(source)
        report = Report(file=str(path))
        backend, data = _backend_by_content(path.suffix.lower(), path, None, report)
        base = Path(base_dir) if base_dir is not None else path.parent
    try:
        scene = backend.read_scene(data, options=opts, report=report, base_dir=base)
    except MM3DError as exc:
        exc.with_file(report.file or "")
        raise
    return scene, report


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


def write(
    scene: Scene,
    path: str | os.PathLike[str],
    *,
    options: Options | None = None,
    **kwargs: Any,
) -> Report:
    """Write a scene; the format follows the extension of ``path``. The output appears
    completely or not at all."""
    opts = _options(options, kwargs)
    target = Path(path)
    report = Report(file=str(target))
    backend = backend_for(target, role="output")
    ignored = opts.not_applicable(BACKENDS[target.suffix.lower()].lstrip("."))
    if ignored:
        verb = "does" if len(ignored) == 1 else "do"
        report.warn("option-not-applicable", f"{', '.join(ignored)} {verb} not apply to "
                    f"{target.suffix.lower()} outputs; ignored")
    if opts.clips is not None:
        try:
            scene.select_clips(opts.clips)
        except KeyError as exc:
            raise UsageError(str(exc.args[0])) from exc
    from .anim import report_loop_mode

    report_loop_mode(scene, report, legacy_loop=opts.legacy_loop,
                     keeps_loop_bits=Path(target).suffix.lower() == ".mm3d")
    scene, opts = _orient_and_measure(scene, opts, BACKENDS[target.suffix.lower()], report)
    if not opts.split_clips:
        backend.write_scene(scene, target, options=opts, report=report)
        return report
    from .split import write_with_clip_files

    chosen = {id(c) for _, c in scene.select_clips(opts.clips)}
    selected = dataclasses.replace(
        scene, skeletal_clips=[c for c in scene.skeletal_clips if id(c) in chosen],
        frame_clips=[c for c in scene.frame_clips if id(c) in chosen])
    every = dataclasses.replace(opts, clips=None)
    write_with_clip_files(selected, target, lambda part, path: backend.write_scene(
        part, path, options=every, report=report))
    return report


def _orient_and_measure(scene: Scene, opts: Options, backend: str,
                        report: Report) -> tuple[Scene, Options]:
    """The scene stood up (--up-axis) and the options with the units resolved: glTF
    outputs scale to metres, USD outputs keep the numbers and declare metersPerUnit,
    MM3D outputs (no unit) keep the numbers."""
    from .orientation import stand_up

    scene = stand_up(scene, opts.up_axis, report)
    meters = opts.unit_meters(scene.meters_per_unit)
    if backend == ".gltf" and meters != 1.0:
        opts = dataclasses.replace(opts, scale=opts.scale * meters)
    elif backend == ".usd":
        opts = dataclasses.replace(opts, meters_per_unit=meters)
    return scene, opts


def convert(
    src: str | os.PathLike[str],
    dst: str | os.PathLike[str],
    *,
    options: Options | None = None,
    **kwargs: Any,
) -> Report:
    """Convert ``src`` to ``dst`` (formats by extension) with the CLI's options in snake
    case, e.g. ``convert("a.mm3d", "a.glb", scale=0.01, clips=["walk"])``."""
    opts = _options(options, kwargs)
    backend_for(dst, role="output")  # fail on a bad output name before reading
    scene, report = read(src, options=opts)
    out = write(scene, dst, options=opts)
    report.extend(out)
    return report
