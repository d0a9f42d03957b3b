"""Parsing .glb / .gltf containers and decoding accessors into numpy arrays.

The document model is pygltflib's (``GLTF2``, imported only when a glTF file is read),
built from JSON this module parses itself: pygltflib's own loaders accept what a hostile
file needs refused (nesting deep enough to exhaust the stack, a truncated or
misordered GLB chunk, which it reads short or crashes on) and resolve buffer uris by
opening paths relative to the file, outside any confinement. So the GLB container and
the JSON text are checked here, every file is opened here through
:mod:`mm3d2x.confine`, and pygltflib only decodes: the JSON tree into its model and
octet-stream data uris into bytes.
"""

from __future__ import annotations

import base64
import json
import struct
import urllib.parse
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ... import limits
from ...confine import DEFAULT_MAX_FILE_SIZE, Confinement, is_url, read_input_file
from ...report import FormatError, InputError, MM3DError
from ...textures import split_stored_path
from ..write.buffer import DTYPE_OF_COMPONENT, WIDTH_OF_TYPE

if TYPE_CHECKING:
    from pygltflib import GLTF2

_NORMALIZED_SCALE = {np.dtype(np.int8): 127.0, np.dtype(np.uint8): 255.0,
                     np.dtype(np.int16): 32767.0, np.dtype(np.uint16): 65535.0}


#: Required extensions that change how geometry is stored: without a decoder the
#: accessors would read as zeros, so such files are refused. (KHR_draco_mesh_compression
#: and EXT_meshopt_compression are decoded when their extras are installed;
#: KHR_mesh_quantization needs nothing.)
_GEOMETRY_EXTENSIONS = {"EXT_mesh_gpu_instancing", "KHR_meshopt_compression"}
_DRACO = "KHR_draco_mesh_compression"
_MESHOPT = "EXT_meshopt_compression"
#: Required extension → (module that decodes it, the extra that installs the module).
_DECODERS = {_DRACO: ("DracoPy", "draco"), _MESHOPT: ("meshopt", "meshopt")}


class GltfFormatError(FormatError):
    """The input is not a readable glTF 2.0 asset."""


class GltfFile:
    """A parsed glTF asset: the JSON tree and its binary buffers."""

    def __init__(self, tree: dict[str, Any], buffers: list[bytes], name: str,
                 base_dir: Path | None, model: GLTF2 | None = None) -> None:
        self.tree = tree
        #: pygltflib's document model of the same JSON (``None`` when built directly).
        self.model = model
        self.buffers = buffers
        self.name = name
        self.base_dir = base_dir
        #: What files the asset's uris may open.
        self.policy = Confinement.build(base_dir)
        #: External buffer files read.
        self.files: list[Path] = []
        self._cache: dict[int, np.ndarray] = {}
        self._decoded_views: dict[int, bytes] = {}

    def items(self, kind: str) -> list[dict[str, Any]]:
        """A top-level array of the JSON tree (empty when absent)."""
        value = self.tree.get(kind, [])
        if not isinstance(value, list):
            raise GltfFormatError(f"{kind} is not an array", file=self.name, section=kind)
        return value

    def error(self, message: str, section: str) -> GltfFormatError:
        """A format error naming this file and a section."""
        return GltfFormatError(message, file=self.name, section=section)

    # -- data -------------------------------------------------------------------------

    def view_bytes(self, index: int) -> tuple[bytes, int | None]:
        """A bufferView's bytes and its byteStride."""
        views = self.items("bufferViews")
        if not (0 <= index < len(views)):
            raise self.error(f"bufferView {index} does not exist", "bufferViews")
        view = views[index]
        meshopt = (view.get("extensions") or {}).get(_MESHOPT)
        if isinstance(meshopt, dict) and _has_module("meshopt"):
            return self._meshopt_view(index, meshopt), (
                int(view["byteStride"]) if view.get("byteStride") else None)
        buf = int(view.get("buffer", -1))
        if not (0 <= buf < len(self.buffers)):
            raise self.error(f"buffer {buf} does not exist", f"bufferViews[{index}]")
        start = int(view.get("byteOffset", 0))
        length = int(view["byteLength"])
        data = self.buffers[buf]
        if start < 0 or length < 0 or start + length > len(data):
            raise GltfFormatError(f"bufferView {index} runs past its buffer", file=self.name,
                                  section=f"bufferViews[{index}]", offset=start)
        stride = view.get("byteStride")
        if stride is not None:
            # The specification's range; a negative stride would read before the buffer.
            if not isinstance(stride, int) or isinstance(stride, bool) or not 4 <= stride <= 252 \
                    or stride % 4:
                raise self.error(f"byteStride {stride!r} is not a multiple of 4 in 4–252",
                                 f"bufferViews[{index}]")
        return data[start:start + length], int(stride) if stride else None

    def _meshopt_view(self, index: int, ext: dict[str, Any]) -> bytes:
        """A meshopt-compressed bufferView's bytes, decoded once."""
        if index not in self._decoded_views:
            from ..meshopt import decode_view

            section = f"bufferViews[{index}]"
            try:
                buf = int(ext["buffer"])
                if not (0 <= buf < len(self.buffers)):
                    raise ValueError(f"buffer {buf} does not exist")
                data = decode_view(ext, self.buffers[buf])
                if len(data) < int(self.items("bufferViews")[index]["byteLength"]):
                    raise ValueError("decoded data shorter than the bufferView")
            except (KeyError, TypeError, ValueError) as exc:
                raise self.error(f"bad meshopt data ({exc})", section) from exc
            self._decoded_views[index] = data
        return self._decoded_views[index]

    def accessor(self, index: int) -> np.ndarray:
        """Accessor values as (count, width) (SCALAR: (count,)); normalised integers
        become floats in [0, 1] / [-1, 1]; sparse substitutions applied."""
        if index in self._cache:
            return self._cache[index]
        accessors = self.items("accessors")
        if not (0 <= int(index) < len(accessors)):
            raise self.error(f"accessor {index} does not exist", "accessors")
        section = f"accessors[{index}]"
        acc = accessors[index]
        try:
            dtype = np.dtype(DTYPE_OF_COMPONENT[int(acc["componentType"])]).newbyteorder("<")
            width = WIDTH_OF_TYPE[acc["type"]]
            count = int(acc["count"])
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            raise self.error(f"bad accessor ({exc})", section) from exc
        if count < 0:
            raise self.error(f"accessor count {count} is negative", section)
        if "bufferView" in acc:
            data, stride = self.view_bytes(int(acc["bufferView"]))
            offset = int(acc.get("byteOffset", 0))
            elem = dtype.itemsize * width
            if offset < 0 or offset % dtype.itemsize:
                raise self.error(f"accessor byteOffset {offset} is negative or not a multiple "
                                 f"of its component size", section)
            if stride is not None and stride < elem:
                raise self.error(f"byteStride {stride} is smaller than the element size {elem}",
                                 section)
            stride = stride or elem
            need = offset + stride * (count - 1) + elem if count else 0
            if need > len(data):
                raise GltfFormatError("accessor runs past its bufferView", file=self.name,
                                      section=section, offset=offset)
            raw = np.frombuffer(data, dtype=np.uint8, count=need - offset, offset=offset) \
                if count else np.zeros(0, np.uint8)
            if count:
                rows = np.lib.stride_tricks.as_strided(
                    raw, shape=(count, elem), strides=(stride, 1))
                values = np.ascontiguousarray(rows).view(dtype).reshape(count, width)
            else:
                values = np.zeros((0, width), dtype)
        else:  # no data: the count alone decides the memory taken
            limits.current().check("max_elements", count * width,
                                   "elements of an accessor without bufferView",
                                   file=self.name, section=section)
            values = np.zeros((count, width), dtype)
        values = values.copy()
        sparse = acc.get("sparse")
        if sparse:
            n = int(sparse["count"])
            idx_acc = sparse["indices"]
            idx_dtype = np.dtype(DTYPE_OF_COMPONENT[int(idx_acc["componentType"])])
            idx_data, _ = self.view_bytes(int(idx_acc["bufferView"]))
            idx = np.frombuffer(idx_data, idx_dtype.newbyteorder("<"), count=n,
                                offset=int(idx_acc.get("byteOffset", 0))).astype(np.int64)
            val_data, _ = self.view_bytes(int(sparse["values"]["bufferView"]))
            vals = np.frombuffer(val_data, dtype, count=n * width,
                                 offset=int(sparse["values"].get("byteOffset", 0)))
            if idx.size and (idx.min() < 0 or idx.max() >= count):
                raise self.error("sparse index out of range", section)
            values[idx] = vals.reshape(n, width)
        out: np.ndarray = values
        if acc.get("normalized") and dtype in _NORMALIZED_SCALE:
            out = np.maximum(values.astype(np.float64) / _NORMALIZED_SCALE[dtype], -1.0)
        elif dtype.kind == "f":
            out = values.astype(np.float64)
        else:
            out = values.astype(np.int64)
        if width == 1:
            out = out.reshape(count)
        self._cache[index] = out
        return out

    def image_bytes(self, index: int) -> tuple[bytes | None, str | None]:
        """An image's bytes (embedded) or ``None`` with its external uri."""
        img = self.items("images")[index]
        if "bufferView" in img:
            return self.view_bytes(int(img["bufferView"]))[0], None
        uri = img.get("uri")
        if isinstance(uri, str) and uri.startswith("data:"):
            return _data_uri(uri, self.name), None
        return None, uri


def _data_uri(uri: str, name: str) -> bytes:
    """A data uri's bytes: octet-stream base64 (what buffers hold) through pygltflib,
    other media types and percent-encoded payloads here."""
    from pygltflib import DATA_URI_HEADER, GLTF2

    head, _, payload = uri.partition(",")
    try:
        if uri.startswith(DATA_URI_HEADER):
            return GLTF2.decode_data_uri(uri)
        if head.endswith(";base64"):
            return base64.b64decode(payload, validate=False)
        return urllib.parse.unquote_to_bytes(payload)
    except ValueError as exc:
        raise GltfFormatError(f"bad data uri ({exc})", file=name, section="buffers") from exc


def parse_gltf(source: Path | bytes, base_dir: Path | None,
               policy: Confinement | None = None) -> GltfFile:
    """Parse a .glb or .gltf (path) or GLB/JSON bytes, loading every buffer.

    External buffers are read only where ``policy`` allows (default: ``base_dir``, the
    file's folder); a refused one is an :class:`~mm3d2x.report.InputError`."""
    if isinstance(source, (bytes, bytearray, memoryview)):
        data, name = bytes(source), "<bytes>"
    else:
        path = Path(source)
        name = str(path)
        if base_dir is None:
            base_dir = path.parent
        data = read_input_file(path, policy.max_file_size if policy else DEFAULT_MAX_FILE_SIZE)
    if policy is None:
        policy = Confinement.build(base_dir)
    if data[:4] == b"glTF":
        tree, bin_chunk = _parse_glb(data, name)
    else:
        tree, bin_chunk = _parse_json(data, name), None
    if not isinstance(tree, dict) or not isinstance(tree.get("asset"), dict):
        raise GltfFormatError("not a glTF asset (no asset object)", file=name, section="asset")
    model = _document_model(tree, name)
    version = str(model.asset.version or "")
    if not version.startswith("2."):
        raise GltfFormatError(f"glTF version {version!r} is not supported (2.x only)",
                              file=name, section="asset")
    required = set(model.extensionsRequired or [])
    blocking = sorted(required & _GEOMETRY_EXTENSIONS)
    if blocking:
        raise GltfFormatError("requires extension(s) this reader cannot decode: "
                              + ", ".join(blocking) + " (decompress it first, e.g. "
                              "gltf-transform copy IN OUT)", file=name,
                              section="extensionsRequired")
    for extension, (module, extra) in _DECODERS.items():
        if extension in required and not _has_module(module):
            raise GltfFormatError(f"requires {extension}, which needs {module}: pip install "
                                  f"'mm3d2x[{extra}]'", file=name, section="extensionsRequired")
    buffers = []
    files: list[Path] = []
    for i, buf in enumerate(model.buffers):
        uri = buf.uri
        fallback = ((buf.extensions or {}).get(_MESHOPT) or {}).get("fallback")
        if fallback and uri is None and _has_module("meshopt"):
            buffers.append(b"")  # a placeholder: its views are decoded from another buffer
            continue
        if uri is None:
            if bin_chunk is None:
                raise GltfFormatError("buffer without uri but no BIN chunk", file=name,
                                      section=f"buffers[{i}]")
            buffers.append(bin_chunk)
        elif not isinstance(uri, str):
            raise GltfFormatError(f"buffer uri {uri!r} is not a string", file=name,
                                  section=f"buffers[{i}]")
        elif uri.startswith("data:"):
            buffers.append(_data_uri(uri, name))
        else:
            found, data = _external_buffer(str(uri), base_dir, policy, name, i)
            files.append(found)
            buffers.append(data)
        if len(buffers[-1]) < _byte_length(buf.byteLength, name, i):
            raise GltfFormatError("buffer shorter than its byteLength", file=name,
                                  section=f"buffers[{i}]")
    doc = GltfFile(tree, buffers, name, base_dir, model)
    doc.policy = policy
    doc.files = files
    if _DRACO in (model.extensionsUsed or []):
        _decode_draco(doc)
    return doc


def _document_model(tree: dict[str, Any], name: str) -> GLTF2:
    """pygltflib's model of an already parsed tree (it never sees a path, so it cannot
    resolve a uri); a tree its decoder cannot take is a format error."""
    import warnings

    from pygltflib import GLTF2

    try:
        with warnings.catch_warnings():
            # Absent optional members are filled with None, which it warns about.
            warnings.simplefilter("ignore", RuntimeWarning)
            model = GLTF2.from_dict(tree, infer_missing=True)
        if not isinstance(model.buffers, list) or not all(hasattr(b, "uri")
                                                          for b in model.buffers):
            raise TypeError("buffers is not an array of objects")
    except (AttributeError, KeyError, TypeError, ValueError, RecursionError) as exc:
        raise GltfFormatError(f"not a glTF document ({exc})", file=name,
                              section="json") from None
    return model


def _byte_length(value: Any, name: str, index: int) -> int:
    try:
        return int(value or 0)
    except (TypeError, ValueError, OverflowError):
        raise GltfFormatError(f"byteLength {value!r} is not a number", file=name,
                              section=f"buffers[{index}]") from None


def decoded_extensions() -> set[str]:
    """The geometry-storage extensions this reader interprets here (the compressed ones
    only when their decoder is installed)."""
    return {"KHR_mesh_quantization"} | {ext for ext, (module, _extra) in _DECODERS.items()
                                        if _has_module(module)}


def _has_module(name: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(name) is not None


def _decode_draco(doc: GltfFile) -> None:
    """Decode every Draco-compressed primitive into the accessor cache, as the
    extension says: its accessors take the decoded data, not their bufferViews."""
    try:
        from ..draco import decode_primitive
    except ImportError:  # pragma: no cover - the module itself always imports
        return
    accessors = doc.items("accessors")
    for mi, mesh in enumerate(doc.items("meshes")):
        for pi, prim in enumerate(mesh.get("primitives", []) if isinstance(mesh, dict) else []):
            ext = (prim.get("extensions") or {}).get(_DRACO) if isinstance(prim, dict) else None
            if not isinstance(ext, dict):
                continue
            section = f"meshes[{mi}].primitives[{pi}]"
            try:
                data, _stride = doc.view_bytes(int(ext["bufferView"]))
                ids = {str(k): int(v) for k, v in dict(ext.get("attributes", {})).items()}
                attrs = prim.get("attributes", {})
                decoded, triangles = decode_primitive(data, ids)
            except ImportError:
                return  # not required and no decoder: the uncompressed fallback is read
            except (KeyError, TypeError, ValueError) as exc:
                raise doc.error(f"bad Draco data ({exc})", section) from exc
            try:
                _fill_decoded(doc, accessors, attrs, prim, decoded, triangles, section)
            except (KeyError, TypeError, ValueError, IndexError) as exc:
                raise doc.error(f"bad Draco primitive ({exc})", section) from exc


def _fill_decoded(doc: GltfFile, accessors: list[dict[str, Any]], attrs: dict[str, Any],
                  prim: dict[str, Any], decoded: dict[str, np.ndarray],
                  triangles: np.ndarray, section: str) -> None:
    """Put one primitive's decoded attributes and triangles into the accessor cache,
    each checked against its accessor's count."""
    for name, values in decoded.items():
        if name in attrs:
            acc = accessors[int(attrs[name])]
            if values.shape[0] != int(acc.get("count", -1)):
                raise doc.error(f"Draco data holds {values.shape[0]} {name} values, "
                                f"its accessor {acc.get('count')}", section)
            doc._cache[int(attrs[name])] = _decoded_values(acc, values)
    if "indices" in prim:
        if triangles.size != int(accessors[int(prim["indices"])].get("count", -1)):
            raise doc.error("Draco triangles do not match their accessor's count", section)
        doc._cache[int(prim["indices"])] = triangles.reshape(-1)


def _decoded_values(acc: dict[str, Any], values: np.ndarray) -> np.ndarray:
    """Decoded Draco values as :meth:`GltfFile.accessor` returns them."""
    dtype = np.dtype(DTYPE_OF_COMPONENT.get(int(acc.get("componentType", 5126)), np.float32))
    if values.dtype.kind == "f":
        out = values.astype(np.float64)
    elif acc.get("normalized") and dtype in _NORMALIZED_SCALE:
        out = np.maximum(values.astype(np.float64) / _NORMALIZED_SCALE[dtype], -1.0)
    else:
        out = values.astype(np.int64)
    return out.reshape(-1) if out.shape[1] == 1 else out


def _external_buffer(uri: str, base_dir: Path | None, policy: Confinement, name: str,
                     index: int) -> tuple[Path, bytes]:
    """A buffer's file, opened only inside the confinement."""
    section = f"buffers[{index}]"
    stored = urllib.parse.unquote(uri)
    if is_url(stored):
        raise InputError(policy.url_refusal(stored).reason, file=name, section=section)
    parts = split_stored_path(stored)
    if stored.startswith(("/", "\\")):
        found, refused = policy.locate_absolute(stored)
    else:
        found, refused = policy.locate(base_dir, parts)
    if found is None:
        why = refused.reason if refused is not None else f"buffer file {stored!r} not found"
        raise InputError(why, file=name, section=section)
    try:
        return found, policy.read_bytes(found, stored)
    except MM3DError as exc:
        raise InputError(exc.reason, file=name, section=section) from None


def _parse_json(data: bytes, name: str) -> Any:
    try:
        return json.loads(data.decode("utf-8-sig"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        offset = getattr(exc, "pos", None)
        raise GltfFormatError(f"not glTF JSON ({exc})", file=name, section="json",
                              offset=offset) from exc
    except RecursionError:
        raise GltfFormatError("JSON nested too deeply", file=name, section="json") from None


def _parse_glb(data: bytes, name: str) -> tuple[Any, bytes | None]:
    if len(data) < 20:
        raise GltfFormatError("GLB shorter than its header", file=name, section="header")
    _magic, version, length = struct.unpack_from("<III", data, 0)
    if version != 2:
        raise GltfFormatError(f"GLB version {version} is not supported", file=name,
                              section="header", offset=4)
    if length > len(data):
        raise GltfFormatError("GLB truncated", file=name, section="header", offset=8)
    pos, tree, bin_chunk = 12, None, None
    while pos + 8 <= length:
        size, kind = struct.unpack_from("<II", data, pos)
        body = data[pos + 8:pos + 8 + size]
        if len(body) < size:
            raise GltfFormatError("GLB chunk truncated", file=name, section="chunk", offset=pos)
        if kind == 0x4E4F534A and tree is None:
            tree = _parse_json(body, name)
        elif kind == 0x004E4942 and bin_chunk is None:
            bin_chunk = body
        pos += 8 + size
    if tree is None:
        raise GltfFormatError("GLB has no JSON chunk", file=name, section="chunk", offset=12)
    return tree, bin_chunk
