"""Bundles for workers that do not see the client's files: the input and every file it
resolves (textures, glTF buffers and images, USD layers and assets), each confined to
the input's folder or a ``texture_dir``; anything else stays behind, so the worker
reports it missing exactly as a local run that may not read it would."""

from __future__ import annotations

import json
import struct
import urllib.parse
from pathlib import Path
from typing import Any

from .task import Bundle, sha256_file

TEXTURE_DIRS = "_texture_dirs"


def _gltf_uris(source: Path) -> list[str]:
    data = source.read_bytes()
    if source.suffix.lower() == ".glb":
        if len(data) < 20 or data[:4] != b"glTF":
            return []
        length, kind = struct.unpack_from("<II", data, 12)
        if kind != 0x4E4F534A:
            return []
        data = data[20:20 + length]
    try:
        doc = json.loads(data)
    except (ValueError, UnicodeDecodeError):
        return []
    if not isinstance(doc, dict):
        return []
    uris = []
    for key in ("buffers", "images"):
        for item in doc.get(key) or []:
            uri = item.get("uri") if isinstance(item, dict) else None
            if isinstance(uri, str) and not uri.startswith("data:") and "://" not in uri:
                uris.append(urllib.parse.unquote(uri))
    return uris


def _referenced(source: Path, options: dict[str, Any]) -> list[Path]:
    """Files the reader of ``source`` would open besides the input itself."""
    ext = source.suffix.lower()
    if ext in (".gltf", ".glb"):
        return [source.parent / uri for uri in _gltf_uris(source)]
    if ext in (".usd", ".usda", ".usdc"):
        from pxr import UsdUtils

        layers, assets, _unresolved = UsdUtils.ComputeAllDependencies(str(source))
        return [Path(layer.realPath) for layer in layers if layer.realPath] + \
            [Path(a) for a in assets]
    if ext == ".mm3d":
        from ..convert import read_scene
        from ..options import Options
        from ..report import Report

        scene = read_scene(source, options=Options.from_kwargs(**options).for_reading(),
                           report=Report())
        return [Path(t.resolved) for t in scene.textures if t.resolved is not None]
    return []  # .usdz carries everything inside itself


def _inside(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def bundle_for(source: Path, options: dict[str, Any]) -> tuple[Bundle, dict[str, str]]:
    """The bundle of ``source`` and the client-side files it carries with their SHA-256
    (what the manifest records as the input's resolved files)."""
    source = Path(source)
    root = source.parent.resolve()
    texture_dirs = [Path(d).resolve() for d in options.get("texture_dir") or []]
    try:
        files = {source.name: source.read_bytes()}
    except OSError:  # the worker then fails this input with "cannot read"
        return Bundle({}, source.name), {}
    carried: dict[str, str] = {}
    try:
        referenced = _referenced(source, options)
    except Exception:  # a bad input fails on the worker, with the reader's own error
        referenced = []
    for path in referenced:
        try:
            real = path.resolve()
        except OSError:
            continue
        if real == source.resolve() or not real.is_file():
            continue
        if _inside(real, root):
            rel = real.relative_to(root).as_posix()
        else:
            index = next((i for i, d in enumerate(texture_dirs) if _inside(real, d)), None)
            if index is None:
                continue  # outside what the model may read: not shipped
            rel = f"{TEXTURE_DIRS}/{index}/{real.relative_to(texture_dirs[index]).as_posix()}"
        if rel not in files:
            files[rel] = real.read_bytes()
            carried[str(real)] = sha256_file(real)
    dirs = tuple(f"{TEXTURE_DIRS}/{i}" for i in range(len(texture_dirs)))
    return Bundle(files, source.name, dirs), carried
