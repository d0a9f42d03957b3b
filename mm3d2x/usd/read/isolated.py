"""USD input read in a child process: parsing ``.usdc`` and UsdSkel's queries are
native code, and a damaged file can crash them. The child (one per process, reused by
every read, see :mod:`mm3d2x.isolation`) returns the scene and its report; a crash
there is a clean :class:`~mm3d2x.isolation.ChildFailedError` (exit 1) here."""

from __future__ import annotations

from pathlib import Path

from ...options import Options
from ...report import MM3DError, Report
from ...scene import Scene


def read_scene(source: Path | bytes, *, options: Options, report: Report,
               base_dir: Path | None = None) -> Scene:
    """Read a USD file (path, or its bytes) into a scene, in the shared child process
    unless ``options.isolate`` is off."""
    if not options.isolate:
        from .reader import read_scene as read_here

        return read_here(source, options=options, report=report, base_dir=base_dir)
    from ...isolation import ChildFailedError, run_isolated

    try:
        scene, child_report = run_isolated(read_in_child, source, options, base_dir, report.file)
    except ChildFailedError as exc:
        raise type(exc)(f"the USD reader failed on this file: {exc.reason}",
                        file=report.file) from None
    report.extend(child_report)
    return scene  # type: ignore[no-any-return]


def read_in_child(source: Path | bytes, options: Options, base_dir: Path | None,
                  file: str | None) -> tuple[Scene, Report]:
    """The child's side: read with the caller's limits in force."""
    from ... import limits
    from ...convert.pipeline import library_warnings
    from .reader import read_scene as read_here

    report = Report(file=file)
    try:
        with limits.applied(options.limits), library_warnings(report):
            scene = read_here(source, options=options, report=report, base_dir=base_dir)
    except MM3DError as exc:
        exc.with_file(file or "")
        raise
    return scene, report
