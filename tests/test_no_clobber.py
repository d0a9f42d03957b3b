"""Outputs never clobber: side files have names derived from the output, no other file
is created or replaced, an output (side file, report) that would be an input is a usage
error before anything is written, and staging never outlives a killed run."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import pytest
from conftest import shared_sample

import mm3d2x
from mm3d2x.cli import main
from mm3d2x.outputs import check_outputs, side_paths
from mm3d2x.report import UsageError


def run(*argv: str, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = main(list(argv))
    return code, capsys.readouterr().err


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def bird(folder: Path) -> Path:
    """The bird sample and its texture copied into ``folder``."""
    src = shared_sample("ms3d_bird")
    folder.mkdir(exist_ok=True)
    shutil.copy(src, folder / "Bird.mm3d")
    shutil.copy(src.parent / "Bird_Skin.png", folder / "Bird_Skin.png")
    return folder / "Bird.mm3d"


@pytest.mark.parametrize("suffix, side", [
    (".gltf", {"m.gltf", "m.bin", "m_textures/Bird_Skin.png"}),
    (".usda", {"m.usda", "m_textures/Bird_Skin.png"}),
    (".usdc", {"m.usdc", "m_textures/Bird_Skin.png"}),
    (".glb", {"m.glb"}),
    (".usdz", {"m.usdz"}),
])
def test_side_files_are_named_after_the_output_and_nothing_else_changes(
        suffix: str, side: set[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = bird(tmp_path / "in")
    out = tmp_path / "out"
    out.mkdir()
    users = {"Bird_Skin.png": b"the user's own image", "model.bin": b"the user's buffer",
             "skin.png": b"another image", "textures/Bird_Skin.png": b"a shared folder"}
    for name, data in users.items():
        (out / name).parent.mkdir(exist_ok=True)
        (out / name).write_bytes(data)
    for _ in range(2):  # a second run replaces exactly the same files
        code, err = run(str(model), str(out / ("m" + suffix)), capsys=capsys)
        assert code == 0, err
        files = snapshot(out)
        assert set(files) == side | set(users)
        assert all(files[name] == data for name, data in users.items())


def test_mm3d_output_writes_carried_images_into_its_own_folder(tmp_path: Path) -> None:
    model = bird(tmp_path / "in")
    mm3d2x.convert(model, tmp_path / "in" / "b.glb")
    out = tmp_path / "out"
    out.mkdir()
    (out / "Bird_Skin.png").write_bytes(b"user")
    mm3d2x.convert(tmp_path / "in" / "b.glb", out / "m.mm3d")
    assert (out / "Bird_Skin.png").read_bytes() == b"user"
    assert sorted(p.name for p in (out / "m_textures").iterdir()) == ["Bird_Skin.png"]
    scene, report = mm3d2x.read(out / "m.mm3d")
    assert scene.textures[0].path == ".\\m_textures\\Bird_Skin.png"
    assert scene.textures[0].resolved == out / "m_textures" / "Bird_Skin.png"


def test_a_gltf_output_whose_buffer_is_the_inputs_buffer_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    work = tmp_path / "w"
    work.mkdir()
    mm3d2x.convert(shared_sample("ms3d_bird"), work / "in.gltf")
    doc = json.loads((work / "in.gltf").read_text())
    (work / "in.bin").rename(work / "out.bin")
    doc["buffers"][0]["uri"] = "out.bin"
    (work / "in.gltf").write_text(json.dumps(doc))
    before = snapshot(work)
    code, err = run(str(work / "in.gltf"), str(work / "out.gltf"), capsys=capsys)
    assert code == 2 and "out.bin" in err
    assert snapshot(work) == before


@pytest.mark.parametrize("spelling", ["same", "dotdot", "symlink"])
def test_output_that_is_the_input_is_refused(
        spelling: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = bird(tmp_path / "in")
    os.symlink(model, tmp_path / "link.mm3d")
    output = {"same": model, "dotdot": tmp_path / "in" / ".." / "in" / "Bird.mm3d",
              "symlink": tmp_path / "link.mm3d"}[spelling]
    before = snapshot(tmp_path)
    code, err = run(str(model), str(output), capsys=capsys)
    assert code == 2 and "input" in err
    assert snapshot(tmp_path) == before


def test_a_report_that_would_replace_the_input_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = bird(tmp_path / "in")
    before = snapshot(tmp_path)
    code, err = run(str(model), str(tmp_path / "o.glb"), "--report", str(model), capsys=capsys)
    assert code == 2 and "report" in err
    assert snapshot(tmp_path) == before
    code, err = run(str(model), str(tmp_path / "o.glb"), "--report",
                    str(tmp_path / "in" / "Bird_Skin.png"), capsys=capsys)
    assert code == 2
    assert snapshot(tmp_path) == before


def test_an_output_whose_texture_folder_holds_an_input_texture_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = bird(tmp_path / "in")
    (tmp_path / "in" / "m_textures").mkdir()
    shutil.move(tmp_path / "in" / "Bird_Skin.png", tmp_path / "in" / "m_textures" / "Bird_Skin.png")
    scene, _ = mm3d2x.read(model.read_bytes(), base_dir=tmp_path / "in",
                           texture_dir=[tmp_path / "in" / "m_textures"])
    assert scene.textures[0].resolved is not None
    before = snapshot(tmp_path)
    with pytest.raises(UsageError, match="m_textures"):
        mm3d2x.write(scene, tmp_path / "in" / "m.gltf")
    assert snapshot(tmp_path) == before


def test_check_outputs_allows_unrelated_files(tmp_path: Path) -> None:
    check_outputs([tmp_path / "a.gltf"], [tmp_path / "b.gltf", tmp_path / "a_textures.png"])
    assert side_paths(tmp_path / "a.gltf") == [tmp_path / "a.gltf", tmp_path / "a.bin",
                                               tmp_path / "a_textures"]


def test_stale_staging_of_a_killed_run_is_removed(tmp_path: Path) -> None:
    model = bird(tmp_path / "in")
    dead = tmp_path / ".m.glb.999999999.abcd.tmp"  # no such process
    alive = tmp_path / f".m.glb.{os.getppid()}.efgh.tmp"  # a running process's
    for folder in (dead, alive):
        folder.mkdir()
        (folder / "m.glb").write_bytes(b"partial")
    mm3d2x.convert(model, tmp_path / "m.glb")
    assert not dead.exists() and alive.exists()
    assert {p.name for p in tmp_path.iterdir()} == {"in", "m.glb", alive.name}


def test_usdz_staging_stays_beside_the_output(tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    model = bird(tmp_path / "in")
    private = tmp_path / "tmpdir"
    private.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(private))
    monkeypatch.setenv("TMPDIR", str(private))
    (tmp_path / "out").mkdir()
    mm3d2x.convert(model, tmp_path / "out" / "m.usdz")
    assert list(private.iterdir()) == []
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["m.usdz"]
