"""EXT_meshopt_compression: bufferViews compressed with meshoptimizer's codecs (through
the ``meshopt`` binding, the ``meshopt`` extra), and back.

The writer compresses every bufferView that holds one accessor's rows — vertex
attributes, morph targets, animation keys (``ATTRIBUTES``, rows a multiple of 4 bytes)
and 16/32-bit triangle indices (``TRIANGLES``) — losslessly (no filters: what the
accessors hold is what a decoder gives back; ``--quantize`` makes the rows small
integers the codec packs well). Images, sparse parts and 8-bit indices stay as they
are. The uncompressed layout lives in a fallback buffer without data, as the
extension allows, so the extension is required.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import numpy as np

EXTENSION = "EXT_meshopt_compression"

_COMPONENT_SIZE = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_FILTERS = ("NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL", "COLOR")
_MODES = ("ATTRIBUTES", "TRIANGLES", "INDICES")


def meshopt_module(purpose: str = "--compress meshopt") -> ModuleType:
    """The meshopt binding, or ImportError naming the extra that installs it."""
    try:
        import meshopt
    except ImportError as exc:
        raise ImportError(f"{purpose} needs meshopt: pip install 'mm3d2x[meshopt]'") from exc
    return meshopt


def _plan(tree: dict[str, Any]) -> dict[int, tuple[str, int, int]]:
    """bufferView → (mode, row size, row count) for the views this writer compresses."""
    views = tree.get("bufferViews", [])
    triangle_indices = {int(p["indices"]) for m in tree.get("meshes", [])
                        for p in m.get("primitives", [])
                        if "indices" in p and int(p.get("mode", 4)) == 4}
    users: dict[int, list[int]] = {}
    for i, acc in enumerate(tree.get("accessors", [])):
        if "bufferView" in acc:
            users.setdefault(int(acc["bufferView"]), []).append(i)
    plan: dict[int, tuple[str, int, int]] = {}
    for view_index, accessors in users.items():
        if len(accessors) != 1:
            continue
        acc = tree["accessors"][accessors[0]]
        view = views[view_index]
        element = _COMPONENT_SIZE[int(acc["componentType"])] * _WIDTH[acc["type"]]
        stride = int(view.get("byteStride", element))
        count = int(acc["count"])
        if count == 0 or int(acc.get("byteOffset", 0)) or int(view["byteLength"]) != stride * count:
            continue
        if accessors[0] in triangle_indices:
            if element in (2, 4) and count % 3 == 0:
                plan[view_index] = ("TRIANGLES", element, count)
        elif stride % 4 == 0 and stride <= 256:
            plan[view_index] = ("ATTRIBUTES", stride, count)
    return plan


def compress_document(tree: dict[str, Any], blob: bytes) -> tuple[list[bytes], int]:
    """Compress the eligible bufferViews of buffer 0 in place in ``tree``: buffer 0
    becomes the compressed data plus the views left as they were; a fallback buffer
    (no data) keeps the uncompressed layout. Returns the new buffer 0 pieces and length."""
    meshopt = meshopt_module()
    views = tree.get("bufferViews", [])
    plan = _plan(tree)
    pieces: list[bytes] = []
    length = 0
    fallback_length = 0

    def put(data: bytes) -> int:
        nonlocal length
        pad = (-length) % 4
        if pad:
            pieces.append(b"\x00" * pad)
            length += pad
        offset = length
        pieces.append(data)
        length += len(data)
        return offset

    for index, view in enumerate(views):
        start = int(view.get("byteOffset", 0))
        raw = blob[start:start + int(view["byteLength"])]
        if index not in plan:
            view["byteOffset"] = put(raw)
            continue
        mode, size, count = plan[index]
        if mode == "TRIANGLES":
            rows = np.frombuffer(raw, np.uint16 if size == 2 else np.uint32)
        else:
            rows = np.frombuffer(raw, np.uint8).reshape(count, size)
        packed = meshopt.encode_gltf_buffer(rows, mode)
        fallback_length += (-fallback_length) % 4
        view["extensions"] = {EXTENSION: {
            "buffer": 0, "byteOffset": put(bytes(packed)), "byteLength": len(packed),
            "byteStride": size, "count": count, "mode": mode}}
        view["buffer"] = 1
        view["byteOffset"] = fallback_length
        fallback_length += len(raw)
    pad = (-length) % 4
    if pad:
        pieces.append(b"\x00" * pad)
        length += pad
    buffers = tree.setdefault("buffers", [{}])
    buffers[0]["byteLength"] = length
    if plan:
        buffers.append({"byteLength": max(fallback_length, 1),
                        "extensions": {EXTENSION: {"fallback": True}}})
        for key in ("extensionsUsed", "extensionsRequired"):
            names = tree.setdefault(key, [])
            if EXTENSION not in names:
                names.append(EXTENSION)
    return pieces, length


def decode_view(ext: dict[str, Any], source: bytes) -> bytes:
    """The plain bytes of an EXT_meshopt_compression bufferView (``source``: the
    bytes of the buffer its extension names). Raises ValueError on bad data."""
    meshopt = meshopt_module("reading EXT_meshopt_compression")
    mode = str(ext.get("mode", ""))
    flt = str(ext.get("filter", "NONE"))
    if mode not in _MODES or flt not in _FILTERS:
        raise ValueError(f"unknown meshopt mode {mode!r} or filter {flt!r}")
    start, size = int(ext.get("byteOffset", 0)), int(ext["byteLength"])
    count, stride = int(ext["count"]), int(ext["byteStride"])
    if start < 0 or start + size > len(source) or count < 0 or stride <= 0:
        raise ValueError("meshopt data outside its buffer")
    if count == 0:
        return b""
    try:
        rows = meshopt.decode_gltf_buffer(source[start:start + size], count, stride, mode,
                                          None if flt == "NONE" else flt)
    except Exception as exc:  # the binding's own errors for damaged data
        raise ValueError(f"undecodable meshopt data ({exc})") from exc
    return bytes(np.ascontiguousarray(rows).tobytes())
