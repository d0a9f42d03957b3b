"""Images carried inside the source (.glb buffers, data URIs, .usdz packages) survive
conversion: read into ``Texture.data``, embedded or written as files by every writer,
compared with what independent readers (pygltflib, zipfile, Pillow) find."""

from __future__ import annotations

import base64
import io
import json
import posixpath
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import foreign
from PIL import Image
from pxr import Usd, UsdShade
from test_gltf_roundtrip import GltfData
from test_gltf_writer import assert_valid
from test_usd_writer import validate as usd_validate
from test_usdz import arkit_violations, zip_violations

import mm3d2x
from mm3d2x import atomic, images
from mm3d2x.images import ImageError, export_image_from_bytes, texture_image
from mm3d2x.mm3d.read.reader import read_mm3d
from mm3d2x.mm3d.write.writer import encode_mm3d, write_mm3d
from mm3d2x.report import MM3DError, Report
from mm3d2x.scene import Scene, Texture


def pixels(data: bytes | Path) -> np.ndarray:
    """RGBA pixels of encoded image bytes or an image file."""
    source = io.BytesIO(data) if isinstance(data, bytes) else data
    with Image.open(source) as img:
        return np.asarray(img.convert("RGBA"))


def png_bytes(size: tuple[int, int] = (3, 2), fmt: str = "PNG", mode: str = "RGBA") -> bytes:
    img = Image.new(mode, size)
    values = np.arange(size[0] * size[1] * len(mode), dtype=np.uint8).reshape(
        size[1], size[0], len(mode)) * 7
    img = Image.fromarray(values if len(mode) > 1 else values[..., 0], mode)
    out = io.BytesIO()
    img.save(out, format=fmt)
    return out.getvalue()


@pytest.fixture(scope="module")
def fox() -> tuple[Scene, bytes]:
    """Fox.glb as read, and its image's bytes as pygltflib finds them."""
    path = foreign("Fox.glb")
    scene, _ = mm3d2x.read(path)
    data = GltfData(path)
    (image,) = data.g.images
    return scene, data.view(image.bufferView)


def _textured(scene: Scene) -> Texture:
    (tex,) = {scene.materials[i].texture for i in range(len(scene.materials))} - {None}
    return scene.textures[tex]


# -- images.py ------------------------------------------------------------------------


def test_png_and_jpeg_bytes_pass_through() -> None:
    png = png_bytes()
    jpg = png_bytes(fmt="JPEG", mode="RGB")
    assert export_image_from_bytes(png, "a.png").data == png
    img = export_image_from_bytes(jpg, "a.jpg")
    assert (img.data, img.mime_type, img.suffix) == (jpg, "image/jpeg", ".jpg")
    assert export_image_from_bytes(png, "other name") is export_image_from_bytes(png, "x")


def test_other_formats_become_png_with_the_same_pixels() -> None:
    bmp = png_bytes(fmt="BMP", mode="RGB")
    img = export_image_from_bytes(bmp, "a.bmp")
    assert img.data[:8] == b"\x89PNG\r\n\x1a\n" and img.suffix == ".png"
    assert np.array_equal(pixels(img.data), pixels(bmp))


def test_unreadable_bytes_raise_image_error() -> None:
    with pytest.raises(ImageError, match="broken.png"):
        export_image_from_bytes(b"\x89PNG\r\n\x1a\n not really", "broken.png")


def test_texture_image_prefers_the_file_then_the_bytes(tmp_path: Path) -> None:
    on_disk = png_bytes((2, 2))
    carried = png_bytes((4, 1))
    (tmp_path / "a.png").write_bytes(on_disk)
    assert texture_image(Texture("a.png", tmp_path / "a.png", carried)).data == on_disk
    assert texture_image(Texture("a.png", tmp_path / "gone.png", carried)).data == carried
    (tmp_path / "bad.png").write_bytes(b"junk")
    assert texture_image(Texture("a.png", tmp_path / "bad.png", carried)).data == carried
    assert texture_image(Texture("a.png")) is None
    with pytest.raises(ImageError):
        texture_image(Texture("a.png", tmp_path / "bad.png"))


# -- readers --------------------------------------------------------------------------


def test_glb_image_is_carried(fox: tuple[Scene, bytes]) -> None:
    scene, source = fox
    tex = _textured(scene)
    assert tex.resolved is None and tex.path.endswith(".png")
    assert tex.data == source
    assert np.array_equal(pixels(tex.data), pixels(source))


def test_data_uri_image_is_carried(tmp_path: Path) -> None:
    png = png_bytes()
    tree = json.loads((_write(tmp_path, _tiny_textured_scene(png), "a.gltf")).read_text())
    (img,) = tree["images"]
    (tmp_path / img["uri"]).unlink()  # only the data URI holds the image now
    img["uri"] = "data:image/png;base64," + base64.b64encode(png).decode()
    path = tmp_path / "b.gltf"
    path.write_text(json.dumps(tree))
    scene, report = mm3d2x.read(path)
    tex = _textured(scene)
    assert tex.data == png and tex.resolved is None
    assert not report.has("texture-missing")


def test_usdz_image_is_carried() -> None:
    path = foreign("CesiumMan_usdwg.usdz")
    scene, _ = mm3d2x.read(path)
    tex = _textured(scene)
    assert tex.resolved is None
    with zipfile.ZipFile(path) as zf:
        assert tex.data == zf.read(tex.path)


# -- writers --------------------------------------------------------------------------


@pytest.mark.external
def test_glb_to_gltf_writes_the_image_beside_it(fox: tuple[Scene, bytes], tmp_path: Path) -> None:
    scene, source = fox
    path = _write(tmp_path, scene, "fox.gltf")
    tree = json.loads(path.read_text())
    (img,) = tree["images"]
    assert np.array_equal(pixels(tmp_path / img["uri"]), pixels(source))
    assert tree["materials"][tree["meshes"][0]["primitives"][0]["material"]][
        "pbrMetallicRoughness"]["baseColorTexture"]["index"] == 0
    assert_valid(path)


@pytest.mark.parametrize("arkit", [False, True])
def test_glb_to_usdz_packs_the_image(fox: tuple[Scene, bytes], tmp_path: Path,
                                     arkit: bool) -> None:
    scene, source = fox
    path = tmp_path / "fox.usdz"
    mm3d2x.write(scene, path, arkit=arkit)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fox.usdz"]
    stage = Usd.Stage.Open(str(path))
    files = [UsdShade.Shader(p).GetInput("file").Get() for p in stage.Traverse()
             if p.IsA(UsdShade.Shader) and UsdShade.Shader(p).GetIdAttr().Get() == "UsdUVTexture"]
    assert len(files) == 1
    with zipfile.ZipFile(path) as zf:
        assert np.array_equal(pixels(zf.read(posixpath.normpath(files[0].path))), pixels(source))
    assert (arkit_violations(path) if arkit else zip_violations(path)) == []
    assert usd_validate(stage) == ([], [])


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_glb_to_usd_layer_copies_the_image(fox: tuple[Scene, bytes], tmp_path: Path,
                                           suffix: str) -> None:
    scene, source = fox
    path = tmp_path / ("fox" + suffix)
    mm3d2x.write(scene, path)
    stage = Usd.Stage.Open(str(path))
    (asset,) = [UsdShade.Shader(p).GetInput("file").Get() for p in stage.Traverse()
                if p.IsA(UsdShade.Shader) and UsdShade.Shader(p).GetIdAttr().Get() == "UsdUVTexture"]
    assert np.array_equal(pixels(Path(asset.resolvedPath)), pixels(source))


@pytest.mark.external
def test_usdz_to_glb_embeds_the_image(tmp_path: Path) -> None:
    src = foreign("CesiumMan_usdwg.usdz")
    scene, _ = mm3d2x.read(src)
    path = tmp_path / "man.glb"
    mm3d2x.write(scene, path)
    data = GltfData(path)
    (image,) = data.g.images
    with zipfile.ZipFile(src) as zf:
        inside = zf.read(_textured(scene).path)
    assert data.view(image.bufferView) == inside  # a JPEG is embedded as it is
    assert image.mimeType == "image/jpeg"
    assert_valid(path)


def test_glb_to_mm3d_writes_the_image_beside_it(fox: tuple[Scene, bytes], tmp_path: Path) -> None:
    scene, source = fox
    out = tmp_path / "out"
    out.mkdir()
    report = Report()
    write_mm3d(scene, out / "fox.mm3d", report)
    name = _textured(scene).path
    assert sorted(p.name for p in out.iterdir()) == sorted(["fox.mm3d", name])
    (entry,) = [e for e in report if e.code == "images-written-beside"]
    assert name in entry.message and entry.severity == "info"
    back = read_mm3d(out / "fox.mm3d", report=Report())
    tex = _textured(back)
    assert tex.path == ".\\" + name  # stored as the program stores paths
    assert tex.resolved is not None and tex.resolved.samefile(out / name)
    assert np.array_equal(pixels(tex.resolved), pixels(source))
    assert _textured(scene).data == source  # the input scene is left as it was


def test_mm3d_images_get_safe_unique_names(tmp_path: Path) -> None:
    bmp = png_bytes(fmt="BMP", mode="RGB")
    png = png_bytes((5, 5))
    other = png_bytes((1, 1))
    (tmp_path / "m.png").write_bytes(png)
    scene = _tiny_textured_scene(png, count=4)
    scene.textures = [
        Texture("sub/dir/skin*.bmp", None, bmp),
        Texture("SKIN_.png", None, png),  # the same name but for case
        Texture("m.png", tmp_path / "m.png", png),  # has a file: nothing written for it
        Texture("M.png", None, other),  # must not replace that file
    ]
    write_mm3d(scene, tmp_path / "m.mm3d", Report())
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["M_1.png", "SKIN__1.png", "m.mm3d", "m.png", "skin_.png"]
    back = read_mm3d(tmp_path / "m.mm3d", report=Report())
    assert [t.path for t in back.textures] == [
        ".\\skin_.png", ".\\SKIN__1.png", "m.png", ".\\M_1.png"]
    assert np.array_equal(pixels(tmp_path / "skin_.png"), pixels(bmp))  # BMP → PNG
    assert (tmp_path / "skin_.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "SKIN__1.png").read_bytes() == png
    assert (tmp_path / "m.png").read_bytes() == png
    assert (tmp_path / "M_1.png").read_bytes() == other
    assert all(t.resolved is not None for t in back.textures)


def test_mm3d_images_never_replace_other_files(fox: tuple[Scene, bytes], tmp_path: Path) -> None:
    scene, source = fox
    name = _textured(scene).path
    stem, suffix = name.rsplit(".", 1)
    (tmp_path / name).write_bytes(b"someone else's file")
    write_mm3d(scene, tmp_path / "a.mm3d", Report())
    assert (tmp_path / name).read_bytes() == b"someone else's file"
    moved = f"{stem}_1.{suffix}"
    assert (tmp_path / moved).read_bytes() == source
    assert _textured(read_mm3d(tmp_path / "a.mm3d", report=Report())).path == ".\\" + moved
    write_mm3d(scene, tmp_path / "b.mm3d", Report())  # the same bytes: that file is reused
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["a.mm3d", "b.mm3d", name, moved])


def test_mm3d_undecodable_image_keeps_only_its_path(tmp_path: Path) -> None:
    scene = _tiny_textured_scene(b"not an image")
    report = Report()
    write_mm3d(scene, tmp_path / "m.mm3d", report)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.mm3d"]
    assert report.has("texture-unreadable") and not report.has("images-written-beside")
    assert read_mm3d(tmp_path / "m.mm3d", report=Report()).textures[0].path == "skin.png"


def test_encode_mm3d_alone_keeps_the_path_text(fox: tuple[Scene, bytes], tmp_path: Path) -> None:
    scene, _ = fox
    back = read_mm3d(encode_mm3d(scene), report=Report())
    assert _textured(back).path == _textured(scene).path
    assert list(tmp_path.iterdir()) == []


def test_failed_mm3d_commit_leaves_neither_file(fox: tuple[Scene, bytes], tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    scene, _ = fox
    real_replace = atomic.os.replace

    def replace(src: Path, dst: Path) -> None:
        if Path(dst).suffix == ".png":  # the model is already in place by now
            raise OSError(28, "No space left on device")
        real_replace(src, dst)

    monkeypatch.setattr(atomic.os, "replace", replace)
    with pytest.raises(MM3DError, match="No space left"):
        write_mm3d(scene, tmp_path / "fox.mm3d", Report())
    assert list(tmp_path.iterdir()) == []


def test_failed_image_write_leaves_neither_file(fox: tuple[Scene, bytes], tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    scene, _ = fox
    real_write = atomic.Staging.write_bytes

    def write_bytes(self: atomic.Staging, relative: str, data: bytes) -> Path:
        if str(relative).endswith(".png"):
            raise OSError(5, "Input/output error")
        return real_write(self, relative, data)

    monkeypatch.setattr(atomic.Staging, "write_bytes", write_bytes)
    with pytest.raises(MM3DError, match="Input/output error"):
        write_mm3d(scene, tmp_path / "fox.mm3d", Report())
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(MM3DError, match="does not exist"):
        write_mm3d(scene, tmp_path / "missing" / "fox.mm3d", Report())
    assert list(tmp_path.iterdir()) == []


def test_images_cache_is_by_content() -> None:
    png = png_bytes((7, 3))
    first = export_image_from_bytes(png, "a")
    assert export_image_from_bytes(bytes(bytearray(png)), "b") is first
    assert images.export_image_from_bytes(png_bytes((3, 7)), "a") is not first


# -- helpers --------------------------------------------------------------------------


def _tiny_textured_scene(image: bytes, count: int = 1) -> Scene:
    """A grid split into ``count`` groups, each with a textured material of its own
    texture carrying ``image``."""
    from test_usd_writer import static_scene

    from mm3d2x.scene import Group, Material, MaterialShading

    scene = static_scene()
    scene.textures = [Texture("skin.png", None, image) for _ in range(count)]
    scene.materials = [Material(f"m{i}", shading=MaterialShading.TEXTURED, texture=i)
                       for i in range(count)]
    parts = np.array_split(np.arange(scene.triangle_count), count)
    scene.groups = [Group(f"g{i}", part, material=i) for i, part in enumerate(parts)]
    return scene


def _write(folder: Path, scene: Scene, name: str) -> Path:
    path = folder / name
    mm3d2x.write(scene, path)
    return path
