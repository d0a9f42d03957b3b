"""Building blocks of the MM3D writer: the error it raises, string fields, flag
arrays, f32 conversion and the two section layouts (spec §1.3, §1.4)."""

from __future__ import annotations

import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from ...report import MM3DError, Report
from .. import layout as L

#: Longest ASCIIZ text (without its NUL) the reference reader takes in one piece.
ASCIIZ_LIMIT = 1023
#: Longest path (without its NUL) the reference reader takes on Linux builds.
PATH_LIMIT = 4095
#: Bytes of the fixed name fields (joints, points, projections); one is the NUL.
FIXED_NAME = 40

_HEADER_A = struct.Struct("<HI")
_HEADER_B = struct.Struct("<HII")
_U32 = struct.Struct("<I")


class UnwritableSceneError(MM3DError):
    """The scene cannot be stored as MM3D (index out of range, unencodable name,
    count too large...). Raised before anything is written."""


@dataclass
class Section:
    """One section: table type word and the pieces stored at its offset, in order
    (kept apart so that large arrays are copied only once, into the file)."""

    type_word: int
    parts: list[bytes | memoryview]

    @property
    def size(self) -> int:
        return sum(p.nbytes if isinstance(p, memoryview) else len(p) for p in self.parts)

    @property
    def payload(self) -> bytes:
        return b"".join(self.parts)


@dataclass
class Ctx:
    """Where diagnostics go while one scene is encoded."""

    report: Report | None
    file: str | None = None

    def fail(self, section: str, message: str) -> UnwritableSceneError:
        return UnwritableSceneError(message, file=self.file, section=section)

    def warn(self, code: str, message: str, section: str) -> None:
        if self.report is not None:
            self.report.warn(code, message, section=section, file=self.file)

    def info(self, code: str, message: str, section: str) -> None:
        if self.report is not None:
            self.report.info(code, message, section=section, file=self.file)


def utf8(ctx: Ctx, text: str, what: str, section: str) -> bytes:
    """Text as UTF-8 bytes; NUL characters and unencodable text are errors."""
    if not isinstance(text, str):
        raise ctx.fail(section, f"{what} is not text: {text!r}")
    try:
        data = text.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise ctx.fail(section, f"{what} {text!r} cannot be encoded as UTF-8: "
                                f"{exc.reason}") from None
    if b"\0" in data:
        raise ctx.fail(section, f"{what} {text!r} contains a NUL character")
    return data


def _cut_utf8(data: bytes, limit: int) -> bytes:
    """At most ``limit`` bytes, cut back to a character boundary."""
    if len(data) <= limit:
        return data
    cut = limit
    while cut > 0 and (data[cut] & 0xC0) == 0x80:
        cut -= 1
    return data[:cut]


def asciiz(ctx: Ctx, text: str, what: str, section: str, *, limit: int = ASCIIZ_LIMIT,
           clip: bool = False) -> bytes:
    """A NUL-terminated field. Longer than ``limit`` bytes: clipped with a warning
    when ``clip`` (as the program does for meta data), otherwise an error (the
    reference reader would misread everything after it)."""
    data = utf8(ctx, text, what, section)
    if len(data) > limit:
        if not clip:
            raise ctx.fail(section, f"{what} is {len(data)} bytes long; at most {limit} "
                                    "can be read back")
        data = _cut_utf8(data, limit)
        ctx.warn("text-clipped", f"{what} clipped to {len(data)} bytes", section)
    return data + b"\0"


def fixed_names(ctx: Ctx, names: Iterable[str], what: str, section: str) -> np.ndarray:
    """40-byte name fields: UTF-8 cut to 39 bytes at a character boundary (with a
    warning), NUL padded."""
    out = []
    for i, name in enumerate(names):
        data = utf8(ctx, name, f"{what} {i} name", section)
        if len(data) > FIXED_NAME - 1:
            data = _cut_utf8(data, FIXED_NAME - 1)
            ctx.warn("name-clipped", f"{what} {i} name {name!r} clipped to "
                     f"{len(data)} bytes (the field holds 39)", section)
        out.append(data)
    return np.array(out, dtype=f"S{FIXED_NAME}") if out else np.zeros(0, f"S{FIXED_NAME}")


def flags(ctx: Ctx, values: np.ndarray, count: int, what: str, section: str) -> np.ndarray:
    """u16 editor flags: an empty array means all zero, otherwise one per object."""
    arr = np.asarray(values)
    if arr.size == 0:
        return np.zeros(count, np.uint16)
    if arr.shape != (count,):
        raise ctx.fail(section, f"{what} flags: {arr.shape[0] if arr.ndim else 0} values "
                                f"for {count} objects")
    if arr.min() < 0 or arr.max() > 0xFFFF:
        raise ctx.fail(section, f"{what} flags must fit in 16 bits")
    return arr.astype(np.uint16)


def f32(ctx: Ctx, values: np.ndarray, what: str, section: str) -> np.ndarray:
    """float32 rounding of the stored doubles; a finite value too large for f32 is
    written as ±inf with a warning."""
    arr = np.asarray(values, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        out = arr.astype(np.float32)
    overflow = np.isinf(out) & np.isfinite(arr)
    if overflow.any():
        ctx.warn("float-overflow", f"{int(overflow.sum())} {what} value(s) exceed the "
                 "float32 range; written as infinity", section)
    return out


def indices(ctx: Ctx, values: np.ndarray, bound: int, what: str, section: str,
            *, allow_none: bool = False) -> np.ndarray:
    """Integer indices checked against ``0 <= i < bound`` (``-1`` allowed when
    ``allow_none``)."""
    arr = np.asarray(values)
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        raise ctx.fail(section, f"{what} must be integers, not {arr.dtype}")
    arr = arr.astype(np.int64, copy=False)
    low = -1 if allow_none else 0
    bad = (arr < low) | (arr >= bound)
    if bad.any():
        first = tuple(int(i) for i in np.argwhere(bad)[0])
        where = first[0] if len(first) == 1 else first
        raise ctx.fail(section, f"{what} [{where}] = {int(arr[bad][0])} is out of range "
                                f"(valid: {low}..{bound - 1})")
    return arr


def byte_view(array: np.ndarray, dtype: str | np.dtype | None = None) -> memoryview:
    """The bytes of an array (converted to ``dtype`` first) without copying them."""
    flat = np.ascontiguousarray(array, dtype).reshape(-1)
    return memoryview(flat.view(np.uint8).data)


def type_a(code: int, elements: Sequence[bytes | tuple[bytes | memoryview, ...]]) -> Section:
    """Type A: flags, count, then every element preceded by its u32 size. An element
    may be given as a tuple of pieces."""
    parts: list[bytes | memoryview] = [_HEADER_A.pack(0, len(elements))]
    for el in elements:
        pieces = el if isinstance(el, tuple) else (el,)
        size = sum(p.nbytes if isinstance(p, memoryview) else len(p) for p in pieces)
        parts.append(_U32.pack(size))
        parts.extend(pieces)
    return Section(code, parts)


def type_b(code: int, records: np.ndarray) -> Section:
    """Type B: flags, count, element size, then the packed records."""
    size = L.ELEMENT_SIZES[code]
    assert records.dtype.itemsize == size
    head = _HEADER_B.pack(0, records.shape[0], size)
    return Section(code | L.UNIFORM_BIT, [head, byte_view(records)])


def u32(value: int) -> bytes:
    return _U32.pack(value)
