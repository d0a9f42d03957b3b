"""How a primitive's vertex data is stored: plain float accessors, KHR_mesh_quantization
integers, or KHR_draco_mesh_compression data (``--quantize``, ``--compress draco``).

Each storage writes a primitive's attributes and indices, its morph targets (given as
the frame's model-space positions), and says what the mesh node or the skin must carry
for its values to mean model units.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...report import UsageError
from .. import draco as _draco
from . import quantize as _quantize
from .buffer import (
    ARRAY_BUFFER,
    COMPONENT_OF_DTYPE,
    ELEMENT_ARRAY_BUFFER,
    TYPE_OF_WIDTH,
    GltfBuilder,
    smallest_index_dtype,
)


@dataclass
class PrimitiveData:
    """One primitive's vertex data as model-unit arrays (float32 where floats)."""

    positions: np.ndarray  # (n, 3) float32
    normals: np.ndarray  # (n, 3) float32
    uvs: np.ndarray  # (n, 2) float32
    extra: dict[str, np.ndarray]  # JOINTS_0, WEIGHTS_0, the vertex-id attribute …
    triangles: np.ndarray  # (t, 3) local indices


@dataclass
class StoredPrimitive:
    """What a storage wrote: the primitive's JSON parts and the base positions morph
    targets are relative to (in the units the POSITION accessor holds)."""

    attributes: dict[str, int]
    indices: int
    extensions: dict[str, Any] | None
    base: np.ndarray  # (n, 3) float64


class PlainStorage:
    """float32 attributes, smallest index type: the default."""

    extensions_used: tuple[str, ...] = ()
    extensions_required: tuple[str, ...] = ()

    def primitive(self, b: GltfBuilder, data: PrimitiveData) -> StoredPrimitive:
        attrs = {
            "POSITION": b.add_accessor(data.positions, target=ARRAY_BUFFER, min_max=True),
            "NORMAL": b.add_accessor(data.normals, target=ARRAY_BUFFER),
            "TEXCOORD_0": b.add_accessor(data.uvs, target=ARRAY_BUFFER),
        }
        for name, values in data.extra.items():
            attrs[name] = b.add_accessor(values, target=ARRAY_BUFFER)
        return StoredPrimitive(attrs, _indices(b, data), None,
                               data.positions.astype(np.float64))

    def target(self, b: GltfBuilder, base: np.ndarray, frame: np.ndarray) -> int:
        """A POSITION morph target from ``base`` (as stored) to model positions."""
        delta = (np.asarray(frame, np.float64) - base).astype(np.float32)
        return b.add_accessor(delta, target=ARRAY_BUFFER, min_max=True)

    def target_deltas(self, base: np.ndarray, frames: np.ndarray) -> np.ndarray | None:
        """The float32 POSITION deltas (n, N, 3) of n frames of model positions (n, N, 3,
        float32 or float64) from ``base`` (N, 3), all at once, as :meth:`target` stores
        them one by one; None when targets must be stored one by one."""
        frames = np.asarray(frames)
        if frames.dtype == np.float32:
            base32 = base.astype(np.float32)
            if np.array_equal(base32, base):
                # Both sides hold floats: their f32 difference is the f64 difference
                # rounded to f32 (a double has room for an innocuous double rounding).
                return np.subtract(frames, base32[None])
        return np.subtract(frames, base[None], dtype=np.float64).astype(np.float32)

    def node_transform(self, skinned: bool) -> dict[str, list[float]]:
        """TRS the mesh node needs for its stored values to mean model units."""
        return {}

    def bind_matrices(self, inverse_binds: np.ndarray) -> np.ndarray:
        """The skin's inverse bind matrices (J, 16, column-major) for the stored units."""
        return inverse_binds


class QuantizedStorage(PlainStorage):
    """KHR_mesh_quantization: positions and morph deltas on one 16-bit grid, normals
    and [0, 1] UVs normalised 16-bit integers."""

    extensions_used = (_quantize.EXTENSION,)
    extensions_required = (_quantize.EXTENSION,)

    def __init__(self, grid: _quantize.PositionGrid) -> None:
        self.grid = grid

    def primitive(self, b: GltfBuilder, data: PrimitiveData) -> StoredPrimitive:
        q = self.grid.quantize(data.positions)
        attrs = {
            "POSITION": add_rows(b, q, min_max=True),
            "NORMAL": add_rows(b, _quantize.normalized_int16(data.normals), normalized=True),
        }
        uv16 = _quantize.normalized_uint16(data.uvs)
        attrs["TEXCOORD_0"] = (add_rows(b, uv16, normalized=True) if uv16 is not None
                               else b.add_accessor(data.uvs, target=ARRAY_BUFFER))
        for name, values in data.extra.items():
            attrs[name] = b.add_accessor(values, target=ARRAY_BUFFER)
        return StoredPrimitive(attrs, _indices(b, data), None, q.astype(np.float64))

    def target(self, b: GltfBuilder, base: np.ndarray, frame: np.ndarray) -> int:
        delta = self.grid.quantize(frame).astype(np.int64) - base.astype(np.int64)
        if _quantize.fits_int16(delta):
            return add_rows(b, delta.astype(np.int16), min_max=True)
        return b.add_accessor(delta.astype(np.float32), target=ARRAY_BUFFER, min_max=True)

    def target_deltas(self, base: np.ndarray, frames: np.ndarray) -> np.ndarray | None:
        return None  # each target picks int16 or float32 for itself

    def node_transform(self, skinned: bool) -> dict[str, list[float]]:
        # glTF ignores a skinned mesh node's transform: the skin carries it instead.
        return {} if skinned else self.grid.node_transform()

    def bind_matrices(self, inverse_binds: np.ndarray) -> np.ndarray:
        rows = np.swapaxes(np.asarray(inverse_binds, np.float64).reshape(-1, 4, 4), -1, -2)
        out = np.swapaxes(rows @ self.grid.stored().matrix(), -1, -2).reshape(-1, 16)
        out = out.astype(np.float32)
        out[:, [3, 7, 11]] = 0.0
        out[:, 15] = 1.0
        return out


class DracoStorage(PlainStorage):
    """KHR_draco_mesh_compression: every primitive's attributes and triangles in one
    Draco bufferView; morph targets (which Draco does not hold) as float deltas from
    the decoded positions."""

    extensions_used = (_draco.EXTENSION,)
    extensions_required = (_draco.EXTENSION,)

    def __init__(self, bits: _draco.DracoBits) -> None:
        _draco.dracopy()  # fail early, before any work, when the extra is missing
        self.bits = bits

    def primitive(self, b: GltfBuilder, data: PrimitiveData) -> StoredPrimitive:
        arrays = {"POSITION": data.positions, "NORMAL": data.normals,
                  "TEXCOORD_0": data.uvs, **data.extra}
        packed = _draco.encode_primitive(arrays, data.triangles, self.bits)
        view = b.add_view(packed.data)
        attrs: dict[str, int] = {}
        for name, original in arrays.items():
            decoded = packed.decoded[name].astype(original.dtype)
            acc: dict[str, Any] = {"componentType": COMPONENT_OF_DTYPE[original.dtype],
                                   "count": int(decoded.shape[0]),
                                   "type": TYPE_OF_WIDTH[decoded.shape[1]]}
            if name == "POSITION" and decoded.shape[0]:
                acc["min"] = [float(v) for v in decoded.min(axis=0)]
                acc["max"] = [float(v) for v in decoded.max(axis=0)]
            attrs[name] = b.add("accessors", acc)
        index_type = smallest_index_dtype(int(data.positions.shape[0]) - 1)
        indices = b.add("accessors", {"componentType": COMPONENT_OF_DTYPE[index_type],
                                      "count": int(packed.triangles.size), "type": "SCALAR"})
        ext = {_draco.EXTENSION: {"bufferView": view, "attributes": packed.attribute_ids}}
        base = packed.decoded["POSITION"].astype(np.float32).astype(np.float64)
        return StoredPrimitive(attrs, indices, ext, base)


def add_rows(b: GltfBuilder, values: np.ndarray, *, normalized: bool = False,
             min_max: bool = False) -> int:
    """A vertex attribute accessor of integer rows, padded to a 4-byte stride."""
    arr = np.ascontiguousarray(values)
    data, stride = _quantize.padded_rows(arr)
    size = arr.dtype.itemsize * arr.shape[1]
    view = b.add_view(data, target=ARRAY_BUFFER, byte_stride=stride if stride != size else None)
    acc: dict[str, Any] = {"bufferView": view, "componentType": COMPONENT_OF_DTYPE[arr.dtype],
                           "count": int(arr.shape[0]), "type": TYPE_OF_WIDTH[arr.shape[1]]}
    if normalized:
        acc["normalized"] = True
    if min_max and arr.shape[0]:
        acc["min"] = [int(v) for v in arr.min(axis=0)]
        acc["max"] = [int(v) for v in arr.max(axis=0)]
    return b.add("accessors", acc)


def _indices(b: GltfBuilder, data: PrimitiveData) -> int:
    index_type = smallest_index_dtype(int(data.positions.shape[0]) - 1)
    return b.add_accessor(np.asarray(data.triangles).reshape(-1).astype(index_type),
                          target=ELEMENT_ARRAY_BUFFER)




def vertex_storage(quantize: bool, compress: str,
                   point_sets: Callable[[], Iterable[np.ndarray]]) -> PlainStorage:
    """The storage the options ask for; ``point_sets`` yields every model-space
    position the mesh takes (rest and frames), which the quantisation grid must cover
    (called only when quantising)."""
    if compress == "meshopt":  # compresses the finished buffer; fail early without it
        from ..meshopt import meshopt_module

        try:
            meshopt_module()
        except ImportError as exc:
            raise UsageError(str(exc)) from exc
    if compress == "draco":
        return DracoStorage(_draco.DracoBits())
    if quantize:
        return QuantizedStorage(_quantize.position_grid(point_sets()))
    return PlainStorage()
