"""Name sanitising and de-duplication shared by the glTF and USD backends.

Scene names keep their original text (they may be empty, repeat, or hold characters
a target format or its tools mishandle); each backend maps them to names it can use
and keeps the original elsewhere (glTF extras, USD customData).
"""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .scene import Clip

#: Characters animation-binding paths of common glTF tools treat as separators.
_GLTF_UNSAFE = re.compile(r"[\x00-\x1f\x7f\[\]\.:/\\]")
_USD_INVALID = re.compile(r"[^A-Za-z0-9_]")
_FILE_UNSAFE = re.compile(r'[\x00-\x1f\x7f<>:"/\\|?*%#\s]')
_WINDOWS_RESERVED = {"con", "prn", "aux", "nul"} | {f"com{i}" for i in range(1, 10)} | {
    f"lpt{i}" for i in range(1, 10)
}


def gltf_safe_name(name: str, fallback: str = "unnamed") -> str:
    """A glTF node/object name: control characters and ``[ ] . : / \\`` (separators in
    animation-binding paths) become ``_``; surrounding blanks are stripped; an empty
    result becomes ``fallback``."""
    text = _GLTF_UNSAFE.sub("_", unicodedata.normalize("NFC", name).strip())
    return text or fallback


def usd_identifier(name: str, fallback: str = "_") -> str:
    """A valid USD prim identifier ``[A-Za-z_][A-Za-z0-9_]*``: other characters become
    ``_``, a leading digit gets a ``_`` prefix, an empty name becomes ``fallback``."""
    # Transliterate accented letters (é → e); anything else non-ASCII becomes "_".
    folded = "".join(
        unicodedata.normalize("NFKD", ch).encode("ascii", "ignore").decode() or "_"
        for ch in name
    )
    text = _USD_INVALID.sub("_", folded)
    if not text:
        return fallback
    if text[0].isdigit():
        text = "_" + text
    return text


def file_safe_name(name: str, fallback: str = "file") -> str:
    """A portable file name: separators, wildcards, blanks, ``%`` and ``#`` become
    ``_``; no leading dot; reserved Windows device names get a ``_`` prefix."""
    text = _FILE_UNSAFE.sub("_", unicodedata.normalize("NFC", name)).strip("._ ") or fallback
    stem = text.split(".", 1)[0].lower()
    if stem in _WINDOWS_RESERVED:
        text = "_" + text
    return text


def unique_names(names: Iterable[str], sanitize: Callable[[str], str]) -> list[str]:
    """Sanitise every name and make the results unique (case-sensitively).

    The first holder of a name keeps it; later ones get ``_1``, ``_2``… (skipping
    suffixes another name already uses), so results are stable for a given input order.
    """
    cleaned = [sanitize(n) for n in names]
    taken = set(cleaned)
    seen: set[str] = set()
    counters: dict[str, int] = {}
    out: list[str] = []
    for name in cleaned:
        if name not in seen:
            seen.add(name)
            out.append(name)
            continue
        k = counters.get(name, 0)
        while True:
            k += 1
            candidate = f"{name}_{k}"
            if candidate not in taken and candidate not in seen:
                break
        counters[name] = k
        seen.add(candidate)
        taken.add(candidate)
        out.append(candidate)
    return out


def unique_file_names(names: Iterable[str]) -> list[str]:
    """File names made safe and unique case-insensitively (for case-folding file
    systems), keeping each name's extension after the ``_k`` suffix."""
    cleaned = [file_safe_name(n) for n in names]
    seen: set[str] = set()
    out: list[str] = []
    for name in cleaned:
        stem, dot, ext = name.rpartition(".")
        if not dot:
            stem, ext = name, ""
        candidate, k = name, 0
        while candidate.casefold() in seen:
            k += 1
            candidate = f"{stem}_{k}{dot}{ext}"
        seen.add(candidate.casefold())
        out.append(candidate)
    return out


def unique_clip_names(clips: list[tuple[str, Clip]]) -> dict[str, str]:
    """Clip id → a name unique among the clips (glTF animation names, one file per
    clip), since players look clips up by name. In scene order (skeletal clips first)
    a clip keeps its name unless an earlier one has it; then it gets ``_frame`` (a frame
    clip) or ``_2``, ``_3``… until the name is no clip's. Backends keep the original
    name beside it."""
    taken = {clip.name for _, clip in clips}
    used: set[str] = set()
    out: dict[str, str] = {}
    for cid, clip in clips:
        name = clip.name
        if name in used:
            stem = f"{name}_frame" if clip.kind == "frame" else name
            candidate, k = stem, 1
            while candidate in used or candidate in taken:  # never another clip's name
                k += 1
                candidate = f"{stem}_{k}"
            name = candidate
        used.add(name)
        out[cid] = name
    return out
