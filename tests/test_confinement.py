"""Confinement: a model opens only regular files inside its asset root or a texture
folder. Every case plants a secret file outside the model's folder and checks that its
bytes reach no output, that the texture is left out with a warning naming the option
(or, for a glTF buffer, that the read fails with exit 1) and that ``info`` does not
report it as found."""

from __future__ import annotations

import io
import json
import os
import shutil
import threading
from pathlib import Path

import pytest
from conftest import shared_sample
from PIL import Image, PngImagePlugin

import mm3d2x
from mm3d2x.cli import main
from mm3d2x.confine import Confinement, RefusedError, read_regular_file
from mm3d2x.mm3d.read.reader import read_mm3d
from mm3d2x.mm3d.write.writer import encode_mm3d
from mm3d2x.report import InputError

SECRET = b"SECRET-5c1f0e-not-for-output"


def secret_png() -> bytes:
    """A valid PNG carrying the secret marker in a text chunk (PNGs pass through)."""
    info = PngImagePlugin.PngInfo()
    info.add_text("comment", SECRET.decode())
    out = io.BytesIO()
    Image.new("RGBA", (2, 2), (10, 20, 30, 255)).save(out, format="PNG", pnginfo=info)
    return out.getvalue()


@pytest.fixture
def layout(tmp_path: Path) -> Path:
    """tmp/secret/skin.png (outside), tmp/model/ (the model's folder), tmp/out/."""
    (tmp_path / "secret").mkdir()
    (tmp_path / "secret" / "skin.png").write_bytes(secret_png())
    (tmp_path / "model").mkdir()
    (tmp_path / "out").mkdir()
    return tmp_path


def bird_with_texture(stored: str) -> bytes:
    """The bird sample with its texture path replaced by ``stored``."""
    scene, _ = mm3d2x.read(shared_sample("ms3d_bird"))
    scene.textures[0].path = stored
    scene.textures[0].resolved = None
    return encode_mm3d(scene)


def run(*argv: str, capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_no_secret(folder: Path) -> None:
    for path in folder.rglob("*"):
        if path.is_file():
            assert SECRET not in path.read_bytes(), path


def _traversals(root: Path) -> dict[str, str]:
    return {
        "dotdot": "../secret/skin.png",
        "backslashes": "..\\secret\\skin.png",
        "deep": "./../../../../../../../../" + str(root / "secret" / "skin.png").lstrip("/"),
        "absolute": str(root / "secret" / "skin.png"),
        "symlink-file": "link.png",
        "symlink-folder": "sub/skin.png",
    }


@pytest.mark.parametrize("kind", list(_traversals(Path("/x"))))
@pytest.mark.parametrize("suffix", [".glb", ".usdz", ".gltf"])
def test_mm3d_texture_outside_the_root_is_not_opened(
        kind: str, suffix: str, layout: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = layout / "model"
    os.symlink(layout / "secret" / "skin.png", model / "link.png")
    os.symlink(layout / "secret", model / "sub")
    stored = _traversals(layout)[kind]
    (model / "m.mm3d").write_bytes(bird_with_texture(stored))
    code, _, err = run(str(model / "m.mm3d"), str(layout / "out" / ("m" + suffix)), capsys=capsys)
    assert code == 0
    assert "texture-refused" in err and "--asset-root" in err
    assert_no_secret(layout / "out")
    code, out, _ = run("info", "--json", str(model / "m.mm3d"), capsys=capsys)
    assert code == 0
    texture = json.loads(out)["textures"][0]
    assert texture["found"] is False and texture["resolved"] is None


def test_asset_root_admits_the_parent_folder(layout: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The program stores textures as ``..\\textures\\NAME``: with --asset-root set to
    the parent folder such a model converts textured; without it, the warning names
    the option."""
    model = layout / "model"
    (layout / "textures").mkdir()
    shutil.copy(shared_sample("ms3d_bird").parent / "Bird_Skin.png", layout / "textures")
    (model / "m.mm3d").write_bytes(bird_with_texture("..\\textures\\Bird_Skin.png"))
    out = layout / "out" / "m.glb"
    code, _, err = run(str(model / "m.mm3d"), str(out), capsys=capsys)
    assert code == 0 and "--asset-root" in err and "texture-refused" in err
    assert b"image/png" not in out.read_bytes()
    code, _, err = run(str(model / "m.mm3d"), str(out), "--asset-root", str(layout), capsys=capsys)
    assert code == 0 and "texture-" not in err
    png = (layout / "textures" / "Bird_Skin.png").read_bytes()
    assert png in out.read_bytes()


def test_allow_outside_opens_any_regular_file(layout: Path) -> None:
    data = bird_with_texture(str(layout / "secret" / "skin.png"))
    scene, report = mm3d2x.read(data, allow_outside=True)
    assert scene.textures[0].resolved == layout / "secret" / "skin.png"
    assert not report.has("texture-refused")


def test_bytes_without_base_dir_open_nothing(layout: Path) -> None:
    for stored in (str(layout / "secret" / "skin.png"), "skin.png"):
        scene, report = mm3d2x.read(bird_with_texture(stored))
        assert scene.textures[0].resolved is None
    scene, report = mm3d2x.read(bird_with_texture("skin.png"), base_dir=layout / "secret")
    assert scene.textures[0].resolved == layout / "secret" / "skin.png"


def test_a_texture_folder_is_a_root(layout: Path) -> None:
    data = bird_with_texture("../secret/skin.png")
    scene, report = mm3d2x.read(data, base_dir=layout / "model", texture_dir=[layout / "secret"])
    assert scene.textures[0].resolved is not None
    assert scene.textures[0].resolved.resolve() == (layout / "secret" / "skin.png").resolve()


def test_dotdot_that_stays_inside_is_fine(layout: Path) -> None:
    (layout / "model" / "a").mkdir()
    shutil.copy(layout / "secret" / "skin.png", layout / "model" / "skin.png")
    data = bird_with_texture("a/../skin.png")
    scene, report = mm3d2x.read(data, base_dir=layout / "model")
    assert scene.textures[0].resolved == layout / "model" / "skin.png"


@pytest.mark.parametrize("stored", ["http://example.com/skin.png", "file:///etc/passwd",
                                    "/dev/zero", "fifo.png", "/etc/passwd"])
def test_urls_devices_and_fifos_are_never_opened(stored: str, layout: Path) -> None:
    os.mkfifo(layout / "model" / "fifo.png")
    data = bird_with_texture(stored)
    for allow in (False, True):
        done: list[object] = []
        reader = threading.Thread(target=lambda allow=allow, done=done: done.append(
            mm3d2x.read(data, base_dir=layout / "model", allow_outside=allow)), daemon=True)
        reader.start()
        reader.join(20)
        assert done, f"reading {stored!r} blocked"
        scene, report = done[0]  # type: ignore[misc]
        if stored == "/etc/passwd" and allow:
            assert scene.textures[0].resolved is not None  # a regular file, explicitly allowed
            continue
        assert scene.textures[0].resolved is None
        assert report.has("texture-refused") or report.has("texture-missing")


def test_size_cap_refuses_big_files(layout: Path) -> None:
    data = bird_with_texture("skin.png")
    scene, report = mm3d2x.read(data, base_dir=layout / "secret", max_file_size=64)
    assert scene.textures[0].resolved is None and report.has("texture-refused")
    assert "max-file-size" in str(report.warnings[0])
    with pytest.raises(RefusedError):
        read_regular_file(layout / "secret" / "skin.png", 64)


def test_the_model_itself_must_be_a_regular_file(layout: Path) -> None:
    os.mkfifo(layout / "model" / "pipe.mm3d")
    with pytest.raises(InputError, match="not a regular file"):
        mm3d2x.read(layout / "model" / "pipe.mm3d")
    with pytest.raises(InputError, match="not a regular file"):
        read_mm3d(Path("/dev/zero"))


def test_refusal_is_the_same_whether_or_not_the_file_exists(layout: Path) -> None:
    policy = Confinement.build(layout / "model")
    _, here = policy.locate(layout / "model", ["..", "secret", "skin.png"])
    _, absent = policy.locate(layout / "model", ["..", "secret", "nothing.png"])
    assert here is not None and absent is not None and here.refusal == absent.refusal == "outside"


# -- glTF ----------------------------------------------------------------------------


def gltf_with(layout: Path, *, buffer_uri: str | None = None, image_uri: str | None = None) -> Path:
    """The bird as .gltf in the model folder with its buffer or image uri replaced."""
    work = layout / "model"
    mm3d2x.convert(shared_sample("ms3d_bird"), work / "bird.gltf")
    doc = json.loads((work / "bird.gltf").read_text())
    if buffer_uri is not None:
        doc["buffers"][0]["uri"] = buffer_uri
    if image_uri is not None:
        doc["images"][0]["uri"] = image_uri
        doc["images"][0].pop("bufferView", None)
    (work / "bird.gltf").write_text(json.dumps(doc))
    return work / "bird.gltf"


@pytest.mark.parametrize("uri", ["../secret/data.bin", "..%2Fsecret%2Fdata.bin", "ABS",
                                 "/dev/zero", "fifo.bin", "http://example.com/data.bin",
                                 "link.bin"])
def test_gltf_buffer_outside_the_root_is_an_input_error(
        uri: str, layout: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (layout / "secret" / "data.bin").write_bytes(SECRET * 1000)
    os.mkfifo(layout / "model" / "fifo.bin")
    os.symlink(layout / "secret" / "data.bin", layout / "model" / "link.bin")
    if uri == "ABS":
        uri = str(layout / "secret" / "data.bin")
    path = gltf_with(layout, buffer_uri=uri)
    code, _, err = run(str(path), str(layout / "out" / "x.glb"), capsys=capsys)
    assert code == 1, err
    assert "buffers[0]" in err
    assert not (layout / "out" / "x.glb").exists()
    assert_no_secret(layout / "out")


@pytest.mark.parametrize("uri", ["../secret/skin.png", "..%2Fsecret%2Fskin.png", "ABS",
                                 "/dev/zero", "file:///etc/passwd"])
def test_gltf_image_outside_the_root_is_left_out(
        uri: str, layout: Path, capsys: pytest.CaptureFixture[str]) -> None:
    if uri == "ABS":
        uri = str(layout / "secret" / "skin.png")
    path = gltf_with(layout, image_uri=uri)
    code, _, err = run(str(path), str(layout / "out" / "x.glb"), capsys=capsys)
    assert code == 0 and "texture-refused" in err
    assert_no_secret(layout / "out")


# -- USD -----------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["dotdot", "absolute", "symlink-file"])
def test_usd_texture_outside_the_root_is_left_out(
        kind: str, layout: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from pxr import Sdf, Usd, UsdShade

    model = layout / "model"
    os.symlink(layout / "secret" / "skin.png", model / "link.png")
    mm3d2x.convert(shared_sample("ms3d_bird"), model / "bird.usda")
    stage = Usd.Stage.Open(str(model / "bird.usda"))
    stored = {"dotdot": "../secret/skin.png", "absolute": str(layout / "secret" / "skin.png"),
              "symlink-file": "./link.png"}[kind]
    changed = 0
    for prim in stage.Traverse():
        shader = UsdShade.Shader(prim)
        if shader and shader.GetIdAttr().Get() == "UsdUVTexture":
            shader.GetInput("file").Set(Sdf.AssetPath(stored))
            changed += 1
    assert changed
    stage.GetRootLayer().Save()
    code, _, err = run(str(model / "bird.usda"), str(layout / "out" / "x.glb"), capsys=capsys)
    assert code == 0 and "texture-refused" in err, err
    assert_no_secret(layout / "out")
