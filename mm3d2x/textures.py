"""Finding texture files the way users expect: stored paths use ``\\`` or ``/``, may
start with ``./`` or ``../``, and their case may not match the file on disk."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path, PureWindowsPath


def split_stored_path(stored: str) -> list[str]:
    """Path components of a stored texture path, separators normalised, ``.`` dropped."""
    text = stored.replace("\\", "/")
    return [part for part in text.split("/") if part not in ("", ".")]


def _case_insensitive_child(folder: Path, name: str) -> Path | None:
    exact = folder / name
    if exact.exists():
        return exact
    try:
        entries = os.listdir(folder)
    except OSError:
        return None
    lowered = name.casefold()
    matches = sorted(e for e in entries if e.casefold() == lowered)
    return folder / matches[0] if matches else None


def _walk(base: Path, parts: list[str]) -> Path | None:
    current = base
    for part in parts:
        if part == "..":
            current = current.parent
            continue
        found = _case_insensitive_child(current, part)
        if found is None:
            return None
        current = found
    return current if current.is_file() else None


def resolve_texture(
    stored: str, base_dir: Path | None, extra_dirs: Iterable[Path] = ()
) -> Path | None:
    """The file a stored texture path names, or ``None``.

    Looks relative to ``base_dir`` (the model's folder) with case-insensitive matching,
    then at absolute paths as stored, then for the file name alone in ``base_dir`` and
    in each of ``extra_dirs``.
    """
    if not stored:
        return None
    parts = split_stored_path(stored)
    if not parts:
        return None
    if base_dir is not None:
        found = _walk(Path(base_dir), parts)
        if found is not None:
            return found
    if stored.startswith(("/", "\\")) or PureWindowsPath(stored).drive:
        absolute = Path(stored.replace("\\", "/"))
        if absolute.is_file():
            return absolute
    name = parts[-1]
    for folder in ([Path(base_dir)] if base_dir is not None else []) + [Path(d) for d in extra_dirs]:
        found = _case_insensitive_child(folder, name)
        if found is not None and found.is_file():
            return found
    return None


def quoted(text: str) -> str:
    """``text`` in single quotes for a message: backslashes as they are (Windows paths
    read as stored), only unprintable characters escaped."""
    body = "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in text)
    return f"'{body}'"


def searched_places(stored: str, base_dir: Path | None, extra_dirs: Iterable[Path] = ()) -> str:
    """Where :func:`resolve_texture` looked for a stored path, for a warning."""
    parts = split_stored_path(stored)
    name = parts[-1] if parts else stored
    folders = ([Path(base_dir)] if base_dir is not None else []) + [Path(d) for d in extra_dirs]
    if not folders:
        return "no folder to look in"
    where = ", ".join(quoted(str(f)) for f in folders)
    relative = f"relative to {quoted(str(base_dir))}, then " if base_dir is not None else ""
    return f"looked {relative}for {quoted(name)} in {where}"


def missing_texture_message(what: str, stored: str, base_dir: Path | None,
                            extra_dirs: Iterable[Path] = ()) -> str:
    """``"<what> '<path>' not found (looked …)"`` for a texture no file was found for."""
    return f"{what} {quoted(stored)} not found ({searched_places(stored, base_dir, extra_dirs)})"
