"""Array helpers that stay within numpy's core (no submodule loads on first use)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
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
