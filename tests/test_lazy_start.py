"""Start-up stays lazy: a glTF conversion never imports pxr, only reading a glTF file
imports pygltflib, a model without textures
never imports Pillow, and an image is decoded only when its header says it can hold
alpha (the blend mode still comes from whether some pixel is below 255)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import shared_sample

from mm3d2x.images import load_export_image

_PROBE = """
import json, sys
import mm3d2x
mm3d2x.convert(sys.argv[1], sys.argv[2])
print(json.dumps({name: name in sys.modules for name in ("pxr", "PIL", "pygltflib")}))
"""


def _imported_by_conversion(src: Path, dst: Path) -> dict[str, bool]:
    done = subprocess.run([sys.executable, "-c", _PROBE, str(src), str(dst)],
                          capture_output=True, text=True, check=True)
    assert dst.is_file()
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_glb_conversion_leaves_pxr_unimported(tmp_path: Path) -> None:
    got = _imported_by_conversion(shared_sample("ms3d_bird"), tmp_path / "bird.glb")
    # Its texture is looked at; USD is not, nor pygltflib (the writer emits its own JSON).
    assert got == {"pxr": False, "PIL": True, "pygltflib": False}


def test_untextured_glb_conversion_leaves_pillow_unimported(tmp_path: Path) -> None:
    got = _imported_by_conversion(shared_sample("mm3d_model_hidden_test"),
                                  tmp_path / "hidden.glb")
    assert got == {"pxr": False, "PIL": False, "pygltflib": False}


def test_usd_conversion_leaves_pygltflib_unimported(tmp_path: Path) -> None:
    got = _imported_by_conversion(shared_sample("mm3d_model_hidden_test"),
                                  tmp_path / "hidden.usda")
    assert got["pxr"] and not got["pygltflib"]


def test_reading_gltf_imports_pygltflib(tmp_path: Path) -> None:
    glb = tmp_path / "hidden.glb"
    _imported_by_conversion(shared_sample("mm3d_model_hidden_test"), glb)
    got = _imported_by_conversion(glb, tmp_path / "back.mm3d")
    assert got["pygltflib"] and not got["pxr"]


_CLI_PROBE = """
import gc, json, sys
from mm3d2x.cli import run
code = run()
print(json.dumps({"exit": code, "modules": sorted(sys.modules), "gc": gc.isenabled()}))
"""

#: What the single-file command line to .glb never needs: the other backends and
#: subcommands, the batch runner's libraries, and standard modules it has no use for.
_NEVER_FOR_GLB = ("pxr", "pygltflib", "rich", "dask", "moderngl", "DracoPy", "meshopt",
                  "mm3d2x.usd", "mm3d2x.gltf.read", "mm3d2x.mm3d.write", "mm3d2x.batch",
                  "mm3d2x.preview", "mm3d2x.info", "mm3d2x.isolation", "numpy.ma",
                  "mm3d2x.codes", "hashlib", "multiprocessing", "concurrent",
                  "importlib.metadata")


def _cli_modules(src: Path, dst: Path) -> set[str]:
    done = subprocess.run([sys.executable, "-c", _CLI_PROBE, str(src), str(dst), "-q"],
                          capture_output=True, text=True, check=True)
    got = json.loads(done.stdout.strip().splitlines()[-1])
    assert got["exit"] == 0 and dst.is_file() and got["gc"]
    return set(got["modules"])


def _loaded(modules: set[str], names: tuple[str, ...]) -> list[str]:
    return sorted(m for m in modules for n in names if m == n or m.startswith(n + "."))


def test_cli_glb_of_untextured_model_imports_only_what_it_needs(tmp_path: Path) -> None:
    modules = _cli_modules(shared_sample("mm3d_model_hidden_test"), tmp_path / "hidden.glb")
    assert _loaded(modules, _NEVER_FOR_GLB + ("PIL",)) == []
    assert {"mm3d2x.mm3d.read.reader", "mm3d2x.gltf.write.writer"} <= modules


def test_cli_glb_of_png_textured_model_opens_it_with_the_png_plugin_alone(tmp_path: Path
                                                                         ) -> None:
    modules = _cli_modules(shared_sample("ms3d_bird"), tmp_path / "bird.glb")
    assert _loaded(modules, _NEVER_FOR_GLB) == []
    plugins = {m for m in modules if m.startswith("PIL.") and m.endswith("ImagePlugin")}
    assert plugins == {"PIL.PngImagePlugin"}


def test_cli_glb_of_tga_textured_model_does_not_load_every_image_plugin(tmp_path: Path
                                                                       ) -> None:
    # A TGA has no signature: Pillow's own search would import all its plugins.
    modules = _cli_modules(shared_sample("md3_teleporter"), tmp_path / "teleporter.glb")
    assert _loaded(modules, _NEVER_FOR_GLB) == []
    assert "PIL.TgaImagePlugin" in modules
    assert not modules & {"PIL.PdfImagePlugin", "PIL.TiffImagePlugin", "PIL.WebPImagePlugin"}


@pytest.fixture
def decodes(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Records the mode of every image whose pixels get decoded."""
    from PIL import ImageFile

    seen: list[str] = []
    original = ImageFile.ImageFile.load

    def load(self):  # type: ignore[no-untyped-def]
        seen.append(self.mode)
        return original(self)

    monkeypatch.setattr(ImageFile.ImageFile, "load", load)
    return seen


def test_opaque_png_is_not_decoded(tmp_path: Path, decodes: list[str]) -> None:
    copy = tmp_path / "skin.png"
    copy.write_bytes((shared_sample("ms3d_bird").parent / "Bird_Skin.png").read_bytes())
    image = load_export_image(copy)
    assert decodes == []
    assert (image.width, image.height, image.has_alpha_channel) == (256, 256, False)
    assert image.data == copy.read_bytes()


def test_png_with_alpha_is_decoded_for_its_blend_mode(tmp_path: Path,
                                                      decodes: list[str]) -> None:
    from PIL import Image

    for name, alpha in (("opaque.png", 255), ("clear.png", 10)):
        Image.new("RGBA", (4, 4), (200, 100, 50, alpha)).save(tmp_path / name)
    decodes.clear()
    opaque, clear = load_export_image(tmp_path / "opaque.png"), load_export_image(tmp_path / "clear.png")
    assert decodes  # the pixels were looked at
    assert opaque.has_alpha_channel and not opaque.has_transparency
    assert clear.has_alpha_channel and clear.has_transparency
