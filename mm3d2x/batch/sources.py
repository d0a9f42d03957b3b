"""Which files a batch converts, and where each one's outputs go.

Sources are files, folders (searched recursively for every extension a reader knows,
case-insensitively) or glob patterns. Each input gets a *relative name* that mirrors
its place under the folder (or the glob's fixed prefix) it was found in; outputs are
that name with the output format's extension, under the output folder.
"""

from __future__ import annotations

import glob
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from ..api import BACKENDS
from ..report import UsageError

#: Extensions a batch picks up from folders and globs.
INPUT_EXTENSIONS = frozenset(BACKENDS)


@dataclass(frozen=True)
class Job:
    """One input and the outputs it is converted to."""

    #: The input file as found (not resolved, so messages show what the user gave).
    source: Path
    #: Mirrored name of the input under the output folder, ``/``-separated.
    name: str
    #: Output file per format, relative to the output folder (``sub/a.glb``).
    outputs: dict[str, str] = field(default_factory=dict)
    #: The input's path with every symbolic link resolved (None: not known yet).
    resolved: Path | None = None


def _is_input(path: Path) -> bool:
    return path.suffix.lower() in INPUT_EXTENSIONS


def _inside(path: Path, folder: Path | None) -> bool:
    """Whether ``path`` is ``folder`` or under it (both resolved)."""
    if folder is None:
        return False
    text, base = str(path), str(folder)
    return text == base or text.startswith(base if base.endswith(os.sep) else base + os.sep)


def _real_entry(folder: Path, real_folder: Path, name: str) -> Path:
    """The resolved path of ``folder / name`` given ``folder``'s own resolved path
    (one ``lstat`` for an entry that is no symbolic link, instead of one per part)."""
    path = folder / name
    return path.resolve() if os.path.islink(path) else real_folder / name


def _walk_folder(root: Path, skip: Path | None) -> Iterable[tuple[Path, Path]]:
    """Input files under ``root`` with their resolved paths, in a stable order;
    symlinked folders are followed once (a loop back to a folder already seen is
    skipped), ``skip`` is never entered."""
    seen: set[Path] = set()
    reals: dict[str, Path] = {}
    for folder, dirs, files in os.walk(root, followlinks=True):
        here = Path(folder)
        real = reals.pop(folder, None) or here.resolve()
        if real in seen or _inside(real, skip):
            dirs[:] = []
            continue
        seen.add(real)
        kept = []
        for d in sorted(dirs):
            real_d = _real_entry(here, real, d)
            if not _inside(real_d, skip):
                kept.append(d)
                reals[os.path.join(folder, d)] = real_d
        dirs[:] = kept
        for name in sorted(files):
            path = here / name
            if _is_input(path) and path.is_file():
                yield path, _real_entry(here, real, name)


def _glob_base(pattern: str) -> Path:
    """The folder part of a pattern before its first wildcard."""
    parts = Path(pattern).parts
    fixed: list[str] = []
    for part in parts[:-1]:
        if glob.has_magic(part):
            break
        fixed.append(part)
    return Path(*fixed) if fixed else Path(".")


def discover(sources: Sequence[str | os.PathLike[str]], *, out_dir: Path | None = None
             ) -> list[tuple[Path, str]]:
    """Every input named by ``sources`` as ``(path, relative name)``, without
    duplicates (the same file twice is converted once), skipping ``out_dir``.

    Raises :class:`~mm3d2x.report.UsageError` for a source that names nothing.
    """
    return [(path, name) for path, name, _real in _discover(sources, out_dir)]


def _discover(sources: Sequence[str | os.PathLike[str]], out_dir: Path | None
              ) -> list[tuple[Path, str, Path]]:
    """:func:`discover`, each input with its resolved path too."""
    skip = Path(out_dir).resolve() if out_dir is not None else None
    found: list[tuple[Path, str, Path]] = []
    seen: set[Path] = set()

    def add(path: Path, base: Path, real: Path | None = None) -> None:
        real = real if real is not None else path.resolve()
        if real in seen or _inside(real, skip):
            return
        seen.add(real)
        rel = os.path.relpath(path, base) if base != path else path.name
        found.append((path, PurePosixPath(Path(rel)).as_posix(), real))

    for source in sources:
        text = os.fspath(source)
        path = Path(text)
        if path.is_dir():
            for item, real in _walk_folder(path, skip):
                add(item, path, real)
        elif path.is_file():
            add(path, path)
        elif glob.has_magic(text):
            base = _glob_base(text)
            matches = sorted(Path(m) for m in glob.glob(text, recursive=True))
            inputs = [m for m in matches if m.is_file() and _is_input(m)]
            for match in inputs:
                add(match, base)
            if not matches:
                raise UsageError(f"no file matches {text!r}", file=text)
        else:
            raise UsageError("no such file or folder", file=text)
    return found


def output_name(name: str, fmt: str) -> str:
    """The output for an input's relative name in format ``fmt`` (``glb``, ``usdc``…)."""
    stem = PurePosixPath(name)
    return stem.with_suffix("." + fmt).as_posix()


def plan(sources: Sequence[str | os.PathLike[str]], out_dir: Path, formats: Sequence[str]
         ) -> list[Job]:
    """The jobs of a batch: inputs found, outputs mapped; a usage error before anything
    runs when two inputs map to one output or an output would be an input."""
    found = _discover(sources, out_dir)
    jobs: list[Job] = []
    owner: dict[str, Path] = {}
    inputs = {real for _, _, real in found}
    out_root = Path(out_dir).resolve()
    for path, name, real in found:
        outputs = {fmt: output_name(name, fmt) for fmt in formats}
        for rel in outputs.values():
            key = rel.casefold()  # one file on case-insensitive file systems
            if key in owner:
                raise UsageError(
                    f"two inputs map to one output {rel!r}: {owner[key]} and {path} "
                    "(rename one, or convert them into different folders)")
            owner[key] = path
            if (out_root / rel).resolve() in inputs:
                raise UsageError(f"output {rel!r} would replace an input", file=str(path))
        jobs.append(Job(path, name, outputs, real))
    return jobs
