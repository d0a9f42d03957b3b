"""KHR_draco_mesh_compression: one primitive's attributes and triangles as a Draco
mesh (through DracoPy, the ``draco`` extra), and back.

The encoder keeps the vertex order (Draco's sequential coder), so everything stored
outside the Draco data — morph targets — still lines up with the decoded vertices.
Positions, normals and texture coordinates are quantised by Draco at the given bit
depths; joints, weights and the vertex-id attribute travel losslessly as generic
attributes.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np

from ..report import UsageError

EXTENSION = "KHR_draco_mesh_compression"

#: Draco's attribute types (draco::GeometryAttribute::Type) of the glTF attributes
#: it has a named slot for; every other attribute is GENERIC and found by its id.
_POSITION, _NORMAL, _TEX_COORD, _GENERIC = 0, 1, 3, 4
_BUILTIN = {"POSITION": _POSITION, "NORMAL": _NORMAL, "TEXCOORD_0": _TEX_COORD}


@dataclass(frozen=True)
class DracoBits:
    """Quantisation bit depths Draco applies (the other attributes are lossless)."""

    position: int = 16
    normal: int = 12
    texcoord: int = 14

    def position_error(self, positions: np.ndarray) -> float:
        """Largest distance Draco's position quantisation moves a point: half a step
        on each axis, the step being the largest box extent over 2^bits − 1."""
        p = np.asarray(positions, np.float64).reshape(-1, 3)
        if not p.size:
            return 0.0
        extent = float(np.max(p.max(axis=0) - p.min(axis=0)))
        return 0.5 * extent / (2 ** self.position - 1) * float(np.sqrt(3.0))


@dataclass
class DracoPrimitive:
    """A compressed primitive: the bytes, each glTF attribute's Draco unique id, and
    what a decoder gives back (attributes by glTF name, triangles)."""

    data: bytes
    attribute_ids: dict[str, int]
    decoded: dict[str, np.ndarray]
    triangles: np.ndarray  # (t, 3) int64


def dracopy() -> ModuleType:
    """The DracoPy module, or a usage error naming the extra that installs it."""
    try:
        import DracoPy
    except ImportError as exc:
        raise UsageError("--compress draco needs DracoPy: pip install 'mm3d2x[draco]'") from exc
    return DracoPy


def encode_primitive(attributes: dict[str, np.ndarray], triangles: np.ndarray,
                     bits: DracoBits) -> DracoPrimitive:
    """Compress one primitive. ``attributes`` maps glTF attribute names to (n, k)
    arrays (POSITION required; NORMAL, TEXCOORD_0 float; any other attribute of
    float32, uint8 or uint16 values goes in as a generic attribute)."""
    draco = dracopy()
    positions = np.asarray(attributes["POSITION"], np.float64)
    faces = np.asarray(triangles, np.int64).reshape(-1, 3).astype(np.uint32)
    generic_names = [name for name in attributes if name not in _BUILTIN]
    generic = {i: np.ascontiguousarray(attributes[name]) for i, name in enumerate(generic_names)}
    kwargs: dict[str, Any] = {}
    if "NORMAL" in attributes:
        kwargs["normals"] = np.asarray(attributes["NORMAL"], np.float64)
        kwargs["normal_quantization_bits"] = bits.normal
    if "TEXCOORD_0" in attributes:
        kwargs["tex_coord"] = np.asarray(attributes["TEXCOORD_0"], np.float64)
        kwargs["tex_coord_quantization_bits"] = bits.texcoord
    data = draco.encode(positions, faces, quantization_bits=bits.position,
                        compression_level=7, preserve_order=True,
                        generic_attributes=generic or None, **kwargs)
    mesh = draco.decode(data)
    ids: dict[str, int] = {}
    for attr in mesh.attributes:
        kind, uid = int(attr["attribute_type"]), int(attr["unique_id"])
        for name, builtin in _BUILTIN.items():
            if kind == builtin and name in attributes:
                ids[name] = uid
    ids.update({name: i for i, name in enumerate(generic_names)})
    decoded, tris = decode_primitive(data, ids)
    # The sequential coder keeps every vertex where it was: check it did.
    if tris.shape != faces.shape or not np.array_equal(tris, faces) or \
            decoded["POSITION"].shape != positions.shape:
        raise RuntimeError("Draco changed the vertex order of a primitive")
    return DracoPrimitive(bytes(data), ids, decoded, tris)


def decode_primitive(data: bytes, attribute_ids: dict[str, int]
                     ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Decompress Draco mesh bytes: each named attribute (by its unique id) and the
    triangles. Raises ``ValueError`` on undecodable data or a missing attribute."""
    draco = dracopy()
    try:
        mesh = draco.decode(bytes(data))
    except Exception as exc:  # DracoPy raises its own and plain exceptions
        raise ValueError(f"undecodable Draco data ({exc})") from exc
    by_id = {int(a["unique_id"]): a for a in mesh.attributes}
    out: dict[str, np.ndarray] = {}
    for name, uid in attribute_ids.items():
        attr = by_id.get(int(uid))
        if attr is None:
            raise ValueError(f"Draco data holds no attribute {uid} ({name})")
        values = np.asarray(attr["data"])
        out[name] = values.reshape(values.shape[0], -1)
    faces = np.asarray(mesh.faces, np.int64).reshape(-1, 3)
    return out, faces
