"""KHR_mesh_quantization encodings: vertex data as small integers, and the transform
that turns them back into model units.

Positions go on one uniform grid (signed 16-bit, not normalised) that covers the rest
pose and every frame-clip frame, so morph-target deltas are whole grid steps too. The
grid's dequantising transform (uniform scale + translation: normals stay undistorted)
is the mesh node's transform, or, for a skinned mesh (whose node transform glTF
ignores), folded into every inverse bind matrix. Normals become normalised signed
16-bit vectors; texture coordinates inside [0, 1] normalised unsigned 16-bit ones.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

#: Largest magnitude of a signed 16-bit grid coordinate (−32767 … 32767: the
#: normalised-integer range, symmetric about zero).
GRID_LIMIT = 32767
#: Largest normalised unsigned 16-bit value.
USHORT_MAX = 65535

EXTENSION = "KHR_mesh_quantization"


@dataclass(frozen=True)
class PositionGrid:
    """A uniform grid: model position = ``origin + step * q`` for integer ``q``."""

    origin: np.ndarray  # (3,) float64
    step: float

    def quantize(self, positions: np.ndarray) -> np.ndarray:
        """(n, 3) model positions → (n, 3) int16 grid coordinates (nearest point)."""
        q = np.rint((np.asarray(positions, np.float64) - self.origin) / self.step)
        return np.clip(q, -GRID_LIMIT, GRID_LIMIT).astype(np.int16)

    def dequantize(self, q: np.ndarray) -> np.ndarray:
        """Grid coordinates → model positions (float64)."""
        return self.origin + self.step * np.asarray(q, np.float64)

    @property
    def max_error(self) -> float:
        """Largest distance from a point inside the grid's box to its grid point."""
        return 0.5 * self.step * float(np.sqrt(3.0))

    def matrix(self) -> np.ndarray:
        """The 4×4 dequantising transform (grid coordinates → model positions)."""
        m = np.eye(4)
        m[:3, :3] *= self.step
        m[:3, 3] = self.origin
        return m

    def node_transform(self) -> dict[str, list[float]]:
        """The dequantising transform as glTF node ``translation`` and ``scale``."""
        s = float(np.float32(self.step))
        return {"translation": [float(v) for v in self.origin.astype(np.float32)],
                "scale": [s, s, s]}

    def stored(self) -> PositionGrid:
        """The grid as float32 node values hold it (what a consumer applies)."""
        return PositionGrid(self.origin.astype(np.float32).astype(np.float64),
                            float(np.float32(self.step)))


def position_grid(point_sets: Iterable[np.ndarray]) -> PositionGrid:
    """The grid centred on the box around every given (n, 3) point set, its step the
    box's largest half-extent over :data:`GRID_LIMIT` (float32-representable values,
    so the stored transform is the one used to quantise)."""
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for points in point_sets:
        p = np.asarray(points, np.float64).reshape(-1, 3)
        if p.size:
            lo = np.minimum(lo, p.min(axis=0))
            hi = np.maximum(hi, p.max(axis=0))
    if not np.all(np.isfinite(lo)):
        return PositionGrid(np.zeros(3), 1.0)
    origin = ((lo + hi) / 2).astype(np.float32).astype(np.float64)
    half = float(np.max(np.maximum(hi - origin, origin - lo)))
    step = float(np.float32(half / GRID_LIMIT)) if half > 0 else 1.0
    # float32 rounding of the step may shrink the grid below the box: widen a hair.
    while half / step > GRID_LIMIT:
        step = float(np.nextafter(np.float32(step), np.float32(np.inf)))
    return PositionGrid(origin, step)


def grid_deltas(grid: PositionGrid, base: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Morph-target deltas in whole grid steps (int32) from base to frame positions."""
    return grid.quantize(frame).astype(np.int32) - grid.quantize(base).astype(np.int32)


def fits_int16(values: np.ndarray) -> bool:
    """Whether integer values fit a signed 16-bit accessor (−32767 … 32767 keeps
    normalised and unnormalised readings symmetric)."""
    v = np.asarray(values)
    return bool(v.size == 0 or (int(v.min()) >= -GRID_LIMIT and int(v.max()) <= GRID_LIMIT))


def normalized_int16(unit_vectors: np.ndarray) -> np.ndarray:
    """Unit vectors → normalised signed 16-bit components (decoded as q / 32767)."""
    v = np.clip(np.asarray(unit_vectors, np.float64), -1.0, 1.0)
    return np.rint(v * GRID_LIMIT).astype(np.int16)


def normalized_uint16(values: np.ndarray) -> np.ndarray | None:
    """Values in [0, 1] → normalised unsigned 16-bit (decoded as q / 65535); ``None``
    when some value lies outside [0, 1] (tiling UVs stay float)."""
    v = np.asarray(values, np.float64)
    if v.size and (not np.all(np.isfinite(v)) or v.min() < 0.0 or v.max() > 1.0):
        return None
    return np.rint(v * USHORT_MAX).astype(np.uint16)


def padded_rows(values: np.ndarray) -> tuple[bytes, int]:
    """Rows of a vertex attribute padded to a multiple of 4 bytes (glTF aligns vertex
    attribute rows): the interleaved bytes and the byteStride."""
    arr = np.ascontiguousarray(values)
    flat = arr.reshape(arr.shape[0], -1)
    size = flat.dtype.itemsize * flat.shape[1]
    stride = size + (-size) % 4
    out = np.zeros((flat.shape[0], stride), np.uint8)
    out[:, :size] = flat.view(np.uint8).reshape(flat.shape[0], size)
    return out.tobytes(), stride
