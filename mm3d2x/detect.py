"""Which format a file holds, from its first bytes: the content decides before the name.

MM3D files start with ``MISFIT3D`` or ``MM3D2020``, GLB with ``glTF``, glTF JSON with
``{`` (after an optional byte-order mark and white space), USD text with ``#usda``,
USD crate files with ``PXR-USDC`` and usdz packages are zip archives (``PK\\x03\\x04``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

#: Bytes read to recognise a format.
HEAD_SIZE = 64


@dataclass(frozen=True)
class ContentFormat:
    """A recognised content type: its name for messages and the extensions that hold it."""

    name: str
    extensions: tuple[str, ...]

    @property
    def extension(self) -> str:
        """The extension whose backend reads this content."""
        return self.extensions[0]


MM3D = ContentFormat("MM3D", (".mm3d",))
GLB = ContentFormat("binary glTF (GLB)", (".glb", ".gltf"))
GLTF_JSON = ContentFormat("glTF JSON", (".gltf", ".glb"))
USDA = ContentFormat("USD text (usda)", (".usda", ".usd"))
USDC = ContentFormat("USD crate (usdc)", (".usdc", ".usd"))
USDZ = ContentFormat("USD package (usdz)", (".usdz",))
USD_FORMATS = (USDA, USDC, USDZ)


def sniff(head: bytes) -> ContentFormat | None:
    """The format the first bytes of a file announce, or ``None`` when unrecognised."""
    if head.startswith((b"MISFIT3D", b"MM3D2020")):
        return MM3D
    if head.startswith(b"glTF"):
        return GLB
    if head.startswith(b"PXR-USDC"):
        return USDC
    if head.startswith(b"#usda"):
        return USDA
    if head.startswith(b"PK\x03\x04"):
        return USDZ
    text = head[3:] if head.startswith(b"\xef\xbb\xbf") else head
    if text.lstrip(b" \t\r\n").startswith(b"{"):
        return GLTF_JSON
    return None


def sniff_file(path: Path) -> ContentFormat | None:
    """:func:`sniff` of a file's first bytes (``None`` when it cannot be opened: the
    reader then reports why)."""
    try:
        with open(path, "rb") as handle:
            return sniff(handle.read(HEAD_SIZE))
    except OSError:
        return None
