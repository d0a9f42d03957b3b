"""Array helpers that stay within numpy's core (no submodule loads on first use)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import numpy.typing as npt
    from numpy.typing import ArrayLike


def sorted_unique(values: ArrayLike) -> np.ndarray:
    """The distinct values, ascending, flattened: what ``np.unique(values)`` returns
    (NaNs collapse to one, last), without its masked-array test, which imports
    ``numpy.ma`` on first use (about a tenth of the command line's start-up)."""
    a = np.sort(np.asarray(values).ravel())
    if a.size < 2:
        return a
    keep = np.empty(a.size, bool)
    keep[0] = True
    np.not_equal(a[1:], a[:-1], out=keep[1:])
    if a.dtype.kind in "fc" and np.isnan(a[-1]):
        nan = np.isnan(a)
        keep[nan] = False
        keep[int(np.argmax(nan))] = True
    return a[keep]


#: Size of a transparent huge page (x86-64, arm64 with 4 KiB base pages).
HUGE_PAGE = 2 << 20
#: Arrays from this size on are placed in huge pages by default. A huge page is backed
#: whole once touched: below this, an array that outlives its caller would leave too much
#: of its last page idle.
HUGE_PAGES_FROM = 4 << 20
#: The threshold for temporaries, whose last page is given back with them.
TEMPORARY_HUGE_PAGES_FROM = 512 << 10


def empty_in_huge_pages(shape: int | tuple[int, ...], dtype: npt.DTypeLike, *,
                        zeroed: bool = False, from_bytes: int = HUGE_PAGES_FROM
                        ) -> np.ndarray:
    """``np.empty(shape, dtype)`` (``np.zeros`` when ``zeroed``); from ``from_bytes`` on,
    starting on a huge-page boundary in a block numpy asks the kernel to back with huge
    pages (it does for 4 MiB and more).

    Writing a fresh array costs a page fault per 4 KiB page (about 2 µs each on a
    virtual machine: more than the writing); a huge page costs one fault per 2 MiB. The
    block's untouched tail is address space only, never memory.
    """
    dt = np.dtype(dtype)
    dims = (shape,) if isinstance(shape, int) else shape
    nbytes = math.prod(dims) * dt.itemsize
    allocate = np.zeros if zeroed else np.empty
    if nbytes < from_bytes:
        return allocate(dims, dt)
    span = -(-nbytes // HUGE_PAGE) * HUGE_PAGE
    block = allocate(span + HUGE_PAGE, np.uint8)
    start = -block.__array_interface__["data"][0] % HUGE_PAGE
    return block[start : start + nbytes].view(dt).reshape(dims)


def widened(values: np.ndarray, dtype: npt.DTypeLike, *,
            from_bytes: int = HUGE_PAGES_FROM) -> np.ndarray:
    """``values.astype(dtype)``, in huge pages when large (see
    :func:`empty_in_huge_pages`)."""
    out = empty_in_huge_pages(values.shape, dtype, from_bytes=from_bytes)
    out[...] = values
    return out
