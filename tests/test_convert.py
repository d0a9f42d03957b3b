"""The conversion layer: scene options applied once whatever the formats, options that
cannot affect an output named in a warning, one scene-check policy for every output."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import shared_sample
from test_gltf_writer import rigged_box

import mm3d2x
from mm3d2x.cli import main
from mm3d2x.convert import ineffective_options
from mm3d2x.options import Options, ReadOptions, SceneOptions, WriteOptions
from mm3d2x.scene import Scene

OUTPUTS = (".mm3d", ".glb", ".gltf", ".usda", ".usdc", ".usdz")


def _bbox(scene: Scene) -> np.ndarray:
    p = np.asarray(scene.positions, np.float64)
    return np.stack([p.min(axis=0), p.max(axis=0)])


def _no_effect(report: mm3d2x.Report) -> list[str]:
    return [e.message for e in report if e.code == "option-not-applicable"]


def _flag(option: str) -> str:
    return "--" + option.replace("_", "-")


@pytest.mark.parametrize("via", [".usda", ".glb", ".mm3d"])
def test_scale_applies_once_from_every_source(via: str, tmp_path: Path) -> None:
    src = shared_sample("ms3d_bird")
    original, _ = mm3d2x.read(src)
    middle = tmp_path / f"m{via}"
    mm3d2x.convert(src, middle)
    out = tmp_path / "out.glb"
    report = mm3d2x.convert(middle, out, scale=2)
    back, _ = mm3d2x.read(out)
    size = float(np.ptp(original.positions, axis=0).max())
    assert np.allclose(_bbox(back), 2 * _bbox(original), atol=2e-6 * size)
    assert not _no_effect(report)


def test_api_write_still_scales_and_selects(tmp_path: Path) -> None:
    box = rigged_box()
    before = box.positions.copy()
    mm3d2x.write(box, tmp_path / "b.usdc", scale=2, clips=[box.skeletal_clips[0].name])
    back, _ = mm3d2x.read(tmp_path / "b.usdc")
    assert np.allclose(_bbox(back), 2 * _bbox(box))
    assert [c.name for _, c in back.clips()] == [box.skeletal_clips[0].name]
    assert np.array_equal(box.positions, before)  # the caller's scene is left alone


@pytest.mark.parametrize("ext, option, value", [
    (".glb", "arkit", True),
    (".glb", "usd_clips", "variants"),
    (".mm3d", "meters_per_unit", 0.01),  # an alias of --units: MM3D has no unit
    (".mm3d", "units", "cm"),
    (".usdc", "morph_normals", True),
    (".usdc", "arkit", True),
    (".usda", "vertex_anim", "linear"),
    (".mm3d", "normals", "vn"),
])
def test_option_without_effect_is_named_in_a_warning(ext: str, option: str, value: object,
                                                     tmp_path: Path) -> None:
    report = mm3d2x.write(rigged_box(), tmp_path / f"b{ext}", **{option: value})
    assert [m for m in _no_effect(report) if _flag(option) in m]
    assert all(e.severity != "error" for e in report)


def test_option_with_effect_gives_no_warning(tmp_path: Path) -> None:
    report = mm3d2x.write(rigged_box(), tmp_path / "b.usdz", arkit=True, usd_clips="variants",
                          meters_per_unit=0.01, scale=2, normals="vn")
    assert not _no_effect(report)


def test_read_options_given_to_write_are_named(tmp_path: Path) -> None:
    report = mm3d2x.write(rigged_box(), tmp_path / "b.glb", texture_dir=[tmp_path], fps=24.0)
    named = _no_effect(report)
    assert named == ["--texture-dir, --fps do not apply to writing; ignored"]


def test_fps_has_no_effect_on_an_mm3d_input(tmp_path: Path) -> None:
    report = mm3d2x.convert(shared_sample("ms3d_bird"), tmp_path / "b.glb", fps=24.0)
    assert _no_effect(report) == ["--fps does not apply to .mm3d inputs; ignored"]


def test_cli_warns_and_exits_0(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main([str(shared_sample("ms3d_bird")), str(tmp_path / "b.glb"), "--arkit"])
    err = capsys.readouterr().err
    assert code == 0 and "--arkit does not apply to .glb outputs" in err
    code = main([str(shared_sample("ms3d_bird")), str(tmp_path / "c.glb"), "--arkit", "--strict"])
    assert code == 0  # never a failure under --strict


def test_several_outputs_warn_only_for_options_affecting_none() -> None:
    opts = Options(arkit=True, usd_clips="variants", morph_normals=True, scale=3)
    assert ineffective_options(opts, outputs=[".glb", ".usdz"]) == []
    assert ineffective_options(opts, outputs=[".glb", ".mm3d"]) == ["usd_clips", "arkit"]
    assert ineffective_options(opts, outputs=[".usdc"]) == ["morph_normals", "arkit"]


def test_options_split_by_stage() -> None:
    opts = Options.from_kwargs(scale=2, texture_dir="x", arkit=True, fps=12)
    assert opts.for_reading() == ReadOptions(texture_dir=[Path("x")], fps=12)
    assert opts.for_scene() == SceneOptions(scale=2)
    assert opts.for_writing() == WriteOptions(arkit=True)
    with pytest.raises(mm3d2x.UsageError, match="fps"):
        Options.from_kwargs(fps=-1)


# -- one check policy for every output ---------------------------------------------------


@pytest.mark.parametrize("ext", OUTPUTS)
def test_bad_triangle_index_is_a_clean_error_for_every_output(ext: str, tmp_path: Path) -> None:
    box = rigged_box()
    box.triangles[0, 1] = box.vertex_count + 3
    with pytest.raises(mm3d2x.OutputError, match="vertex that does not exist"):
        mm3d2x.write(box, tmp_path / f"b{ext}")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("ext", OUTPUTS)
def test_repairs_are_the_same_for_every_output(ext: str, tmp_path: Path) -> None:
    box = rigged_box()
    box.positions[0] = np.nan
    box.groups[0].material = 7
    box.vertex_influences.joints[1, 0] = len(box.joints) + 2
    box.vertex_influences.weights[1, 0] = 1.0
    report = mm3d2x.write(box, tmp_path / f"b{ext}")
    codes = set(report.codes())
    assert {"non-finite-zeroed", "group-material-missing", "influence-out-of-range"} <= codes
    back, _ = mm3d2x.read(tmp_path / f"b{ext}")
    assert np.isfinite(back.positions).all()
    assert np.isnan(box.positions[0]).all() and box.groups[0].material == 7
