"""Finding texture files the way users expect: stored paths use ``\\`` or ``/``, may
start with ``./`` or ``../``, and their case may not match the file on disk."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path, PureWindowsPath

from .confine import Confinement, RefusedError, case_insensitive_child, is_url


def split_stored_path(stored: str) -> list[str]:
    """Path components of a stored texture path, separators normalised, ``.`` dropped."""
    text = stored.replace("\\", "/")
    return [part for part in text.split("/") if part not in ("", ".")]


def _walk(base: Path, parts: list[str]) -> Path | None:
    current = base
    for part in parts:
        if part == "..":
            current = current.parent
            continue
        found = case_insensitive_child(current, part)
        if found is None:
            return None
        current = found
    return current if current.is_file() else None


def resolve_texture(
    stored: str, base_dir: Path | None, extra_dirs: Iterable[Path] = ()
) -> Path | None:
    """The file a stored texture path names from ``base_dir``, unconfined: for working
    out where a written model's paths lead, never for opening an input's files (that
    is :func:`find_texture`)."""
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
        found = case_insensitive_child(folder, name)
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


@dataclass(frozen=True)
class TextureLookup:
    """Where a stored texture path led: the file, or why it was not opened."""

    path: Path | None
    refused: RefusedError | None = None


def find_texture(stored: str, base_dir: Path | None, policy: Confinement,
                 extra_dirs: Iterable[Path] = ()) -> TextureLookup:
    """The file a stored texture path names, within what ``policy`` lets us open.

    Looks relative to ``base_dir`` (the model's folder) with case-insensitive matching,
    then at absolute paths as stored, then for the file name alone in ``base_dir`` and
    in each of ``extra_dirs``. A candidate the policy refuses is not opened; when no
    candidate is admitted the first refusal comes back for the caller to report.
    """
    if not stored:
        return TextureLookup(None)
    if is_url(stored):
        return TextureLookup(None, policy.url_refusal(stored))
    parts = split_stored_path(stored)
    if not parts:
        return TextureLookup(None)
    refused: RefusedError | None = None
    absolute = stored.startswith(("/", "\\")) or bool(PureWindowsPath(stored).drive)
    if absolute:
        if not PureWindowsPath(stored).drive:
            found, refused = policy.locate_absolute(stored)
            if found is not None:
                return TextureLookup(found)
    elif base_dir is not None or not policy.allow_outside:
        found, refused = policy.locate(base_dir, parts)
        if found is not None:
            return TextureLookup(found)
    name = parts[-1]
    if name != "..":
        for folder in ([Path(base_dir)] if base_dir is not None else []) + [Path(d) for d in extra_dirs]:
            found, problem = policy.locate(folder, [name])
            if found is not None:
                return TextureLookup(found)
            if refused is None and problem is not None and problem.refusal != "outside":
                refused = problem
    return TextureLookup(None, refused)


def texture_problem(lookup: TextureLookup, what: str, stored: str, base_dir: Path | None,
                    extra_dirs: Iterable[Path] = ()) -> tuple[bool, str]:
    """For a texture that was not opened: whether it was refused (``texture-refused``;
    else ``texture-missing``) and the message."""
    if lookup.refused is None or lookup.refused.refusal == "nowhere":
        return False, missing_texture_message(what, stored, base_dir, extra_dirs)
    return True, f"{what}: {lookup.refused.reason}"
