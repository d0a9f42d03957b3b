"""What a new user meets first: error objects in JSON, help texts, warning texts, the
unknown-clip message, format recognition by content, installation routes, licence."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import tomllib
from pathlib import Path

import pytest
from conftest import ROOT, foreign, require, run_cli, shared_sample

import mm3d2x
from mm3d2x import cli
from mm3d2x.report import FormatError

# -- JSON error objects ------------------------------------------------------------------

def test_info_json_prints_an_error_object_on_failure(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    data = shared_sample("ms3d_bird").read_bytes()
    broken = tmp_path / "broken.mm3d"
    broken.write_bytes(data[:200])
    code, out, err = run_cli("info", str(broken), "--json", capsys=capsys)
    assert code == 1 and "broken.mm3d" in err
    doc = json.loads(out)
    assert doc["ok"] is False and doc["schema"] == 1
    error = doc["error"]
    assert error["type"] == "TruncatedError" and error["exit_code"] == 1
    assert error["code"] == "truncated"
    assert error["file"].endswith("broken.mm3d")
    assert error["section"] and isinstance(error["offset"], int)
    assert error["message"] in err

    code, out, _ = run_cli("info", str(tmp_path / "missing.mm3d"), "--json", capsys=capsys)
    missing = json.loads(out)["error"]
    assert code == 1 and missing["type"] == "InputError"
    assert missing["code"] == "unreadable-input"

    code, out, _ = run_cli("info", str(shared_sample("ms3d_bird")), "--json", capsys=capsys)
    assert code == 0 and json.loads(out)["ok"] is True


def test_report_holds_the_error_object_for_usage_errors(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    report = tmp_path / "report.json"
    code, _, _ = run_cli(str(shared_sample("ms3d_bird")), str(tmp_path / "o.glb"),
                         "--clips", "nosuch", "--report", str(report), capsys=capsys)
    assert code == 2
    doc = json.loads(report.read_text())
    assert doc["ok"] is False
    assert doc["error"]["type"] == "UsageError" and doc["error"]["exit_code"] == 2
    assert doc["error"]["code"] == "usage"
    assert "nosuch" in doc["error"]["message"]


# -- help texts --------------------------------------------------------------------------

@pytest.mark.parametrize("parser", ["_convert_parser", "_info_parser", "_preview_parser"])
def test_every_argument_is_explained(parser: str) -> None:
    actions = getattr(cli, parser)()._actions
    unexplained = [a.dest for a in actions if not a.help]
    assert not unexplained


def test_usage_line_lists_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_cli("--help", capsys=capsys)
    assert code == 0
    usage = out.split("\n\n")[0]
    assert "mm3d2x [options] IN OUT" in usage
    assert "mm3d2x info" in usage and "FILE" in usage
    assert "mm3d2x preview" in usage
    code, out, _ = run_cli("info", "--help", capsys=capsys)
    assert code == 0 and "model file to describe" in out and "--texture-dir" in out


# -- warning texts -----------------------------------------------------------------------

def test_missing_texture_warning_quotes_once_and_says_where(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    work = tmp_path / "model"
    work.mkdir()
    shutil.copy(shared_sample("ms3d_bird"), work / "Bird.mm3d")
    extra = tmp_path / "extra"
    extra.mkdir()
    code, _, err = run_cli(str(work / "Bird.mm3d"), str(tmp_path / "b.glb"),
                           "--texture-dir", str(extra), capsys=capsys)
    assert code == 0
    line = next(x for x in err.splitlines() if "texture-missing" in x)
    assert "'.\\Bird_Skin.png'" in line  # one backslash, as stored
    assert "\\\\" not in line
    assert f"'{work}'" in line and f"'{extra}'" in line and "'Bird_Skin.png'" in line


# -- unknown clips -----------------------------------------------------------------------

def test_unknown_clip_error_lists_the_clips(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_cli(str(shared_sample("mm3d_model_equal_test")), str(tmp_path / "o.glb"),
                           "--clips", "walk", capsys=capsys)
    assert code == 2
    for listed in ("skeletal_0 'updown'", "skeletal_1 'rotate'", "frame_0 'updown'",
                   "frame_1 'rotate'"):
        assert listed in err
    scene, _ = mm3d2x.read(shared_sample("mm3d_model_equal_test"))
    with pytest.raises(mm3d2x.UsageError, match="skeletal_1 'rotate'"):
        mm3d2x.vertex_positions(scene, "walk", 0.0)


# -- format by content -------------------------------------------------------------------

def _counts(scene: mm3d2x.Scene) -> tuple[int, int, int, int]:
    return (scene.vertex_count, scene.triangle_count, len(scene.joints),
            len(scene.skeletal_clips) + len(scene.frame_clips))


def test_mm3d_named_glb_is_read_as_mm3d(tmp_path: Path) -> None:
    src = shared_sample("ms3d_bird")
    renamed = tmp_path / "Bird.glb"
    shutil.copy(src, renamed)
    shutil.copy(src.parent / "Bird_Skin.png", tmp_path / "Bird_Skin.png")
    scene, report = mm3d2x.read(renamed)
    reference, _ = mm3d2x.read(src)
    assert scene.source.format.lower() == "mm3d"
    assert _counts(scene) == _counts(reference)
    assert scene.textures[0].resolved is not None  # textures still beside the file
    warning = next(e for e in report if e.code == "format-mismatch")
    assert "'.glb'" in warning.message and "MM3D" in warning.message


def test_glb_named_mm3d_and_bytes_are_read_as_gltf(tmp_path: Path) -> None:
    fox = foreign("Fox.glb")
    renamed = tmp_path / "Fox.mm3d"
    shutil.copy(fox, renamed)
    scene, report = mm3d2x.read(renamed)
    reference, _ = mm3d2x.read(fox)
    assert _counts(scene) == _counts(reference)
    assert any(e.code == "format-mismatch" for e in report)
    from_bytes, report = mm3d2x.read(fox.read_bytes())  # default format: MM3D
    assert _counts(from_bytes) == _counts(reference)
    assert any(e.code == "format-mismatch" for e in report)


def test_gltf_json_with_another_extension_is_read_as_gltf(tmp_path: Path) -> None:
    simple = foreign("SimpleSkin.gltf")
    renamed = tmp_path / "SimpleSkin.mm3d"
    renamed.write_bytes(b"\xef\xbb\xbf\n  " + simple.read_bytes())
    scene, report = mm3d2x.read(renamed)
    assert _counts(scene) == _counts(mm3d2x.read(simple)[0])
    assert any("glTF JSON" in e.message for e in report if e.code == "format-mismatch")


def test_usd_content_under_another_name_is_a_clear_error(tmp_path: Path) -> None:
    usda = foreign("handmade_skinned_quad.usda")
    renamed = tmp_path / "quad.glb"
    shutil.copy(usda, renamed)
    with pytest.raises(FormatError) as info:
        mm3d2x.read(renamed)
    message = str(info.value)
    assert "quad.glb" in message and "usda" in message and "rename it to .usda" in message


def test_agreeing_or_unknown_content_keeps_the_extensions_reader(tmp_path: Path) -> None:
    junk = tmp_path / "junk.glb"
    junk.write_bytes(b"\x00\x01 not a model at all")
    with pytest.raises(FormatError, match="junk.glb"):
        mm3d2x.read(junk)
    _, report = mm3d2x.read(shared_sample("ms3d_bird"))
    assert not any(e.code == "format-mismatch" for e in report)


# -- installation routes and licence -----------------------------------------------------

def test_make_demo_installs_without_the_dev_extra(tmp_path: Path) -> None:
    make = shutil.which("make")
    require(make is not None, "make")
    proc = subprocess.run([str(make), "-n", "demo", f"VENV={tmp_path / 'venv'}"], cwd=ROOT,
                          capture_output=True, text=True, check=True)
    installs = [line for line in proc.stdout.splitlines() if "pip install" in line and "-e" in line]
    assert installs, proc.stdout
    assert not any("dev" in line for line in installs)
    proc = subprocess.run([str(make), "-n", "install", f"VENV={tmp_path / 'venv'}"], cwd=ROOT,
                          capture_output=True, text=True, check=True)
    assert any(".[dev" in line for line in proc.stdout.splitlines())


def test_readme_documents_pip_and_pipx_routes() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Installing", 1)[1].split("\n## ", 1)[0]
    assert re.search(r"^pip install \.\s", section, re.MULTILINE)
    assert re.search(r"^pipx install \.\s", section, re.MULTILINE)
    assert "'.[preview]'" in section


def test_license_file_matches_pyproject() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert project["license"] == "MIT"
    assert "LICENSE" in project["license-files"]
    text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert text.startswith("MIT License\n")
    assert "Permission is hereby granted, free of charge" in text
    assert 'THE SOFTWARE IS PROVIDED "AS IS"' in text
