"""sorted_unique gives what np.unique gives (the reference), without loading numpy.ma."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from mm3d2x.arrays import sorted_unique

_RNG = np.random.default_rng(7)


@pytest.mark.parametrize("values", [
    np.zeros(0), np.array([3]), np.array([[2, 1], [1, 0]]), [0, 5, 5, -1],
    _RNG.integers(-4, 5, 200), _RNG.random(60).round(1), _RNG.random(60).astype(np.float32),
    np.array([np.nan, 1.0, np.nan, 0.0, 1.0]), np.array([np.nan]), np.array([np.nan] * 3),
    np.array([True, False, True]), np.array([2**62, -(2**62), 2**62], np.int64),
])
def test_same_values_and_dtype_as_numpy_unique(values: object) -> None:
    got, want = sorted_unique(values), np.unique(values)
    assert got.dtype == want.dtype
    np.testing.assert_array_equal(got, want)


def test_leaves_numpy_ma_unloaded() -> None:
    code = ("import sys, numpy as np; from mm3d2x.arrays import sorted_unique; "
            "sorted_unique(np.array([3, 1, 3])); sorted_unique(np.array([0.5, np.nan])); "
            "print('numpy.ma' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert done.stdout.strip() == "False"
