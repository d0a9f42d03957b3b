"""Section bodies: fixed-size record arrays (numpy views over the file bytes) and a
walker over variable-size elements that enforces the element-size rules.

Layout follows the 0x8000 bit of the table entry, not the section code:

- Type B: ``u16 flags, u32 count, u32 element size``, elements back to back;
- Type A: ``u16 flags, u32 count``, each element preceded by its own ``u32 size``.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from .stream import ReadContext, Span
from .table import Entry


@dataclass
class Records:
    """Decoded fixed-size records: ``array[i]`` starts at ``offsets[i]`` in the file, or
    (``offsets`` None: evenly spaced) at ``start + stride * i``."""

    array: np.ndarray
    offsets: np.ndarray | None = None
    start: int = 0
    stride: int = 0

    def __len__(self) -> int:
        return int(self.array.shape[0])

    def offset_of(self, i: int) -> int:
        if self.offsets is None:
            return self.start + self.stride * int(i)
        return int(self.offsets[i])


def _strided(dtype: np.dtype, itemsize: int) -> np.dtype:
    """``dtype`` with its fields at the same offsets but a larger record stride."""
    names = list(dtype.names or ())
    return np.dtype({  # type: ignore[call-overload]
        "names": names,
        "formats": [dtype.fields[n][0] for n in names],  # type: ignore[index]
        "offsets": [dtype.fields[n][1] for n in names],  # type: ignore[index]
        "itemsize": itemsize,
    })


def read_records(ctx: ReadContext, entry: Entry, dtype: np.dtype, *,
                 by_version: bool = False) -> Records:
    """All records of a fixed-size section, vectorised.

    A declared element size larger than the record is a future extension (the extra
    bytes are skipped, with a warning); a smaller one cannot hold the record (error).
    ``by_version``: the record size is the one the file's version lays out, whatever
    the header declares (some MM3D2020 writers declared wrong sizes).
    """
    span = Span(ctx, entry.offset, entry.end)
    span.u16("section flags")
    count = span.u32("element count")
    expected = dtype.itemsize
    if entry.uniform:
        size_at = span.pos
        size = span.u32("element size")
        if count == 0:
            return Records(np.zeros(0, dtype))
        if by_version and size != expected:
            ctx.info("element-size-by-version", f"elements declare {size} bytes; this "
                     f"version lays out {expected}, which is what is read", size_at)
            size = expected
        if size < expected:
            raise ctx.corrupt(f"element size {size} is smaller than the {expected}-byte "
                              "record", size_at)
        span.need(count * size, f"{count} elements of {size} bytes")
        if size > expected:
            ctx.warn("element-size-larger", f"elements declare {size} bytes, {expected} "
                     "are known; the rest of each element is skipped", size_at)
        start = span.pos
        array = np.frombuffer(ctx.data, dtype=_strided(dtype, size), count=count, offset=start)
        return Records(array, start=start, stride=size)
    return _read_sized_records(ctx, span, count, dtype)


def _read_sized_records(ctx: ReadContext, span: Span, count: int, dtype: np.dtype) -> Records:
    """Fixed records laid out as Type A (a size before each): never written by the
    program, accepted because the layout follows the table bit."""
    expected = dtype.itemsize
    span.need(count * (4 + expected), f"{count} sized elements of at least {expected} bytes")
    start = span.pos
    stride = 4 + expected
    sizes = np.ndarray((count,), "<u4", ctx.data, start, (stride,))
    if count and bool((sizes == expected).all()):
        offsets = start + 4 + stride * np.arange(count, dtype=np.int64)
    else:
        # Irregular sizes: walk them (the count is already bounded by the bytes).
        offsets = np.empty(count, np.int64)
        for i in range(count):
            size_at = span.pos
            size = span.u32("element size")
            if size < expected:
                raise ctx.corrupt(f"element size {size} is smaller than the {expected}-byte "
                                  "record", size_at)
            span.need(size, "element")
            offsets[i] = span.pos
            span.pos += size
        if count:
            ctx.warn("element-size-larger", "elements declare more bytes than the record "
                     "holds; the extra bytes are skipped", start)
    raw = np.frombuffer(ctx.data, dtype=np.uint8)
    gathered = raw[offsets[:, None] + np.arange(expected)].reshape(-1)
    return Records(gathered.view(dtype), offsets)


class Elements:
    """Walk the variable-size elements of a section.

    Usage: ``for el in Elements(ctx, entry): ...read fields from el.span...; el.done()``
    — :meth:`Element.done` compares the bytes consumed with the declared size.
    """

    def __init__(self, ctx: ReadContext, entry: Entry, *, bound_count: bool = True) -> None:
        self.ctx = ctx
        self.entry = entry
        span = Span(ctx, entry.offset, entry.end)
        span.u16("section flags")
        count_at = span.pos
        self.count = span.u32("element count")
        self.uniform_size: int | None = span.u32("element size") if entry.uniform else None
        self.span = span
        self.oversized_warned = False
        if bound_count and self.count:
            # Every element needs at least its size word (Type A) or one byte (Type B).
            least = 4 if self.uniform_size is None else max(1, self.uniform_size)
            if self.count > span.remaining // least:
                raise ctx.truncated(f"count {self.count} cannot fit in the "
                                    f"{span.remaining} bytes of the section", count_at)

    def __iter__(self) -> Iterator[Element]:
        for index in range(self.count):
            yield self.next_element(index)

    @property
    def at_end(self) -> bool:
        return self.span.pos >= self.entry.end

    def next_element(self, index: int) -> Element:
        span = self.span
        size_at = span.pos
        declared = span.u32("element size") if self.uniform_size is None else self.uniform_size
        return Element(self, index, size_at, span.pos, declared)


class Element:
    """One element: ``span`` reads its fields; ``done`` resynchronises on its size."""

    def __init__(self, owner: Elements, index: int, size_at: int, start: int,
                 declared: int) -> None:
        self.owner = owner
        self.index = index
        self.size_at = size_at
        self.start = start
        self.declared = declared

    @property
    def span(self) -> Span:
        return self.owner.span

    def done(self, *, tolerated_excess: int | None = None, warn: bool = True) -> int:
        """Check consumed vs declared bytes and move to the next element.

        ``tolerated_excess``: a known writer bug's surplus; when the declared size
        exceeds the content by exactly that much, the reading position is kept.
        Returns the surplus bytes skipped (0 when none; warned unless ``warn`` is off).
        """
        ctx = self.owner.ctx
        span = self.span
        consumed = span.pos - self.start
        if self.declared < consumed:
            raise ctx.corrupt(f"element {self.index} declares {self.declared} bytes but its "
                              f"fields take {consumed}", self.size_at)
        excess = self.declared - consumed
        if excess == 0 or (tolerated_excess is not None and excess == tolerated_excess):
            return 0
        end = self.start + self.declared
        if end > span.end:
            raise ctx.truncated(f"element {self.index} declares {self.declared} bytes, "
                                f"running past the section end at {span.end}", self.size_at)
        span.skip_to(end)
        if warn and not self.owner.oversized_warned:
            self.owner.oversized_warned = True  # once per section: files may have many
            ctx.warn("element-size-larger", f"element {self.index} declares {excess} bytes "
                     "more than its fields; skipped (and likewise for any later ones)",
                     self.size_at)
        return excess
