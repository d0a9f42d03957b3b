"""The library entry points: read, write and convert, with the CLI's options as flat
keywords (or one :class:`~mm3d2x.options.Options`). They are thin over the conversion
layer (:mod:`mm3d2x.convert`), which picks the backend by file extension and applies
every conversion policy once."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from .convert import BACKENDS, backend_for, pipeline, report_ineffective_options
from .convert.pipeline import Source, format_extension
from .options import Options
from .report import InputError, OutputError, Report, UsageError
from .scene import Scene

__all__ = ["BACKENDS", "backend_for", "convert", "read", "write"]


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
    """Read a model into a :class:`~mm3d2x.scene.Scene`, as the file holds it.

    ``source`` is a path, or the file's bytes (then ``format`` names the format by
    extension, MM3D by default, and ``base_dir`` is where textures are looked up).
    Only read options (``texture_dir``, ``fps``) apply; others given here are named in
    a warning (they apply when writing). Returns the scene and the
    :class:`~mm3d2x.report.Report` of what was noticed. Raises
    :class:`~mm3d2x.report.MM3DError` on bad input.
    """
    opts = _options(options, kwargs)
    is_bytes = isinstance(source, (bytes, bytearray, memoryview))
    report = Report(file="<bytes>" if is_bytes else str(Path(source)))  # type: ignore[arg-type]
    ext = format_extension(format) if is_bytes else Path(source).suffix  # type: ignore[arg-type]
    report_ineffective_options(opts, report, inputs=[ext])
    scene = pipeline.read_scene(source, options=opts.for_reading(), report=report,
                                format=format, base_dir=base_dir)
    return scene, report


def write(
    scene: Scene,
    path: str | os.PathLike[str],
    *,
    options: Options | None = None,
    **kwargs: Any,
) -> Report:
    """Write a scene; the format follows the extension of ``path``. Scene options
    (``scale``, ``clips``) are applied to a copy first; the output appears completely
    or not at all. An option with no effect on this output is named in a warning."""
    opts = _options(options, kwargs)
    target = Path(path)
    backend_for(target, role="output")
    report = Report(file=str(target))
    report_ineffective_options(opts, report, outputs=[target])
    pipeline.write_scene(scene, target, options=opts, report=report)
    return report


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
    report = Report(file=str(Path(src)))
    convert_into(src, dst, options=opts, report=report)
    return report


def convert_into(src: str | os.PathLike[str], dst: str | os.PathLike[str], *,
                 options: Options, report: Report,
                 report_path: str | os.PathLike[str] | None = None) -> None:
    """:func:`convert`, filling ``report`` as it goes (so that what was noticed before
    an error is still there when it is raised). ``report_path``, where the caller will
    write the report, must not be a file the input references (a usage error)."""
    report_ineffective_options(options, report, inputs=[Path(src)], outputs=[Path(dst)])
    try:
        scene = pipeline.read_scene(src, options=options.for_reading(), report=report)
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", file=str(src)) from exc
    out = Report(file=str(Path(dst)))
    try:
        pipeline.write_scene(scene, dst, options=options, report=out, report_path=report_path)
    except OSError as exc:
        raise OutputError(f"cannot write: {exc.strerror or exc}", file=str(dst)) from exc
    finally:
        report.extend(out)
