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


def _is_input(path: Path) -> bool:
    return path.suffix.lower() in INPUT_EXTENSIONS


def _inside(path: Path, folder: Path | None) -> bool:
    return folder is not None and (path == folder or folder in path.parents)


def _walk_folder(root: Path, skip: Path | None) -> Iterable[Path]:
    """Input files under ``root``, in a stable order; symlinked folders are followed
    once (a loop back to a folder already seen is skipped), ``skip`` is never entered."""
    seen: set[Path] = set()
    for folder, dirs, files in os.walk(root, followlinks=True):
        real = Path(folder).resolve()
        if real in seen or _inside(real, skip):
            dirs[:] = []
            continue
        seen.add(real)
        dirs[:] = sorted(d for d in dirs if not _inside((Path(folder) / d).resolve(), skip))
        for name in sorted(files):
            path = Path(folder) / name
            if _is_input(path) and path.is_file():
                yield path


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
    skip = Path(out_dir).resolve() if out_dir is not None else None
    found: list[tuple[Path, str]] = []
    seen: set[Path] = set()

    def add(path: Path, base: Path) -> None:
        real = path.resolve()
        if real in seen or _inside(real, skip):
            return
        seen.add(real)
        rel = os.path.relpath(path, base) if base != path else path.name
        found.append((path, PurePosixPath(Path(rel)).as_posix()))

    for source in sources:
        text = os.fspath(source)
        path = Path(text)
        if path.is_dir():
            for item in _walk_folder(path, skip):
                add(item, path)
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
    found = discover(sources, out_dir=out_dir)
    jobs: list[Job] = []
    owner: dict[str, Path] = {}
    inputs = {p.resolve() for p, _ in found}
    out_root = Path(out_dir).resolve()
    for path, name in found:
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
        jobs.append(Job(path, name, outputs))
    return jobs
