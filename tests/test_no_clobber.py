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


def test_a_glb_is_staged_beside_itself_without_a_folder(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A .glb (one file) is written to a temporary file beside it and moved into place:
    no staging folder, nothing left behind when the write fails, a stale file of a
    killed run removed, and permissions as a .gltf written into a folder gets."""
    from mm3d2x import atomic
    from mm3d2x.gltf.write import writer

    model = bird(tmp_path / "in")
    out = tmp_path / "out"
    out.mkdir()
    dead = out / ".m.glb.999999999.0123456789ab.tmp"  # a killed run's staged glb
    dead.write_bytes(b"partial")

    def no_folder(*args: object, **kwargs: object) -> str:
        raise AssertionError("a staging folder was made for a .glb")

    with monkeypatch.context() as patch:
        patch.setattr(atomic.tempfile, "mkdtemp", no_folder)
        mm3d2x.convert(model, out / "m.glb")
    assert [p.name for p in out.iterdir()] == ["m.glb"]
    mm3d2x.convert(model, out / "m.gltf")
    assert (out / "m.glb").stat().st_mode == (out / "m.gltf").stat().st_mode
    assert mm3d2x.read(out / "m.glb")[0].triangle_count == mm3d2x.read(model)[0].triangle_count

    def disk_full(self: object, stream: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(writer.Document, "write_glb", disk_full)
    before = snapshot(out)
    with pytest.raises(mm3d2x.MM3DError, match="No space left"):
        mm3d2x.convert(model, out / "m.glb")
    with pytest.raises(mm3d2x.MM3DError, match="No space left"):
        mm3d2x.convert(model, out / "new.glb")
    assert snapshot(out) == before and not (out / "new.glb").exists()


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


def test_a_clip_file_that_would_be_the_input_is_refused_before_writing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = bird(tmp_path / "in")
    clip_input = model.with_name("o.Keyframe.mm3d")  # the one clip of the bird is "Keyframe"
    model.rename(clip_input)
    before = snapshot(tmp_path)
    code, err = run(str(clip_input), str(tmp_path / "in" / "o.mm3d"), "--split-clips",
                    "--report", str(tmp_path / "r.json"), capsys=capsys)
    assert code == 2 and "clip file" in err and "o.Keyframe.mm3d" in err
    assert snapshot(tmp_path) == before | {"r.json": (tmp_path / "r.json").read_bytes()}
    assert json.loads((tmp_path / "r.json").read_text())["files_written"] == []


def test_a_clip_files_side_files_never_replace_what_the_input_references(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = bird(tmp_path / "in")
    folder = tmp_path / "in" / "o.Keyframe_textures"  # the clip file's own texture folder
    folder.mkdir()
    shutil.move(tmp_path / "in" / "Bird_Skin.png", folder / "Bird_Skin.png")
    before = snapshot(tmp_path)
    code, err = run(str(model), str(tmp_path / "in" / "o.gltf"), "--split-clips",
                    "--texture-dir", str(folder), capsys=capsys)
    assert code == 2 and "o.Keyframe_textures" in err
    assert snapshot(tmp_path) == before
    code, err = run(str(model), str(tmp_path / "in" / "o.gltf"), "--texture-dir", str(folder),
                    capsys=capsys)
    assert code == 0, err  # without --split-clips that folder is nobody's


def test_a_gltf_input_whose_buffer_is_a_clip_files_buffer_is_refused(tmp_path: Path) -> None:
    work = tmp_path / "w"
    work.mkdir()
    mm3d2x.convert(bird(tmp_path / "in"), work / "in.gltf")
    doc = json.loads((work / "in.gltf").read_text())
    (work / "in.bin").rename(work / "out.Keyframe.bin")
    doc["buffers"][0]["uri"] = "out.Keyframe.bin"
    (work / "in.gltf").write_text(json.dumps(doc))
    before = snapshot(work)
    with pytest.raises(UsageError, match="out.Keyframe.bin"):
        mm3d2x.convert(work / "in.gltf", work / "out.gltf", split_clips=True)
    assert snapshot(work) == before


@pytest.mark.parametrize("report_name", ["o.Keyframe.glb", "o.glb", "o_textures/r.json"])
def test_a_report_that_would_be_a_file_the_output_writes_is_refused(
        report_name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = bird(tmp_path / "in")
    out = tmp_path / "out"
    (out / "o_textures").mkdir(parents=True)
    output = out / ("o.gltf" if "textures" in report_name else "o.glb")
    before = snapshot(tmp_path)
    code, err = run(str(model), str(output), "--split-clips", "--report", str(out / report_name),
                    capsys=capsys)
    assert code == 2 and "report" in err and report_name.split("/")[0] in err
    assert snapshot(tmp_path) == before


def test_check_outputs_owns_the_clip_files_and_their_side_files(tmp_path: Path) -> None:
    clip = tmp_path / "o.walk.gltf"
    for owned in (clip, tmp_path / "o.walk.bin", tmp_path / "o.walk_textures" / "a.png"):
        with pytest.raises(UsageError, match="clip file"):
            check_outputs([tmp_path / "o.gltf"], [owned], clip_files=[clip])
        with pytest.raises(UsageError, match="report"):
            check_outputs([tmp_path / "o.gltf"], [], report=owned, clip_files=[clip])
    check_outputs([tmp_path / "o.gltf"], [tmp_path / "o.run.gltf"], report=tmp_path / "r.json",
                  clip_files=[clip])


@pytest.mark.parametrize("suffix", [".gltf", ".usda", ".mm3d"])
def test_a_rewrite_leaves_exactly_its_own_files_in_the_texture_folder(
        suffix: str, tmp_path: Path) -> None:
    model = bird(tmp_path / "in")
    source = model
    if suffix == ".mm3d":  # an .mm3d output writes only the images the source carries
        source = tmp_path / "in" / "b.glb"
        mm3d2x.convert(model, source)
    out = tmp_path / "out"
    out.mkdir()
    mm3d2x.convert(source, out / ("m" + suffix))
    textures = out / "m_textures"
    (textures / "Old.png").write_bytes(b"an image of an earlier write")
    (textures / "sub").mkdir()
    (textures / "sub" / "deep.png").write_bytes(b"older still")
    mm3d2x.convert(source, out / ("m" + suffix))
    assert snapshot(textures) == {"Bird_Skin.png": (tmp_path / "in" / "Bird_Skin.png").read_bytes()}


def test_a_rewrite_without_textures_removes_the_folder_and_buffer_it_owned(
        tmp_path: Path) -> None:
    model = bird(tmp_path / "in")
    out = tmp_path / "out"
    out.mkdir()
    mm3d2x.convert(model, out / "m.gltf")
    assert (out / "m_textures" / "Bird_Skin.png").is_file()
    (tmp_path / "in" / "Bird_Skin.png").unlink()  # now the model's texture is missing
    mm3d2x.convert(model, out / "m.gltf")
    assert sorted(p.name for p in out.iterdir()) == ["m.bin", "m.gltf"]
    doc = json.loads((out / "m.gltf").read_text())
    assert "images" not in doc


def test_a_texture_folder_that_is_a_symlink_is_replaced_not_followed(tmp_path: Path) -> None:
    model = bird(tmp_path / "in")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "Bird_Skin.png").write_bytes(b"not the output's")
    (elsewhere / "keep.txt").write_bytes(b"the user's")
    before = snapshot(elsewhere)
    out = tmp_path / "out"
    out.mkdir()
    os.symlink(elsewhere, out / "m_textures")
    mm3d2x.convert(model, out / "m.usda")
    assert snapshot(elsewhere) == before
    assert not (out / "m_textures").is_symlink()
    assert snapshot(out / "m_textures") == {
        "Bird_Skin.png": (tmp_path / "in" / "Bird_Skin.png").read_bytes()}


def test_a_failing_write_restores_the_texture_folders_it_would_replace(tmp_path: Path) -> None:
    model = bird(tmp_path / "in")
    out = tmp_path / "out"
    out.mkdir()
    mm3d2x.convert(model, out / "m.gltf", split_clips=True)
    for folder in ("m_textures", "m.Keyframe_textures"):
        (out / folder / "Old.png").write_bytes(b"earlier")
    (out / "m.Keyframe.gltf").unlink()
    (out / "m.Keyframe.gltf").mkdir()  # a folder where the clip file must go: the commit fails
    before = snapshot(out)
    with pytest.raises(mm3d2x.MM3DError):
        mm3d2x.convert(model, out / "m.gltf", split_clips=True)
    assert snapshot(out) == before
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
    (out / "m.Keyframe.gltf").rmdir()
    mm3d2x.convert(model, out / "m.gltf", split_clips=True)
    for folder in ("m_textures", "m.Keyframe_textures"):
        assert sorted(p.name for p in (out / folder).iterdir()) == ["Bird_Skin.png"]
