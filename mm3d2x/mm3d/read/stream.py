"""Bounded little-endian reading over the bytes of an MM3D file.

Every read is checked against the end of the current section before anything is
allocated, so a damaged or hostile file fails with a :class:`TruncatedError` that names
the section and the offset instead of reading garbage or exhausting memory.
"""

from __future__ import annotations

import codecs
import struct
from dataclasses import dataclass, field

import numpy as np

from ...report import CorruptDataError, Report, TruncatedError

U8 = struct.Struct("<B")
U16 = struct.Struct("<H")
U32 = struct.Struct("<I")
I32 = struct.Struct("<i")
F32 = struct.Struct("<f")

#: Buffer sizes of the reference reader: ASCIIZ text fields and file paths.
TEXT_LIMIT = 1024
PATH_LIMIT = 4096


def _latin1_for_undefined(exc: UnicodeError) -> tuple[str, int]:
    # Windows-1252 leaves five bytes undefined; show them as their Latin-1 characters.
    if not isinstance(exc, UnicodeDecodeError):
        raise exc
    bad = exc.object[exc.start : exc.end]
    return bytes(bad).decode("latin-1"), exc.end


_FALLBACK_ERRORS = "mm3d2x-latin1"
codecs.register_error(_FALLBACK_ERRORS, _latin1_for_undefined)


@dataclass
class ReadContext:
    """The file being decoded, where diagnostics go, and the section being read.

    ``data`` is the file's bytes or a read-only buffer holding them (which has no
    ``find`` and slices to buffers: :meth:`find_nul` and :meth:`bytes_at` serve both).
    """

    data: bytes | memoryview
    file: str | None
    report: Report
    section: str | None = None
    _fallback_sections: set[str] = field(default_factory=set)

    def warn(self, code: str, message: str, offset: int | None = None) -> None:
        self.report.warn(code, message, section=self.section, offset=offset)

    def info(self, code: str, message: str, offset: int | None = None) -> None:
        self.report.info(code, message, section=self.section, offset=offset)

    def truncated(self, message: str, offset: int | None) -> TruncatedError:
        return TruncatedError(message, file=self.file, section=self.section, offset=offset)

    def corrupt(self, message: str, offset: int | None) -> CorruptDataError:
        return CorruptDataError(message, file=self.file, section=self.section, offset=offset)

    def bytes_at(self, start: int, stop: int) -> bytes:
        """The file's bytes ``[start, stop)``."""
        return bytes(self.data[start:stop])

    def find_nul(self, start: int, stop: int) -> int:
        """Offset of the first NUL in ``[start, stop)``, or -1."""
        if isinstance(self.data, bytes):
            return self.data.find(b"\0", start, stop)
        at = bytes(self.data[start:stop]).find(b"\0")
        return at if at < 0 else start + at

    def text(self, raw: bytes, offset: int) -> str:
        """Stored text as UTF-8, else Windows-1252 (warned once per section)."""
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError:
            key = self.section or ""
            if key not in self._fallback_sections:
                self._fallback_sections.add(key)
                self.warn("text-not-utf8", "text is not UTF-8; decoded as Windows-1252", offset)
            return raw.decode("cp1252", errors=_FALLBACK_ERRORS)

    def fixed_name(self, raw: bytes, offset: int, keep: int) -> str:
        """A fixed-size name field: the first ``keep`` bytes, cut at the first NUL.

        A UTF-8 character split by the field's size limit is dropped, not mis-decoded.
        """
        name = bytes(raw[:keep]).split(b"\0", 1)[0]
        try:
            name.decode("utf-8")
        except UnicodeDecodeError as exc:
            if exc.end == len(name) and exc.reason == "unexpected end of data":
                name = name[: exc.start]
        return self.text(name, offset)


class Span:
    """A read position inside ``[pos, end)`` of the file bytes."""

    __slots__ = ("ctx", "pos", "end")

    def __init__(self, ctx: ReadContext, pos: int, end: int) -> None:
        self.ctx = ctx
        self.pos = pos
        self.end = end

    @property
    def remaining(self) -> int:
        return self.end - self.pos

    def need(self, size: int, what: str) -> None:
        """Fail unless ``size`` more bytes are available."""
        if size > self.end - self.pos:
            raise self.ctx.truncated(
                f"{what} needs {size} bytes but only {self.end - self.pos} remain "
                f"before offset {self.end}",
                self.pos,
            )

    def unpack(self, fmt: struct.Struct, what: str) -> tuple:
        self.need(fmt.size, what)
        values = fmt.unpack_from(self.ctx.data, self.pos)
        self.pos += fmt.size
        return values

    def u8(self, what: str) -> int:
        return self.unpack(U8, what)[0]

    def u16(self, what: str) -> int:
        return self.unpack(U16, what)[0]

    def u32(self, what: str) -> int:
        return self.unpack(U32, what)[0]

    def i32(self, what: str) -> int:
        return self.unpack(I32, what)[0]

    def f32(self, what: str) -> float:
        return self.unpack(F32, what)[0]

    def skip_to(self, pos: int) -> None:
        self.pos = pos

    def array(self, dtype: np.dtype | str, count: int, what: str) -> np.ndarray:
        """``count`` packed records as a read-only view (size checked first)."""
        dt = np.dtype(dtype)
        self.need(count * dt.itemsize, f"{count} × {what}")
        out = np.frombuffer(self.ctx.data, dtype=dt, count=count, offset=self.pos)
        self.pos += count * dt.itemsize
        return out

    def asciiz(self, what: str, limit: int = TEXT_LIMIT) -> str:
        """A NUL-terminated string of at most ``limit - 1`` bytes."""
        start = self.pos
        stop = min(self.end, start + limit)
        nul = self.ctx.find_nul(start, stop)
        if nul < 0:
            if stop == self.end and self.end - start < limit:
                raise self.ctx.truncated(f"{what} has no terminating NUL before offset "
                                         f"{self.end}", start)
            raise self.ctx.corrupt(f"{what} is longer than {limit - 1} bytes "
                                   "(no NUL within the reader's buffer)", start)
        self.pos = nul + 1
        return self.ctx.text(self.ctx.bytes_at(start, nul), start)
