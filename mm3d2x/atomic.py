"""All-or-nothing output: files are written into a staging folder beside the target
and moved into place only when every one of them is complete."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path

from .report import OutputError

_written: ContextVar[list[Path] | None] = ContextVar("mm3d2x_written", default=None)


@contextmanager
def recording_writes() -> Iterator[list[Path]]:
    """Collect, in order, every file that outputs committed inside the block (side
    files included), so callers can report what was written."""
    files: list[Path] = []
    token = _written.set(files)
    try:
        yield files
    finally:
        _written.reset(token)


class Staging:
    """A temporary folder beside the output; ``file(name)`` gives where to write
    ``name`` (a path relative to the output's folder)."""

    def __init__(self, folder: Path, final_dir: Path) -> None:
        self.folder = folder
        self.final_dir = final_dir

    def file(self, relative: str | os.PathLike[str]) -> Path:
        rel = Path(relative)
        if rel.is_absolute() or ".." in rel.parts:
            raise ValueError(f"staged file must be relative: {relative}")
        path = self.folder / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    def write_bytes(self, relative: str | os.PathLike[str], data: bytes) -> Path:
        path = self.file(relative)
        path.write_bytes(data)
        return path


@contextmanager
def staged_output(target: Path) -> Iterator[Staging]:
    """Stage the files of one output; commit them together on success.

    On any exception nothing appears beside ``target`` (files already moved during a
    failing commit are removed again) and the exception propagates.
    """
    target = Path(target)
    final_dir = target.parent if str(target.parent) else Path(".")
    if not final_dir.is_dir():
        raise OutputError(f"output folder does not exist: {final_dir}", file=str(target))
    try:
        folder = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=final_dir))
    except OSError as exc:
        raise OutputError(f"cannot write to {final_dir}: {exc.strerror}", file=str(target)) from exc
    staging = Staging(folder, final_dir)
    try:
        yield staging
        _commit(staging, target)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _commit(staging: Staging, target: Path) -> None:
    files = sorted(p for p in staging.folder.rglob("*") if p.is_file())
    moved: list[Path] = []
    try:
        for src in files:
            dst = staging.final_dir / src.relative_to(staging.folder)
            dst.parent.mkdir(parents=True, exist_ok=True)
            os.replace(src, dst)
            moved.append(dst)
        written = _written.get()
        if written is not None:
            written.extend(moved)
    except OSError as exc:
        for dst in moved:
            try:
                dst.unlink()
            except OSError:
                pass
        raise OutputError(f"cannot write output: {exc.strerror or exc}", file=str(target)) from exc
