"""Export images: PNG/JPEG pass through byte for byte, other formats become PNG with
the same pixels; transparency is detected from the pixels; errors are ImageErrors."""

from __future__ import annotations

import io
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_SAMPLES, shared_file
from PIL import Image

from mm3d2x.images import ExportImage, ImageError, load_export_image
from mm3d2x.report import FormatError, MM3DError


def _sample(folder: str, name: str) -> Path:
    return shared_file(SHARED_SAMPLES / folder / name)


def _pixels(data: bytes) -> np.ndarray:
    with Image.open(io.BytesIO(data)) as img:
        return np.asarray(img.convert("RGBA"))


@pytest.mark.parametrize("folder,name,mime", [
    ("ms3d_bird", "Bird_Skin.png", "image/png"),
    ("obj_spider", "SpiderTex.jpg", "image/jpeg"),
    ("md3_teleporter", "telepad.jpg", "image/jpeg"),
])
def test_png_and_jpeg_pass_through_unchanged(folder: str, name: str, mime: str) -> None:
    path = _sample(folder, name)
    img = load_export_image(path)
    assert img.data == path.read_bytes()
    assert img.mime_type == mime
    assert img.suffix == (".png" if mime == "image/png" else ".jpg")
    with Image.open(path) as ref:
        assert (img.width, img.height) == ref.size


@pytest.mark.parametrize("folder,name,alpha", [
    ("md3_teleporter", "telepadparts.tga", True),
    ("mm3d_model_equal_test", "test_rgba_uncomp.tga", True),
    ("mm3d_model_equal_test", "test_rgb_comp.tga", False),
    ("md2_faerie", "faerie2.bmp", False),
])
def test_other_formats_become_png_with_identical_pixels(folder: str, name: str,
                                                        alpha: bool) -> None:
    path = _sample(folder, name)
    img = load_export_image(path)
    assert img.mime_type == "image/png" and img.suffix == ".png"
    assert img.data.startswith(b"\x89PNG\r\n\x1a\n")
    with Image.open(path) as ref:
        expected = np.asarray(ref.convert("RGBA"))
        assert (img.width, img.height) == ref.size
    np.testing.assert_array_equal(_pixels(img.data), expected)
    assert img.has_alpha_channel is alpha
    # Transparency is what the pixels say, not what the header says.
    assert img.has_transparency == bool((expected[..., 3] < 255).any())


def test_alpha_channel_without_transparency(tmp_path: Path) -> None:
    opaque = tmp_path / "opaque.tga"
    Image.new("RGBA", (4, 2), (10, 20, 30, 255)).save(opaque)
    img = load_export_image(opaque)
    assert img.has_alpha_channel and not img.has_transparency
    seethrough = tmp_path / "half.png"
    pixels = np.full((2, 3, 4), 200, np.uint8)
    pixels[1, 2, 3] = 254
    Image.fromarray(pixels, "RGBA").save(seethrough)
    img = load_export_image(seethrough)
    assert img.has_alpha_channel and img.has_transparency
    assert img.data == seethrough.read_bytes()


def test_conversion_is_deterministic_and_cached(tmp_path: Path) -> None:
    src = _sample("md2_faerie", "faerie2.bmp")
    a, b = tmp_path / "a.bmp", tmp_path / "b.bmp"
    shutil.copy(src, a)
    shutil.copy(src, b)
    first = load_export_image(a)
    assert load_export_image(a) is first  # same file, same mtime/size: cached
    assert load_export_image(b).data == first.data  # same pixels, same bytes


def test_cache_notices_a_changed_file(tmp_path: Path) -> None:
    path = tmp_path / "t.tga"
    Image.new("RGB", (2, 2), (1, 2, 3)).save(path)
    before = load_export_image(path)
    Image.new("RGBA", (3, 3), (1, 2, 3, 0)).save(path)
    after = load_export_image(path)
    assert (after.width, after.has_transparency) == (3, True)
    assert before.width == 2


def test_unreadable_images_raise_image_error(tmp_path: Path) -> None:
    bad = tmp_path / "broken.tga"
    bad.write_bytes(b"this is not an image at all")
    with pytest.raises(ImageError) as info:
        load_export_image(bad)
    assert isinstance(info.value, FormatError) and isinstance(info.value, MM3DError)
    assert str(bad) in str(info.value)
    with pytest.raises(ImageError):
        load_export_image(tmp_path / "missing.png")
    truncated = tmp_path / "cut.png"
    truncated.write_bytes(_sample("ms3d_bird", "Bird_Skin.png").read_bytes()[:200])
    with pytest.raises(ImageError):
        load_export_image(truncated)


def test_export_image_is_frozen() -> None:
    img = ExportImage(b"", "image/png", ".png", False, False, 1, 1)
    with pytest.raises(AttributeError):
        img.width = 2  # type: ignore[misc]
