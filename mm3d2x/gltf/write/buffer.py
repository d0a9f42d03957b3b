"""The binary buffer of a glTF document and the accessors describing it.

The document is built and emitted as plain JSON, not through pygltflib's ``GLTF2`` model
(which the reader uses): passing the finished tree through the model
(``GLTF2.from_dict`` then ``to_json``) made a conversion as a process, import included,
measured over 10 runs each of ``mm3d2x samples/cally/cally.mm3d out.glb`` and the same
for faerie, go from 0.33 s to 0.52 s (cally, +59 %) and 0.36 s to 0.55 s (faerie, +53 %);
a repeat gave +40 % and +91 %. Importing pygltflib alone takes about 75 ms (over 20 %
of such a conversion), so the model costs far more than the 10 % it may.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

# glTF enums.
ARRAY_BUFFER = 34962
ELEMENT_ARRAY_BUFFER = 34963
BYTE, UNSIGNED_BYTE, SHORT, UNSIGNED_SHORT, UNSIGNED_INT, FLOAT = (
    5120, 5121, 5122, 5123, 5125, 5126)

COMPONENT_OF_DTYPE: dict[np.dtype, int] = {
    np.dtype(np.int8): BYTE,
    np.dtype(np.uint8): UNSIGNED_BYTE,
    np.dtype(np.int16): SHORT,
    np.dtype(np.uint16): UNSIGNED_SHORT,
    np.dtype(np.uint32): UNSIGNED_INT,
    np.dtype(np.float32): FLOAT,
}
DTYPE_OF_COMPONENT = {v: k for k, v in COMPONENT_OF_DTYPE.items()}
TYPE_OF_WIDTH = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}
WIDTH_OF_TYPE = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


def smallest_index_dtype(max_value: int) -> np.dtype:
    """Smallest unsigned type holding ``max_value`` while avoiding the type's
    all-ones primitive-restart value."""
    if max_value < 0xFF:
        return np.dtype(np.uint8)
    if max_value < 0xFFFF:
        return np.dtype(np.uint16)
    return np.dtype(np.uint32)


class GltfBuilder:
    """Collects JSON objects and one binary buffer; offsets 4-byte aligned.

    Every ``add_*`` returns the index of the object it appended.
    """

    def __init__(self) -> None:
        self.json: dict[str, list[dict[str, Any]]] = {
            k: [] for k in ("bufferViews", "accessors", "images", "samplers", "textures",
                            "materials", "meshes", "skins", "nodes", "animations")
        }
        # Pieces are bytes, or byte views of arrays handed over by add_accessor_runs.
        self._chunks: list[bytes | memoryview] = []
        self._length = 0

    # -- raw data -------------------------------------------------------------------

    def add_view(self, data: bytes, *, target: int | None = None,
                 byte_stride: int | None = None) -> int:
        """Append ``data`` as a new bufferView."""
        pad = (-self._length) % 4
        if pad:
            self._chunks.append(b"\x00" * pad)
            self._length += pad
        view: dict[str, Any] = {"buffer": 0, "byteOffset": self._length, "byteLength": len(data)}
        if byte_stride is not None:
            view["byteStride"] = byte_stride
        if target is not None:
            view["target"] = target
        self._chunks.append(data)
        self._length += len(data)
        return _append(self.json["bufferViews"], view)

    def chunks(self) -> list[bytes | memoryview]:
        """The binary buffer as its pieces (padded to 4 bytes), to stream out
        without joining them in memory."""
        pad = (-self._length) % 4
        return self._chunks + ([b"\x00" * pad] if pad else [])

    @property
    def length(self) -> int:
        """Byte length of the padded binary buffer."""
        return self._length + (-self._length) % 4

    # -- accessors ------------------------------------------------------------------

    def add_accessor(
        self,
        array: np.ndarray,
        *,
        target: int | None = None,
        min_max: bool = False,
        normalized: bool = False,
        type_: str | None = None,
    ) -> int:
        """Append an accessor (and a bufferView) for a (N,) or (N, k) array already of
        the dtype to store; ``min_max`` records the exact bounds of the stored values."""
        arr = np.ascontiguousarray(array)
        if arr.dtype.byteorder == ">":
            arr = arr.astype(arr.dtype.newbyteorder("<"))
        width = 1 if arr.ndim == 1 else math.prod(arr.shape[1:])
        flat = arr.reshape(arr.shape[0], width)
        gl_type = type_ or TYPE_OF_WIDTH[width]
        stride = None
        if target == ARRAY_BUFFER and flat.dtype.itemsize * width % 4:
            raise ValueError("vertex attributes must be 4-byte aligned")
        view = self.add_view(flat.tobytes(), target=target, byte_stride=stride)
        acc: dict[str, Any] = {
            "bufferView": view,
            "componentType": COMPONENT_OF_DTYPE[flat.dtype],
            "count": int(flat.shape[0]),
            "type": gl_type,
        }
        if normalized:
            acc["normalized"] = True
        if min_max and flat.shape[0]:
            acc["min"] = _json_numbers(flat.min(axis=0), flat.dtype)
            acc["max"] = _json_numbers(flat.max(axis=0), flat.dtype)
        return _append(self.json["accessors"], acc)

    def add_accessor_sequence(self, arrays: Sequence[np.ndarray]) -> list[int]:
        """Plain accessors (no target, no bounds) of several (N, k) arrays, appended
        as consecutive :meth:`add_accessor` calls would append them, with one join."""
        views, accessors = self.json["bufferViews"], self.json["accessors"]
        pieces: list[bytes] = []
        out = []
        for array in arrays:
            arr = np.ascontiguousarray(array)
            if arr.dtype.byteorder == ">":
                arr = arr.astype(arr.dtype.newbyteorder("<"))
            width = 1 if arr.ndim == 1 else math.prod(arr.shape[1:])
            pad = (-self._length) % 4
            if pad:
                pieces.append(b"\x00" * pad)
                self._length += pad
            views.append({"buffer": 0, "byteOffset": self._length, "byteLength": arr.nbytes})
            pieces.append(arr.tobytes())
            self._length += arr.nbytes
            accessors.append({"bufferView": len(views) - 1,
                              "componentType": COMPONENT_OF_DTYPE[arr.dtype],
                              "count": int(arr.shape[0]), "type": TYPE_OF_WIDTH[width]})
            out.append(len(accessors) - 1)
        if pieces:
            self._chunks.append(b"".join(pieces))
        return out

    def add_accessor_runs(self, rows: np.ndarray, counts: Sequence[int], min_max: Sequence[bool],
                          *, target: int | None = None) -> list[int]:
        """Append one accessor per run of ``counts`` consecutive rows of ``rows`` (R, k),
        each over its own bufferView, laid out as one :meth:`add_accessor` call per
        run would lay them out (rows must be a multiple of 4 bytes, so no padding falls
        between runs), from one write of the data and one bound reduction per side.
        The buffer keeps a view of ``rows`` (no copy): the caller must not change them."""
        flat = np.ascontiguousarray(rows)
        if flat.dtype.byteorder == ">":
            flat = flat.astype(flat.dtype.newbyteorder("<"))
        width = int(flat.shape[1])
        row_bytes = flat.dtype.itemsize * width
        if row_bytes % 4:
            raise ValueError("accessor runs must be 4-byte aligned")
        count_array = np.asarray(counts, np.int64)
        if int(count_array.sum()) != flat.shape[0]:
            raise ValueError("run lengths do not cover the rows")
        starts = np.cumsum(count_array) - count_array
        wanted = np.flatnonzero(np.asarray(min_max, bool) & (count_array > 0))
        lows = highs = None
        if wanted.size:
            # reduceat over the runs that need bounds only (each is non-empty).
            cuts = np.empty(2 * wanted.size, np.int64)
            cuts[0::2], cuts[1::2] = starts[wanted], starts[wanted] + count_array[wanted]
            cuts = cuts[cuts < flat.shape[0]]
            lows = np.minimum.reduceat(flat, cuts, axis=0)[0::2].tolist()
            highs = np.maximum.reduceat(flat, cuts, axis=0)[0::2].tolist()
        pad = (-self._length) % 4
        if pad:
            self._chunks.append(b"\x00" * pad)
            self._length += pad
        offset = self._length
        self._chunks.append(flat.data.cast("B"))
        self._length += flat.nbytes
        views, accessors = self.json["bufferViews"], self.json["accessors"]
        component, gl_type = COMPONENT_OF_DTYPE[flat.dtype], TYPE_OF_WIDTH[width]
        first_view, first_accessor = len(views), len(accessors)
        offsets = (offset + starts * row_bytes).tolist()
        lengths = (count_array * row_bytes).tolist()
        counts_list = count_array.tolist()
        if target is None:
            views.extend([{"buffer": 0, "byteOffset": o, "byteLength": n}
                          for o, n in zip(offsets, lengths, strict=True)])
        else:
            views.extend([{"buffer": 0, "byteOffset": o, "byteLength": n, "target": target}
                          for o, n in zip(offsets, lengths, strict=True)])
        new = [{"bufferView": first_view + i, "componentType": component, "count": n,
                "type": gl_type} for i, n in enumerate(counts_list)]
        if lows is not None and highs is not None:
            for i, low, high in zip(wanted.tolist(), lows, highs, strict=True):
                new[i]["min"], new[i]["max"] = low, high
        accessors.extend(new)
        return list(range(first_accessor, first_accessor + len(new)))

    def add_one_hot_sparse_accessor(self, hot: np.ndarray, count: int) -> int:
        """Append a float SCALAR accessor of ``count`` values that are 1 at the rising
        indices ``hot`` and 0 elsewhere, stored sparsely (no base bufferView)."""
        hot = np.asarray(hot, np.int64)
        idx_dtype = smallest_index_dtype(int(hot[-1]) + 1 if hot.size else 0)
        indices_view = self.add_view(hot.astype(idx_dtype).tobytes())
        values_view = self.add_view(np.ones(hot.size, np.float32).tobytes())
        acc: dict[str, Any] = {
            "componentType": FLOAT,
            "count": int(count),
            "type": "SCALAR",
            "sparse": {
                "count": int(hot.size),
                "indices": {"bufferView": indices_view,
                            "componentType": COMPONENT_OF_DTYPE[idx_dtype]},
                "values": {"bufferView": values_view},
            },
        }
        return _append(self.json["accessors"], acc)

    def add(self, kind: str, obj: dict[str, Any]) -> int:
        """Append a JSON object of the given top-level kind."""
        return _append(self.json[kind], obj)


def one_hot_sparse_is_smaller(nonzero: int, count: int) -> bool:
    """Whether ``count`` float scalars of which ``nonzero`` are not 0 cost fewer bytes
    stored sparsely."""
    if nonzero == 0:
        return True
    idx = smallest_index_dtype(count).itemsize
    return nonzero * (idx + 4) + 8 < count * 4


def _append(items: list[dict[str, Any]], obj: dict[str, Any]) -> int:
    items.append(obj)
    return len(items) - 1


def _json_numbers(values: np.ndarray, dtype: np.dtype) -> list[float | int]:
    if dtype.kind == "f":
        # float32 → Python float is exact; JSON repr round-trips it.
        return [float(v) for v in values.tolist()]
    return [int(v) for v in values.tolist()]
