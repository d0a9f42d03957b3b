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
    intermediate files that are never moved into place (a usdz's unpacked layer).

    The folder is made on first use. With ``main_beside`` the output itself is
    staged as a temporary file beside it instead (an output of one file then needs
    no folder: making and removing one costs milliseconds on some file systems)."""

    def __init__(self, final_dir: Path, target_name: str, *, main_beside: bool = False) -> None:
        self.final_dir = final_dir
        self.target_name = target_name
        self.main_beside = main_beside
        #: The output's temporary file beside it (``main_beside``), once asked for.
        self.main_file: Path | None = None
        self._folder: Path | None = None

    @property
    def folder(self) -> Path:
        if self._folder is None:
            try:
                self._folder = Path(tempfile.mkdtemp(prefix=_stage_prefix(self.target_name),
                                                     suffix=".tmp", dir=self.final_dir))
            except OSError as exc:
                raise OutputError(f"cannot write to {self.final_dir}: {exc.strerror}",
                                  file=str(self.final_dir / self.target_name)) from exc
        return self._folder

    @property
    def has_folder(self) -> bool:
        return self._folder is not None

    @property
    def scratch(self) -> Path:
        path = self.folder / SCRATCH
        path.mkdir(exist_ok=True)
        return path

    def file(self, relative: str | os.PathLike[str]) -> Path:
        rel = Path(relative)
        if rel.is_absolute() or ".." in rel.parts:
            raise ValueError(f"staged file must be relative: {relative}")
        if self.main_beside and rel == Path(self.target_name):
            if self.main_file is None:
                self.main_file = _new_file_beside(self.final_dir, self.target_name)
            return self.main_file
        path = self.folder / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    def write_bytes(self, relative: str | os.PathLike[str], data: bytes) -> Path:
        path = self.file(relative)
        path.write_bytes(data)
        return path


def _stage_prefix(name: str) -> str:
    return f".{name}.{os.getpid()}."


def _new_file_beside(folder: Path, name: str) -> Path:
    """A new empty file ``.NAME.PID.RANDOM.tmp`` in ``folder``, created as ``open``
    creates files (permissions from the umask)."""
    for _ in range(100):
        path = folder / f"{_stage_prefix(name)}{os.urandom(6).hex()}.tmp"
        try:
            os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        except FileExistsError:
            continue
        except OSError as exc:
            raise OutputError(f"cannot write to {folder}: {exc.strerror}",
                              file=str(folder / name)) from exc
        return path
    raise OutputError(f"cannot write to {folder}: no free temporary name",
                      file=str(folder / name))


@contextmanager
def staged_output(target: Path, *, replaces: Sequence[str] = (),
                  main_beside: bool = False) -> Iterator[Staging]:
    """Stage the files of one output; commit them together on success.

    ``replaces``: names (beside ``target``) of side files and folders the output owns.
    Whatever stands there is replaced as a whole by what was staged under that name, or
    removed if nothing was: an owned folder then holds exactly the files of this write.
    Entries are moved, never followed, so a symlink there is removed as a link and
    nothing outside the output's own names is touched.

    On any exception nothing appears beside ``target`` (files already moved during a
    failing commit are removed again, replaced side files restored) and the exception
    propagates.

    ``main_beside``: stage ``target`` itself as a temporary file beside it (see
    :class:`Staging`); for writers that open the file themselves, whatever its name.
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
    staging = Staging(final_dir, target.name, main_beside=main_beside)
    if not main_beside:
        staging.folder  # noqa: B018 - made now: fail before any work when it cannot be
    try:
        yield staging
        _commit(staging, target, replaces)
    finally:
        if staging.has_folder:
            shutil.rmtree(staging.folder, ignore_errors=True)
        if staging.main_file is not None:
            try:
                staging.main_file.unlink()
            except OSError:  # moved into place, or already gone
                pass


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
        if path.is_symlink():
            continue
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        elif path.is_file():  # an output staged beside itself
            try:
                path.unlink()
            except OSError:
                pass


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
    # Side files first, the output itself last: once it appears, all it refers to is there.
    entries: list[tuple[Path, Path]] = []
    if staging.has_folder:
        scratch = staging.folder / SCRATCH
        main = staging.folder / target.name
        files = sorted((p for p in staging.folder.rglob("*")
                        if p.is_file() and scratch not in p.parents),
                       key=lambda p: (p == main, str(p)))
        entries = [(p, staging.final_dir / p.relative_to(staging.folder)) for p in files]
    if staging.main_file is not None:
        entries.append((staging.main_file, staging.final_dir / target.name))
    total = sum(src.stat().st_size for src, _ in entries)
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
        for src, dst in entries:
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
