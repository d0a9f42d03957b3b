"""usdz packages: valid zip layout, textures inside, atomic, ARKit's rules checked
explicitly (usd-core 26 no longer ships a compliance checker), readable back."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdShade, UsdSkel
from test_usd_writer import rigged_scene, static_scene, validate

import mm3d2x
from mm3d2x.options import Options
from mm3d2x.report import Report
from mm3d2x.usd import read_scene, write_scene

#: Prim types ARKit's Quick Look renders.
ARKIT_PRIM_TYPES = {"Xform", "Scope", "Mesh", "GeomSubset", "Material", "Shader", "NodeGraph",
                    "SkelRoot", "Skeleton", "SkelAnimation", "BlendShape"}
ARKIT_SHADER_IDS = {"UsdPreviewSurface", "UsdUVTexture", "UsdPrimvarReader_float2"}
ARKIT_EXTENSIONS = {".usd", ".usda", ".usdc", ".png", ".jpg", ".jpeg"}


def zip_violations(path: Path) -> list[str]:
    """usdz container rules: stored (uncompressed), every file's data 64-byte aligned,
    only USD layers and PNG/JPEG images inside, a layer first."""
    out = []
    with zipfile.ZipFile(path) as zf, open(path, "rb") as raw:
        infos = zf.infolist()
        if not infos or Path(infos[0].filename).suffix not in {".usd", ".usda", ".usdc"}:
            out.append("the first file is not a USD layer")
        for info in infos:
            if info.compress_type != zipfile.ZIP_STORED:
                out.append(f"{info.filename}: compressed")
            raw.seek(info.header_offset)
            header = raw.read(30)
            name_len = int.from_bytes(header[26:28], "little")
            extra_len = int.from_bytes(header[28:30], "little")
            data_offset = info.header_offset + 30 + name_len + extra_len
            if data_offset % 64:
                out.append(f"{info.filename}: data at offset {data_offset}, not 64-byte aligned")
            if Path(info.filename).suffix.lower() not in ARKIT_EXTENSIONS:
                out.append(f"{info.filename}: file type not allowed")
    return out


def arkit_violations(path: Path) -> list[str]:
    """ARKit's rules on top of the container ones."""
    out = zip_violations(path)
    stage = Usd.Stage.Open(str(path))
    with zipfile.ZipFile(path) as zf:
        layers = [i.filename for i in zf.infolist() if Path(i.filename).suffix in {".usd", ".usda", ".usdc"}]
    if len(layers) != 1:
        out.append(f"{len(layers)} layers in the package")
    if not stage.GetDefaultPrim():
        out.append("no defaultPrim")
    if UsdGeom.GetStageUpAxis(stage) != "Y":
        out.append("upAxis is not Y")
    if not UsdGeom.StageHasAuthoredMetersPerUnit(stage):
        out.append("metersPerUnit not authored")
    for prim in stage.Traverse():
        type_name = str(prim.GetTypeName())
        if type_name not in ARKIT_PRIM_TYPES:
            out.append(f"{prim.GetPath()}: prim type {type_name!r} not allowed")
        if prim.IsA(UsdShade.Shader):
            shader_id = UsdShade.Shader(prim).GetIdAttr().Get()
            if shader_id not in ARKIT_SHADER_IDS:
                out.append(f"{prim.GetPath()}: shader {shader_id!r} not allowed")
        if prim.IsA(UsdGeom.Mesh) or prim.IsA(UsdGeom.Subset):
            if UsdShade.MaterialBindingAPI(prim).GetDirectBindingRel().GetTargets() and \
                    not prim.HasAPI(UsdShade.MaterialBindingAPI):
                out.append(f"{prim.GetPath()}: material bound without MaterialBindingAPI")
        if prim.IsA(UsdGeom.Mesh) and UsdSkel.BindingAPI(prim).GetSkeletonRel().GetTargets() \
                and not prim.HasAPI(UsdSkel.BindingAPI):
            out.append(f"{prim.GetPath()}: skinned without SkelBindingAPI")
        if (prim.IsA(UsdSkel.Root) or prim.IsA(UsdSkel.Skeleton)) and not prim.HasAPI(UsdSkel.BindingAPI):
            out.append(f"{prim.GetPath()}: SkelBindingAPI not applied")
    return out


def write_usdz(scene: mm3d2x.Scene, path: Path, **options: object) -> Report:
    report = Report()
    write_scene(scene, path, options=Options.from_kwargs(**options), report=report)
    return report


@pytest.mark.parametrize("arkit", [False, True])
def test_package_layout_and_validation(tmp_path: Path, arkit: bool) -> None:
    out = tmp_path / "o"
    out.mkdir()
    path = out / "model.usdz"
    write_usdz(rigged_scene(tmp_path), path, arkit=arkit)
    assert sorted(p.name for p in out.iterdir()) == ["model.usdz"]  # nothing else left
    assert zip_violations(path) == []
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
        assert names[0].endswith(".usdc") and "textures/skin.png" in names
        assert zf.read("textures/skin.png") == (tmp_path / "skin.png").read_bytes()
    errors, warnings = validate(Usd.Stage.Open(str(path)))
    assert errors == [] and warnings == []


def test_arkit_rules(tmp_path: Path) -> None:
    for i, scene in enumerate([rigged_scene(tmp_path), static_scene()]):
        path = tmp_path / f"m{i}.usdz"
        write_usdz(scene, path, arkit=True)
        assert arkit_violations(path) == []


def test_sample_arkit_rules(sample_path: Path, tmp_path: Path) -> None:
    scene, _ = mm3d2x.read(sample_path)
    path = tmp_path / "m.usdz"
    write_usdz(scene, path, arkit=True)
    assert arkit_violations(path) == []
    assert validate(Usd.Stage.Open(str(path))) == ([], [])


def test_rule_checks_can_fail(tmp_path: Path) -> None:
    bad = tmp_path / "bad.usdz"
    with zipfile.ZipFile(bad, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("notes.txt", "x" * 100)
        zf.writestr("a.usda", "#usda 1.0\n(\n    upAxis = \"Z\"\n)\ndef Cube \"c\" {}\n")
    problems = zip_violations(bad)
    assert any("compressed" in p for p in problems)
    assert any("not allowed" in p for p in problems)
    assert any("first file" in p for p in problems)
    ok = tmp_path / "ok.usdz"
    write_usdz(static_scene(), ok)
    extracted = tmp_path / "x"
    with zipfile.ZipFile(ok) as zf:
        zf.extractall(extracted)
    layer = next(extracted.glob("*.usdc"))
    stage = Usd.Stage.Open(str(layer))
    UsdGeom.SetStageUpAxis(stage, "Z")
    UsdGeom.Cube.Define(stage, "/static/Box")
    stage.GetRootLayer().Save()
    from pxr import Sdf, UsdUtils

    repacked = tmp_path / "re.usdz"
    assert UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(layer)), str(repacked))
    problems = arkit_violations(repacked)
    assert "upAxis is not Y" in problems and any("Cube" in p for p in problems)


def test_non_png_texture_is_png_inside(tmp_path: Path) -> None:
    from PIL import Image

    scene = rigged_scene(tmp_path)
    Image.new("RGB", (2, 2), (9, 8, 7)).save(tmp_path / "skin.bmp")
    scene.textures[0].resolved = tmp_path / "skin.bmp"
    path = tmp_path / "m.usdz"
    write_usdz(scene, path, arkit=True)
    with zipfile.ZipFile(path) as zf:
        assert "textures/skin.png" in zf.namelist()
        assert zf.read("textures/skin.png")[:8] == b"\x89PNG\r\n\x1a\n"
    assert arkit_violations(path) == []


def test_failed_package_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from mm3d2x.usd.write import usdz as _usdz

    out = tmp_path / "o"
    out.mkdir()
    monkeypatch.setattr(_usdz.UsdUtils, "CreateNewUsdzPackage", lambda *a: False)
    with pytest.raises(mm3d2x.MM3DError):
        write_usdz(rigged_scene(tmp_path), out / "m.usdz")
    assert list(out.iterdir()) == []


@pytest.mark.parametrize(("arkit", "layout"), [(False, "timeline"), (True, "variants")])
def test_usdz_reads_back(tmp_path: Path, arkit: bool, layout: str) -> None:
    from test_usd_roundtrip import assert_same_model

    scene = rigged_scene(tmp_path)
    path = tmp_path / "m.usdz"
    write_usdz(scene, path, arkit=arkit, usd_clips=layout)
    back = read_scene(path.read_bytes(), options=Options(), report=Report())
    assert_same_model(scene, back)
    (texture,) = back.textures
    assert texture.resolved is None  # inside the package, no file of its own
    assert texture.data == (tmp_path / "skin.png").read_bytes()
    assert np.array_equal(back.positions, scene.positions)
