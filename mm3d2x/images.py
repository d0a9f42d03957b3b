"""Texture images prepared for export: PNG and JPEG files pass through byte for byte,
every other format Pillow reads (TGA, PCX, BMP, …) is re-encoded once as PNG.

Both the glTF and the USD backend embed or copy what :func:`texture_image` returns: the
texture's file on disk (:func:`load_export_image`) or, for images the source carried
inside itself, its bytes (:func:`export_image_from_bytes`).
"""

from __future__ import annotations

import io
import threading
import warnings
from dataclasses import dataclass
from pathlib import Path

from . import limits
from .confine import DEFAULT_MAX_FILE_SIZE, read_regular_file
from .report import FormatError, MM3DError
from .scene import Texture

_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_JPEG_MAGIC = b"\xff\xd8\xff"


class ImageError(FormatError):
    """A texture image that cannot be read or converted."""

    code = "bad-image"


@dataclass(frozen=True)
class ExportImage:
    """An image ready to embed: encoded bytes plus what renderers need to know."""

    data: bytes
    mime_type: str  # "image/png" | "image/jpeg"
    suffix: str  # ".png" | ".jpg"
    has_alpha_channel: bool
    #: Some pixel has alpha < 255 (what makes the program draw it blended).
    has_transparency: bool
    width: int
    height: int


_cache: dict[tuple[str, int, int], ExportImage] = {}
_bytes_cache: dict[str, ExportImage] = {}
_cache_lock = threading.Lock()


def load_export_image(path: Path, max_size: int = DEFAULT_MAX_FILE_SIZE) -> ExportImage:
    """The export form of an image file (cached by resolved path, mtime and size);
    regular files of at most ``max_size`` bytes only.

    Raises :class:`ImageError` when the file cannot be read or decoded.
    """
    path = Path(path)
    try:
        resolved = path.resolve()
        st = resolved.stat()
    except OSError as exc:
        raise ImageError(f"cannot read image: {exc.strerror or exc}", file=str(path)) from exc
    key = (str(resolved), st.st_mtime_ns, st.st_size)
    with _cache_lock:
        hit = _cache.get(key)
    if hit is not None:
        return hit
    try:
        raw = read_regular_file(resolved, max_size)
    except MM3DError as exc:
        raise ImageError(f"cannot read image: {exc.reason}", file=str(path)) from exc
    image = _convert(raw, str(path))
    with _cache_lock:
        _cache[key] = image
    return image


def export_image_from_bytes(data: bytes, name: str) -> ExportImage:
    """The export form of encoded image bytes (cached by content hash); ``name`` only
    names the image in diagnostics.

    Raises :class:`ImageError` when the bytes cannot be decoded.
    """
    import hashlib

    raw = bytes(data)
    key = hashlib.sha256(raw).hexdigest()
    with _cache_lock:
        hit = _bytes_cache.get(key)
    if hit is not None:
        return hit
    image = _convert(raw, name)
    with _cache_lock:
        _bytes_cache[key] = image
    return image


def texture_image(texture: Texture) -> ExportImage | None:
    """The export form of a scene texture: its file on disk when there is one, else the
    bytes the source carried; ``None`` when it has neither.

    Raises :class:`ImageError` when what there is cannot be decoded (a broken file
    falls back to carried bytes when the texture has them).
    """
    resolved = Path(texture.resolved) if texture.resolved is not None else None
    if resolved is not None and resolved.is_file():
        try:
            return load_export_image(resolved)
        except ImageError:
            if texture.data is None:
                raise
    if texture.data is not None:
        return export_image_from_bytes(texture.data, texture.path or "<embedded image>")
    return None


def _convert(raw: bytes, name: str) -> ExportImage:
    from PIL import Image, UnidentifiedImageError

    try:
        # Opening reads the header only; pixels are decoded only when the header
        # says the image can hold alpha (to find out whether some pixel is < 255) or
        # when it must be re-encoded.
        with warnings.catch_warnings(), _open_image(raw, name) as img:
            # The header's size decides before any decoding (Pillow's own check only
            # warns below twice its limit; ours is the user's --max-image-pixels).
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            width, height = img.size
            limits.current().check("max_image_pixels", width * height,
                                   f"the image's pixel count ({width}×{height})", file=name)
            has_channel = _has_alpha_channel(img)
            if not has_channel and img.format in ("PNG", "JPEG"):
                _check_intact(img, raw)
            transparent = has_channel and _has_transparency(img)
            if raw.startswith(_PNG_MAGIC) and img.format == "PNG":
                return ExportImage(raw, "image/png", ".png", has_channel, transparent,
                                   width, height)
            if raw.startswith(_JPEG_MAGIC) and img.format == "JPEG":
                return ExportImage(raw, "image/jpeg", ".jpg", False, False, width, height)
            data = _encode_png(img, has_channel)
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError, EOFError) as exc:
        raise ImageError(f"cannot decode image: {exc}", file=name) from exc
    except Image.DecompressionBombError as exc:
        raise ImageError(f"image too large: {exc}", file=name) from exc
    except limits.LimitError as exc:
        raise ImageError(exc.reason, file=name) from None
    return ExportImage(data, "image/png", ".png", has_channel, transparent, width, height)


def _open_image(raw: bytes, name: str):  # type: ignore[no-untyped-def]
    """Pillow's lazy image over ``raw``, through the one plugin its signature (or, for
    TGA, which has none, its name) points to: ``Image.open`` would first import the
    common plugins and, for any other format, all of them (tens of milliseconds)."""
    from PIL import Image, ImageFile

    plugin: type[ImageFile.ImageFile]
    if raw.startswith(_PNG_MAGIC):
        from PIL.PngImagePlugin import PngImageFile as plugin
    elif raw.startswith(_JPEG_MAGIC):
        from PIL.JpegImagePlugin import JpegImageFile as plugin
    elif raw.startswith(b"BM"):
        from PIL.BmpImagePlugin import BmpImageFile as plugin
    elif name.lower().endswith(".tga"):
        from PIL.TgaImagePlugin import TgaImageFile as plugin
    else:
        return Image.open(io.BytesIO(raw))
    try:
        return plugin(io.BytesIO(raw))
    except SyntaxError:  # not that format after all: let Pillow try every plugin
        return Image.open(io.BytesIO(raw))


def _check_intact(img, raw: bytes) -> None:  # type: ignore[no-untyped-def]
    """Refuse a cut or damaged PNG / JPEG that passes through undecoded: PNG chunks
    and their checksums are verified; a JPEG is decoded at its smallest scale (the
    whole compressed stream is read, an eighth of the pixels made)."""
    if img.format == "PNG":
        img.verify()
    else:
        img.draft(img.mode, (1, 1))
        img.load()


def _has_alpha_channel(img) -> bool:  # type: ignore[no-untyped-def]
    return "A" in img.getbands() or "transparency" in img.info or img.mode == "PA"


def _has_transparency(img) -> bool:  # type: ignore[no-untyped-def]
    alpha = img.convert("RGBA").getchannel("A")
    low, _high = alpha.getextrema()
    return bool(low < 255)


def _encode_png(img, keep_alpha: bool) -> bytes:  # type: ignore[no-untyped-def]
    # Normalise to modes every glTF/USD consumer decodes (8-bit L/LA/RGB/RGBA).
    if img.mode in ("1", "L", "LA", "RGB", "RGBA"):
        target = img if img.mode != "1" else img.convert("L")
    elif img.mode in ("I;16", "I", "F"):
        target = img.convert("L")
    else:
        target = img.convert("RGBA" if keep_alpha else "RGB")
    out = io.BytesIO()
    # No metadata chunks: identical input gives identical bytes. zlib level 3: a 512²
    # RGBA texture encodes in ~40 % of level 6's time for ~5 % more bytes.
    target.save(out, format="PNG", optimize=False, compress_level=3)
    return out.getvalue()
