"""All-or-nothing output: files are written into a staging folder beside the target
and moved into place only when every one of them is complete."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path

from . import limits
from .report import OutputError

#: Sub-folder of a staging folder for work files that are not part of the output.
SCRATCH = ".scratch"
#: Sub-folder of a staging folder where the side files an output replaces wait until the
#: commit is done (restored if it fails, removed with the staging folder if it succeeds).
REPLACED = ".replaced"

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
    ``name`` (a path relative to the output's folder). ``scratch`` is a folder for
    intermediate files that are never moved into place (a usdz's unpacked layer)."""

    def __init__(self, folder: Path, final_dir: Path) -> None:
        self.folder = folder
        self.final_dir = final_dir

    @property
    def scratch(self) -> Path:
        path = self.folder / SCRATCH
        path.mkdir(exist_ok=True)
        return path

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
def staged_output(target: Path, *, replaces: Sequence[str] = ()) -> Iterator[Staging]:
    """Stage the files of one output; commit them together on success.

    ``replaces``: names (beside ``target``) of side files and folders the output owns.
    Whatever stands there is replaced as a whole by what was staged under that name, or
    removed if nothing was: an owned folder then holds exactly the files of this write.
    Entries are moved, never followed, so a symlink there is removed as a link and
    nothing outside the output's own names is touched.

    On any exception nothing appears beside ``target`` (files already moved during a
    failing commit are removed again, replaced side files restored) and the exception
    propagates.
    """
    target = Path(target)
    for name in replaces:
        if not name or name in {".", ".."} or "/" in name or os.sep in name or \
                (os.altsep is not None and os.altsep in name):
            raise ValueError(f"a replaced side file must be a plain name: {name!r}")
    final_dir = target.parent if str(target.parent) else Path(".")
    if not final_dir.is_dir():
        raise OutputError(f"output folder does not exist: {final_dir}", file=str(target))
    _remove_stale_staging(final_dir, target.name)
    try:
        folder = Path(tempfile.mkdtemp(prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp",
                                       dir=final_dir))
    except OSError as exc:
        raise OutputError(f"cannot write to {final_dir}: {exc.strerror}", file=str(target)) from exc
    staging = Staging(folder, final_dir)
    try:
        yield staging
        _commit(staging, target, replaces)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _remove_stale_staging(folder: Path, name: str) -> None:
    """Remove staging folders of ``name`` left by runs that were killed (their process
    is gone); folders of running processes are left alone."""
    prefix = f".{name}."
    try:
        entries = [e for e in os.listdir(folder) if e.startswith(prefix) and e.endswith(".tmp")]
    except OSError:
        return
    for entry in entries:
        pid_text = entry[len(prefix):].split(".", 1)[0]
        if not pid_text.isdigit() or _process_alive(int(pid_text)):
            continue
        path = folder / entry
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)


def _process_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, owned by someone else
        return True
    return True


def _commit(staging: Staging, target: Path, replaces: Sequence[str]) -> None:
    scratch = staging.folder / SCRATCH
    main = staging.folder / target.name
    # Side files first, the output itself last: once it appears, all it refers to is there.
    files = sorted((p for p in staging.folder.rglob("*")
                    if p.is_file() and scratch not in p.parents),
                   key=lambda p: (p == main, str(p)))
    total = sum(p.stat().st_size for p in files)
    limits.current().check("max_output_size", total, "the output's size in bytes",
                           file=str(target))
    moved: list[Path] = []
    created: list[Path] = []
    set_aside: list[tuple[Path, Path]] = []
    try:
        for name in replaces:
            old = staging.final_dir / name
            if os.path.lexists(old):
                aside = staging.folder / REPLACED / str(len(set_aside))
                aside.parent.mkdir(exist_ok=True)
                os.rename(old, aside)  # moves a symlink itself, never its target
                set_aside.append((old, aside))
        for src in files:
            dst = staging.final_dir / src.relative_to(staging.folder)
            missing = [d for d in [dst.parent, *dst.parent.parents] if not d.exists()]
            dst.parent.mkdir(parents=True, exist_ok=True)
            created += reversed(missing)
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
        for folder in reversed(created):
            try:
                folder.rmdir()
            except OSError:
                pass
        for old, aside in reversed(set_aside):
            try:
                os.rename(aside, old)
            except OSError:
                pass
        raise OutputError(f"cannot write output: {exc.strerror or exc}", file=str(target)) from exc
