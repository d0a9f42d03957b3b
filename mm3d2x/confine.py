"""Where a reader may look: the confinement of every file an input makes us open.

A model names other files (textures, glTF buffers and images, USD layers). A hostile
model can name ``../../secret``, an absolute path, a symlink out of its folder, a
device or a FIFO. :class:`Confinement` decides which files may be opened: regular files
(symlinks followed) inside the *asset root* (the model's own folder by default) or a
texture folder, no larger than a size cap. Everything else is left unopened and the
caller reports why, naming the option that would allow it.

The check is made before the file system is touched for a path outside every root, so
the answer (and the warning) is the same whether such a file exists or not.
"""

from __future__ import annotations

import os
import re
import stat
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PureWindowsPath
from typing import TYPE_CHECKING

from .report import InputError, MM3DError

if TYPE_CHECKING:
    from .options import ReadOptions

#: Largest file a model may make us read (bytes); ``--max-file-size`` overrides it.
DEFAULT_MAX_FILE_SIZE = 1 << 30

_URL = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]+:")  # two+ letters: "C:" is a drive


class RefusedError(InputError):
    """A file a model names that the confinement does not let us open."""

    def __init__(self, message: str, *, path: str, reason: str) -> None:
        super().__init__(message)
        self.path = path
        #: ``outside`` (not under any root), ``url``, ``special`` (not a regular
        #: file), ``size`` (over the cap) or ``nowhere`` (bytes read without roots).
        self.refusal = reason


def is_url(stored: str) -> bool:
    """``stored`` names a URL (``http:``, ``file:``...) rather than a path."""
    return bool(_URL.match(stored)) and not PureWindowsPath(stored).drive


def _inside(path: Path, root: Path) -> bool:
    """``path`` is ``root`` or lies under it (by components, as pathlib compares)."""
    head = root.parts
    if not head:  # '.': what ``root in path.parents`` says for it
        return path == root or root in path.parents
    parts = path.parts
    return len(parts) >= len(head) and parts[:len(head)] == head


@dataclass(frozen=True)
class Confinement:
    """Which files a read may open.

    ``roots`` are resolved folders (the asset root first, then texture folders);
    ``allow_outside`` lifts the root rule (regular files and the size cap still hold).
    """

    roots: tuple[Path, ...] = ()
    allow_outside: bool = False
    max_file_size: int = DEFAULT_MAX_FILE_SIZE
    #: The asset root as given (for messages), or None when there is none.
    asset_root: Path | None = field(default=None, compare=False)
    #: The roots as spelled (absolute, symlinks kept): found files keep these names.
    spelled: tuple[Path, ...] = field(default=(), compare=False)

    @classmethod
    def build(
        cls,
        asset_root: str | os.PathLike[str] | None,
        texture_dirs: Iterable[str | os.PathLike[str]] = (),
        *,
        allow_outside: bool = False,
        max_file_size: int = DEFAULT_MAX_FILE_SIZE,
    ) -> Confinement:
        """The policy for a model: ``asset_root`` (usually the model's folder; None for
        bytes read without a folder) plus ``texture_dirs``."""
        roots: list[Path] = []
        spelled: list[Path] = []
        for folder in ([asset_root] if asset_root is not None else []) + list(texture_dirs):
            real = Path(os.path.realpath(folder))
            if real not in roots:
                roots.append(real)
                spelled.append(Path(os.path.normpath(os.path.abspath(folder))))
        return cls(tuple(roots), allow_outside, int(max_file_size),
                   Path(asset_root) if asset_root is not None else None, tuple(spelled))

    @classmethod
    def unconfined(cls) -> Confinement:
        """Trusted use: any regular file under the size cap."""
        return cls((), True)

    # -- decisions ------------------------------------------------------------------
    def _root_of(self, real: Path) -> Path | None:
        for root in self.roots:
            if _inside(real, root):
                return root
        return None

    def admits(self, path: str | os.PathLike[str]) -> bool:
        """``path`` (after following symlinks) lies where this policy lets us look."""
        if self.allow_outside:
            return True
        return self._root_of(Path(os.path.realpath(path))) is not None

    def refusal(self, path: str | os.PathLike[str], stored: str | None = None) -> RefusedError | None:
        """Why ``path`` may not be opened, or None when it may (a missing file may)."""
        shown = stored if stored is not None else str(path)
        real = Path(os.path.realpath(path))
        if not self.allow_outside and self._root_of(real) is None:
            return self._outside(shown)
        return self._file_refusal(real, shown)[1]

    def _file_refusal(self, real: Path, shown: str) -> tuple[bool, RefusedError | None]:
        """Whether the resolved path ``real`` exists, and why it may not be opened
        (not a regular file, too large), or None when it may."""
        try:
            st = os.stat(real)
        except OSError:
            return False, None  # missing: the caller reports it as not found
        if not stat.S_ISREG(st.st_mode):
            return True, RefusedError(f"{shown!r} is not a regular file; not opened",
                                      path=shown, reason="special")
        if st.st_size > self.max_file_size:
            return True, RefusedError(
                f"{shown!r} is {st.st_size} bytes, over the {self.max_file_size}-byte limit; "
                "not opened (--max-file-size raises it)", path=shown, reason="size")
        return True, None

    def _outside(self, shown: str) -> RefusedError:
        if not self.roots:
            return RefusedError(
                f"{shown!r} not opened: the model was read from bytes without a folder "
                "(give base_dir / --asset-root, or --texture-dir)", path=shown, reason="nowhere")
        root = self.asset_root if self.asset_root is not None else self.roots[0]
        return RefusedError(
            f"{shown!r} is outside the asset root {str(root)!r}; not opened "
            "(--asset-root DIR or --texture-dir DIR allows its folder, --allow-outside any)",
            path=shown, reason="outside")

    def url_refusal(self, stored: str) -> RefusedError:
        return RefusedError(f"{stored!r} is a URL; URLs are never opened", path=stored,
                            reason="url")

    # -- lookup and reading ---------------------------------------------------------
    def locate(self, base: Path | None, parts: Sequence[str]) -> tuple[Path | None, RefusedError | None]:
        """The file ``parts`` (components, ``..`` allowed) names under ``base``, matched
        case-insensitively, if this policy admits it; else None and the refusal (None
        when it simply does not exist)."""
        if base is None:
            return None, self._outside("/".join(parts)) if not self.allow_outside else None
        target = Path(os.path.normpath(Path(os.path.abspath(base)).joinpath(*parts)))
        return self._locate_absolute(target, "/".join(parts))

    def locate_absolute(self, stored: str) -> tuple[Path | None, RefusedError | None]:
        """Like :meth:`locate` for an absolute stored path."""
        target = Path(os.path.normpath(stored.replace("\\", "/")))
        return self._locate_absolute(target, stored)

    def _locate_absolute(self, target: Path, shown: str) -> tuple[Path | None, RefusedError | None]:
        root = next((r for r in self.spelled + self.roots if _inside(target, r)), None)
        if root is None or not self.admits(root):
            if not self.allow_outside:
                return None, self._outside(shown)
            root = Path(target.anchor)
        current = root
        real: Path | None = None
        for part in target.relative_to(root).parts:
            found = case_insensitive_child(current, part)
            if found is None:
                return None, None
            current = found
            if not self.allow_outside:
                real = Path(os.path.realpath(current))
                if self._root_of(real) is None:  # a symlink leading out of the roots
                    return None, self._outside(shown)
        if real is None:
            problem = self.refusal(current, shown)
            if problem is not None:
                return None, problem
            return (current, None) if current.is_file() else (None, None)
        # The last component resolved inside the roots just now: what remains of
        # refusal() is the file test, on that same resolved path (one stat, not three).
        exists, problem = self._file_refusal(real, shown)
        if problem is not None:
            return None, problem
        return (current, None) if exists else (None, None)

    def read_bytes(self, path: str | os.PathLike[str], stored: str | None = None) -> bytes:
        """The bytes of ``path`` if this policy admits it; raises :class:`RefusedError`
        (not admitted, not a regular file, too large) or :class:`InputError`."""
        problem = self.refusal(path, stored)
        if problem is not None:
            raise problem
        return read_regular_file(path, self.max_file_size)


def read_regular_file(path: str | os.PathLike[str], max_size: int = DEFAULT_MAX_FILE_SIZE) -> bytes:
    """A regular file's bytes, at most ``max_size`` of them; a device, FIFO or socket is
    refused without blocking on it."""
    data = _read_regular(path, max_size, into_array=False)
    return data if isinstance(data, bytes) else bytes(data)


#: Byte ranges ``[start, end)`` a reader will not look at, given a buffer of the file's
#: size holding only its first ``head`` bytes (the rest zero).
Unread = Callable[[memoryview], Sequence[tuple[int, int]]]


def read_regular_buffer(path: str | os.PathLike[str],
                        max_size: int = DEFAULT_MAX_FILE_SIZE, *, head: int = 0,
                        unread: Unread | None = None) -> memoryview:
    """:func:`read_regular_file` into a read-only buffer numpy allocates, which puts a
    large file in huge pages: a quarter of what decoding a large model costs is otherwise
    the page faults of the ordinary pages the bytes land in.

    With ``unread``, the first ``head`` bytes are read, then everything but the ranges
    ``unread`` names, which stay zero (never copied, never touched). A file whose size
    changes meanwhile is read whole, as without ``unread``.
    """
    if unread is not None:
        data = _read_regular(path, max_size, into_array=True, head=head, unread=unread)
    else:
        data = _read_regular(path, max_size, into_array=True)
    return data if isinstance(data, memoryview) else memoryview(data)


def _read_regular(path: str | os.PathLike[str], max_size: int, *, into_array: bool,
                  head: int = 0, unread: Unread | None = None) -> bytes | memoryview:
    shown = str(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
                     | getattr(os, "O_NOCTTY", 0))
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", file=shown) from exc
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise RefusedError(f"{shown!r} is not a regular file; not opened", path=shown,
                               reason="special")
        if st.st_size > max_size:
            raise RefusedError(f"{shown!r} is {st.st_size} bytes, over the {max_size}-byte "
                               "limit; not opened (--max-file-size raises it)",
                               path=shown, reason="size")
        # The size fstat gives and one byte more (to see growth) in one read: chunks
        # joined at the end would copy every byte twice.
        size = min(st.st_size, max_size) + 1
        if unread is not None:
            sparse = _read_sparse(fd, size - 1, head, unread)
            if sparse is not None:
                return sparse
            os.lseek(fd, 0, os.SEEK_SET)
        first: bytes | memoryview = _read_first(fd, size) if into_array else os.read(fd, size)
        chunks, total = [first], len(first)
        while len(chunks[-1]):
            if total > max_size:  # grew while we read
                raise RefusedError(f"{shown!r} is over the {max_size}-byte limit; not read",
                                   path=shown, reason="size")
            chunks.append(os.read(fd, 1 << 20))
            total += len(chunks[-1])
        return first if len(chunks) <= 2 else b"".join(chunks)
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", file=shown) from exc
    finally:
        os.close(fd)


def _read_sparse(fd: int, size: int, head: int, unread: Unread) -> memoryview | None:
    """The file but the ``unread`` ranges, or None when its size is not ``size``."""
    from .arrays import TEMPORARY_HUGE_PAGES_FROM, empty_in_huge_pages

    # Zero pages fresh from the system: the ones never written are never touched. The
    # buffer lives as long as one decode.
    buffer = empty_in_huge_pages(size, "u1", zeroed=True, from_bytes=TEMPORARY_HUGE_PAGES_FROM)
    view = buffer.data
    start = min(head, size)
    if not _pread_exactly(fd, view, 0, start):
        return None
    holes = sorted((max(a, start), min(b, size)) for a, b in unread(view.toreadonly()))
    at = start
    for a, b in [*holes, (size, size)]:
        if a > at and not _pread_exactly(fd, view, at, a):
            return None
        at = max(at, b)
    if os.pread(fd, 1, size):
        return None  # grew while we read
    buffer.flags.writeable = False
    return buffer.data


def _pread_exactly(fd: int, view: memoryview, start: int, end: int) -> bool:
    """Fill ``view[start:end]`` from the same offsets of ``fd``; False at an early end."""
    while start < end:
        n = os.preadv(fd, [view[start:end]], start)
        if n == 0:
            return False
        start += n
    return True


def _read_first(fd: int, size: int) -> memoryview:
    """Up to ``size`` bytes of ``fd`` (fewer only at its end) as a read-only view."""
    # Only numpy decoders ask for a buffer, which lives as long as one decode.
    from .arrays import TEMPORARY_HUGE_PAGES_FROM, empty_in_huge_pages

    buffer = empty_in_huge_pages(size, "u1", from_bytes=TEMPORARY_HUGE_PAGES_FROM)
    got = 0
    while got < size:
        n = os.readv(fd, [buffer[got:].data])
        if n == 0:
            break
        got += n
    buffer = buffer[:got]
    buffer.flags.writeable = False
    return buffer.data


def case_insensitive_child(folder: Path, name: str) -> Path | None:
    """``folder / name``, or the entry of ``folder`` whose name matches ``name`` ignoring
    case (the first in sorted order); None when there is none."""
    exact = folder / name
    if os.path.lexists(exact):
        return exact
    try:
        entries = os.listdir(folder)
    except OSError:
        return None
    lowered = name.casefold()
    matches = sorted(e for e in entries if e.casefold() == lowered)
    return folder / matches[0] if matches else None


def read_input_file(path: Path, max_size: int = DEFAULT_MAX_FILE_SIZE) -> bytes:
    """The bytes of the model file the user named (regular files only, size-capped)."""
    try:
        return read_regular_file(path, max_size)
    except MM3DError as exc:
        raise InputError(exc.reason, file=str(path)) from None


def read_input_buffer(path: Path, max_size: int = DEFAULT_MAX_FILE_SIZE, *, head: int = 0,
                      unread: Unread | None = None) -> memoryview:
    """:func:`read_input_file` as a read-only buffer (see :func:`read_regular_buffer`)."""
    try:
        return read_regular_buffer(path, max_size, head=head, unread=unread)
    except MM3DError as exc:
        raise InputError(exc.reason, file=str(path)) from None


def policy_for(base_dir: Path | None, options: ReadOptions) -> Confinement:
    """The confinement of a read: ``options.asset_root`` (default ``base_dir``, the
    model's folder), ``options.texture_dir``, ``--allow-outside`` and the size cap."""
    root = options.asset_root if options.asset_root is not None else base_dir
    return Confinement.build(root, options.texture_dir, allow_outside=options.allow_outside,
                             max_file_size=options.max_file_size)
