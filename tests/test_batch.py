"""``mm3d2x batch`` and :func:`mm3d2x.batch.convert_many`: a library of the shared
samples in nested folders plus broken and costly files; isolation, reports, the
manifest, determinism, collisions, strictness, interruption."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import zipfile
from pathlib import Path

import pytest
from batch_models import (
    copy_sample,
    memory_hungry_file,
    png,
    random_bytes_file,
    sample_library,
    slow_file,
    textured_file,
    truncated_file,
)

import mm3d2x
from mm3d2x.batch import BatchInterrupted, InlineExecutor, InputReport, convert_many
from mm3d2x.batch.manifest import MANIFEST_NAME
from mm3d2x.cli import main
from mm3d2x.limits import Limits

FORMATS = "glb,gltf,usdz"


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def tree(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` (the manifest aside) by relative path."""
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name != MANIFEST_NAME}


@pytest.fixture(scope="module")
def library(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("library")
    sample_library(root)
    truncated_file(root / "broken" / "truncated.mm3d")
    random_bytes_file(root / "broken" / "noise.MM3D")  # upper case: still an input
    slow_file(root / "costly" / "slow.mm3d")
    memory_hungry_file(root / "costly")
    return root


@pytest.fixture(scope="module")
def first_run(library: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[int, Path, dict]:
    out = tmp_path_factory.mktemp("out") / "converted"
    report = out.parent / "batch.json"
    code = main(["batch", str(library), "-o", str(out), "--to", FORMATS, "-j", "2",
                 "--timeout", "3", "--max-memory", "800M", "--report", str(report), "-q",
                 # past the default pixel limit, so that the bomb reaches the memory cap
                 "--max-image-pixels", "400000000"])
    return code, out, json.loads(report.read_text())


def by_name(doc: dict) -> dict[str, dict]:
    return {item["name"]: item for item in doc["inputs"]}


def test_a_failure_has_the_same_code_in_batch_and_single_file_reports(tmp_path: Path) -> None:
    """The batch report's error and the single-file ``--report`` error object name the
    same failure with the same code (the error class's own)."""
    broken = tmp_path / "in"
    truncated_file(broken / "truncated.mm3d")
    random_bytes_file(broken / "noise.mm3d")
    batch_report = tmp_path / "batch.json"
    assert main(["batch", str(broken), "-o", str(tmp_path / "out"), "--to", "glb",
                 "--executor", "inline", "--report", str(batch_report), "-q"]) == 1
    batch_errors = {item["name"]: item["error"]
                    for item in json.loads(batch_report.read_text())["inputs"]}
    single_errors = {}
    for name in ("truncated.mm3d", "noise.mm3d"):
        report = tmp_path / f"{name}.json"
        assert main([str(broken / name), str(tmp_path / f"{name}.glb"),
                     "--report", str(report)]) == 1
        single_errors[name] = json.loads(report.read_text())["error"]
    assert {n: e["code"] for n, e in batch_errors.items()} \
        == {n: e["code"] for n, e in single_errors.items()} \
        == {"truncated.mm3d": "truncated", "noise.mm3d": "bad-magic"}
    for name, error in single_errors.items():
        assert error["type"] == batch_errors[name]["type"]
        assert error["offset"] == batch_errors[name]["offset"]


@pytest.mark.slow
def test_good_files_converted_bad_ones_reported(first_run: tuple[int, Path, dict],
                                                library: Path) -> None:
    code, out, doc = first_run
    assert code == 1
    items = by_name(doc)
    assert sorted(items) == sorted(p.relative_to(library).as_posix()
                                   for p in library.rglob("*") if p.suffix.lower() == ".mm3d")
    bad = {"broken/truncated.mm3d": "truncated", "broken/noise.MM3D": "bad-magic",
           "costly/slow.mm3d": "time-limit", "costly/hungry.mm3d": "memory-limit"}
    for name, item in items.items():
        if name in bad:
            assert item["status"] == "failed", name
            assert item["error"]["code"] == bad[name], (name, item["error"])
            assert item["error"]["message"]
            assert item["files"] == []
            assert not (out / name).with_suffix(".glb").exists()
        else:
            assert item["status"] == "converted", (name, item["error"])
    assert items["broken/truncated.mm3d"]["error"]["section"]
    assert items["broken/truncated.mm3d"]["error"]["offset"] is not None
    assert items["broken/noise.MM3D"]["error"]["offset"] == 0
    assert doc["counts"] == {"converted": len(items) - 4, "skipped": 0, "failed": 4,
                             "interrupted": 0}


@pytest.mark.slow
def test_outputs_mirror_the_tree_and_match_the_single_file_command(
        first_run: tuple[int, Path, dict], library: Path, tmp_path: Path) -> None:
    _code, out, doc = first_run
    item = by_name(doc)["people/cally/cally.mm3d"]
    assert item["outputs"] == {"glb": "people/cally/cally.glb", "gltf": "people/cally/cally.gltf",
                               "usdz": "people/cally/cally.usdz"}
    for fmt, rel in item["outputs"].items():
        single = tmp_path / f"cally.{fmt}"
        mm3d2x.convert(library / "people/cally/cally.mm3d", single)
        assert (out / rel).read_bytes() == single.read_bytes(), fmt


@pytest.mark.slow
def test_report_lists_every_file_written_with_its_hash(first_run: tuple[int, Path, dict]) -> None:
    _code, out, doc = first_run
    listed: set[str] = set()
    for item in doc["inputs"]:
        for entry in item["files"]:
            assert sha(out / entry["path"]) == entry["sha256"]
            listed.add(entry["path"])
        if item["status"] == "converted":
            assert set(item["outputs"].values()) <= {e["path"] for e in item["files"]}
            assert item["seconds"] > 0 and item["peak_memory"] > 10 << 20
    # Side files (the .gltf's buffer and textures) are listed: nothing on disk is not.
    assert set(tree(out)) == listed
    bird = {e["path"] for e in by_name(doc)["animals/Bird.mm3d"]["files"]}
    assert any(p.endswith(".bin") for p in bird)
    assert any(p.lower().endswith(".png") for p in bird)


@pytest.mark.slow
def test_no_staging_left(first_run: tuple[int, Path, dict]) -> None:
    _code, out, _doc = first_run
    leftovers = [p for p in out.rglob("*") if p.name.startswith(".") and p.name != MANIFEST_NAME]
    assert leftovers == []


@pytest.mark.slow
def test_second_run_skips_everything_and_a_changed_input_redoes_only_itself(
        library: Path, tmp_path: Path) -> None:
    lib = tmp_path / "lib"
    bird = copy_sample("ms3d_bird", lib / "birds")
    copy_sample("md2_faerie", lib / "faerie")
    out = tmp_path / "out"
    first = convert_many([lib], out, FORMATS, jobs=1)
    assert [r.status for r in first.inputs] == ["converted", "converted"]
    before = tree(out)

    again = convert_many([lib], out, FORMATS, jobs=1)
    assert [r.status for r in again.inputs] == ["skipped", "skipped"]
    assert again.exit_code == 0 and tree(out) == before

    # A different input file redoes that input only.
    scene, _ = mm3d2x.read(bird)
    scene.metadata.append(("edited", "yes"))
    mm3d2x.write(scene, lib / "tmp.mm3d")
    os.replace(lib / "tmp.mm3d", bird)
    third = convert_many([lib], out, FORMATS, jobs=1)
    assert {r.name: r.status for r in third.inputs} == {
        "birds/Bird.mm3d": "converted", "faerie/faerie.mm3d": "skipped"}

    # So does a changed texture, and an output that was removed or edited.
    texture = lib / "faerie" / "faerie2.bmp"
    pixels = bytearray(texture.read_bytes())
    pixels[-1] ^= 0xFF
    texture.write_bytes(bytes(pixels))
    (out / "birds" / "Bird.glb").unlink()
    fourth = convert_many([lib], out, FORMATS, jobs=1)
    assert [r.status for r in fourth.inputs] == ["converted", "converted"]
    assert (out / "birds" / "Bird.glb").is_file()

    forced = convert_many([lib], out, FORMATS, jobs=1, force=True)
    assert [r.status for r in forced.inputs] == ["converted", "converted"]


@pytest.mark.slow
def test_same_inputs_give_identical_bytes(first_run: tuple[int, Path, dict], library: Path,
                                          tmp_path: Path) -> None:
    """A second run into another folder, with one worker instead of two, writes the
    same bytes for every output, .usdz included."""
    _code, out, _doc = first_run
    good = [p for p in library.rglob("*.mm3d") if p.parent.name not in ("broken", "costly")]
    again = tmp_path / "again"
    report = convert_many([library], again, FORMATS, jobs=1, timeout=3, max_memory=800 << 20,
                          limits=Limits(max_image_pixels=400_000_000))  # as the first run
    assert len(report.converted) == len(good)
    first, second = tree(out), tree(again)
    assert first.keys() == second.keys()
    assert any(name.endswith(".usdz") for name in first)
    assert [n for n in first if first[n] != second[n]] == []


def test_usdz_timestamps_follow_source_date_epoch(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    bird = copy_sample("ms3d_bird", tmp_path / "in")
    mm3d2x.convert(bird, tmp_path / "plain.usdz")
    with zipfile.ZipFile(tmp_path / "plain.usdz") as zf:
        assert {i.date_time for i in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")  # 2023-11-14 22:13:20 UTC
    mm3d2x.convert(bird, tmp_path / "dated.usdz")
    with zipfile.ZipFile(tmp_path / "dated.usdz") as zf:
        assert {i.date_time for i in zf.infolist()} == {(2023, 11, 14, 22, 13, 20)}
        assert zf.testzip() is None


def two_models_sharing_a_texture_name(root: Path) -> tuple[Path, Path]:
    red = png(root / "red" / "skin.png", (4, 4), (255, 0, 0, 255))
    blue = png(root / "blue" / "skin.png", (4, 4), (0, 0, 255, 255))
    return textured_file(root / "red" / "a.mm3d", red, "a"), \
        textured_file(root / "blue" / "b.mm3d", blue, "b")


@pytest.mark.slow
def test_models_sharing_texture_names_keep_their_own_pixels(tmp_path: Path) -> None:
    from PIL import Image
    from pxr import Usd, UsdShade

    a, b = two_models_sharing_a_texture_name(tmp_path / "src")
    out = tmp_path / "out"
    report = convert_many([a, b], out, "usdc,gltf", jobs=1)  # both land in one folder
    assert report.exit_code == 0, [r.reason for r in report.failed]
    for name, colour in (("a", (255, 0, 0, 255)), ("b", (0, 0, 255, 255))):
        stage = Usd.Stage.Open(str(out / f"{name}.usdc"))
        files = [s.GetInput("file").Get() for p in stage.Traverse()
                 if (s := UsdShade.Shader(p)) and s.GetIdAttr().Get() == "UsdUVTexture"]
        assert len(files) == 1
        with Image.open(out / files[0].path) as img:
            assert img.convert("RGBA").getpixel((0, 0)) == colour, name
        gltf = json.loads((out / f"{name}.gltf").read_text())
        with Image.open(out / gltf["images"][0]["uri"]) as img:
            assert img.convert("RGBA").getpixel((0, 0)) == colour, name


class CollidingExecutor(InlineExecutor):
    """Runs tasks for real, then claims each also wrote ``shared.png`` (a side file
    name two inputs could only share by mistake)."""

    def results(self, tasks):  # type: ignore[no-untyped-def]
        for result in super().results(tasks):
            staged = Path(next(iter(result.staged.values())))
            extra = staged.parent / "shared.png"
            extra.write_bytes(result.name.encode())
            result.staged["shared.png"] = str(extra)
            result.files["shared.png"] = hashlib.sha256(result.name.encode()).hexdigest()
            yield result


def test_a_file_another_input_wrote_is_never_replaced(tmp_path: Path) -> None:
    a, b = two_models_sharing_a_texture_name(tmp_path / "src")
    out = tmp_path / "out"
    report = convert_many([a, b], out, "glb", executor=CollidingExecutor())
    assert [r.status for r in report.inputs] == ["converted", "failed"]
    assert report.inputs[1].error["code"] == "output-collision"
    assert (out / "shared.png").read_bytes() == b"a.mm3d"
    assert not (out / "b.glb").exists()


def test_two_inputs_mapping_to_one_output_is_a_usage_error(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]
                                                           ) -> None:
    src = tmp_path / "src"
    bird = copy_sample("ms3d_bird", src)
    mm3d2x.convert(bird, src / "Bird.glb")  # Bird.mm3d and Bird.glb → Bird.usdc
    out = tmp_path / "out"
    assert main(["batch", str(src), "-o", str(out), "--to", "usdc"]) == 2
    assert "two inputs map to one output" in capsys.readouterr().err
    assert not out.exists()


def test_usage_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bird = copy_sample("ms3d_bird", tmp_path / "src")
    out = str(tmp_path / "out")
    assert main(["batch", str(bird), "-o", out, "--to", "obj"]) == 2
    assert main(["batch", str(tmp_path / "nothing"), "-o", out, "--to", "glb"]) == 2
    assert main(["batch", str(bird), "-o", out, "--to", "glb", "--scale", "-1"]) == 2
    assert main(["batch", str(bird), "-o", out, "--to", "glb", "--executor", "dask"]) == 2
    assert not Path(out).exists()
    capsys.readouterr()


def test_output_folder_not_writable_exits_3(tmp_path: Path) -> None:
    bird = copy_sample("ms3d_bird", tmp_path / "src")
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert main(["batch", str(bird), "-o", str(blocker / "out"), "--to", "glb", "-q"]) == 3


def test_discovery_globs_case_symlink_loops_and_outdir(tmp_path: Path) -> None:
    src = tmp_path / "src"
    copy_sample("ms3d_bird", src / "a")
    shutil.copy(src / "a" / "Bird.mm3d", src / "a" / "UPPER.MM3D")
    (src / "a" / "loop").symlink_to(src, target_is_directory=True)
    (src / "notes.txt").write_text("not a model")
    out = src / "converted"  # inside the source tree: never read as input
    first = convert_many([src], out, "glb", executor="inline")
    assert sorted(r.name for r in first.inputs) == ["a/Bird.mm3d", "a/UPPER.MM3D"]
    assert (out / "a" / "UPPER.glb").is_file()
    second = convert_many([src], out, "glb", executor="inline")
    assert sorted(r.name for r in second.inputs) == ["a/Bird.mm3d", "a/UPPER.MM3D"]
    globbed = convert_many([str(src / "*" / "*.mm3d")], tmp_path / "g", "glb", executor="inline")
    assert [r.name for r in globbed.inputs] == ["a/Bird.mm3d"]


def test_strict_fails_on_a_missing_texture(tmp_path: Path) -> None:
    image = png(tmp_path / "src" / "skin.png", (2, 2), (9, 9, 9, 255))
    model = textured_file(tmp_path / "src" / "m.mm3d", image)
    image.unlink()
    out = tmp_path / "out"
    assert main(["batch", str(model), "-o", str(out), "--to", "glb", "-q"]) == 0
    report = tmp_path / "r.json"
    assert main(["batch", str(model), "-o", str(out), "--to", "glb", "-q", "--strict",
                 "--report", str(report)]) == 1
    item = json.loads(report.read_text())["inputs"][0]
    assert item["status"] == "failed" and item["error"]["code"] == "strict"
    assert item["warnings"] and "skin.png" in item["warnings"][0]["message"]
    # The single-file command too.
    assert main([str(model), str(tmp_path / "one.glb"), "-q"]) == 0
    assert main([str(model), str(tmp_path / "two.glb"), "-q", "--strict"]) == 1


def test_single_file_report_lists_files_written(tmp_path: Path) -> None:
    bird = copy_sample("ms3d_bird", tmp_path / "src")
    report = tmp_path / "report.json"
    assert main([str(bird), str(tmp_path / "bird.gltf"), "--report", str(report), "-q"]) == 0
    written = [Path(p) for p in json.loads(report.read_text())["files_written"]]
    on_disk = sorted(p for p in tmp_path.rglob("*") if p.is_file()
                     and "src" not in p.parts and p != report)
    assert sorted(written) == on_disk
    assert {p.suffix for p in written} >= {".gltf", ".bin", ".png"}


def test_fail_fast_stops_at_the_first_failure(tmp_path: Path) -> None:
    truncated_file(tmp_path / "src" / "a_broken.mm3d")
    copy_sample("ms3d_bird", tmp_path / "src" / "b")
    report = convert_many([tmp_path / "src"], tmp_path / "out", "glb", executor="inline",
                          fail_fast=True)
    assert [r.status for r in report.inputs] == ["failed", "interrupted"]
    assert report.stopped and report.exit_code == 1


@pytest.mark.slow
def test_interrupt_leaves_finished_outputs_and_the_manifest_consistent(tmp_path: Path) -> None:
    src = tmp_path / "src"
    for folder in ("ms3d_bird", "md2_faerie", "cal3d_cally"):
        copy_sample(folder, src / folder)
    out = tmp_path / "out"
    seen: list[InputReport] = []

    def ctrl_c_after_first(item: InputReport) -> None:
        seen.append(item)
        raise KeyboardInterrupt

    with pytest.raises(BatchInterrupted) as stop:
        convert_many([src], out, FORMATS, jobs=2, progress=ctrl_c_after_first)
    report = stop.value.report
    done = [r for r in report.inputs if r.status == "converted"]
    assert len(done) == 1 and report.stopped
    manifest = json.loads((out / MANIFEST_NAME).read_text())["outputs"]
    assert sorted(manifest) == sorted(done[0].outputs.values())
    for entry in manifest.values():
        for rel, digest in entry["files"].items():
            assert sha(out / rel) == digest
    assert not (out / ".mm3d2x-staging").exists()
    resumed = convert_many([src], out, FORMATS, jobs=2)
    assert sorted(r.status for r in resumed.inputs) == ["converted", "converted", "skipped"]


@pytest.mark.slow
def test_plain_progress_one_line_per_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                          ) -> None:
    copy_sample("ms3d_bird", tmp_path / "src" / "a")
    truncated_file(tmp_path / "src" / "b" / "cut.mm3d")
    code = main(["batch", str(tmp_path / "src"), "-o", str(tmp_path / "out"), "--to", "glb",
                 "-j", "1"])
    err = capsys.readouterr().err.splitlines()
    assert code == 1
    assert err[0].startswith("converted") and err[0].endswith("Bird.mm3d")
    assert err[1].startswith("failed") and "cut.mm3d" in err[1] and "[truncated]" in err[1]
    assert err[2].startswith("1 converted, 0 up to date, 1 failed")
    main(["batch", str(tmp_path / "src"), "-o", str(tmp_path / "out"), "--to", "glb", "-q"])
    quiet = capsys.readouterr().err.splitlines()
    assert len(quiet) == 1 and quiet[0].startswith("failed")


@pytest.mark.slow
def test_ctrl_c_on_the_command_line(tmp_path: Path) -> None:
    """SIGINT to a running ``mm3d2x batch`` (as a terminal's Ctrl-C): exit 130, the
    finished output and its manifest entry stay, nothing half-written is left."""
    import signal
    import subprocess
    import sys
    import time

    src = tmp_path / "src"
    copy_sample("ms3d_bird", src / "a")
    slow_file(src / "b" / "slow.mm3d")  # still converting when the signal comes
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "mm3d2x", "batch", str(src), "-o", str(out),
                             "--to", "glb", "-j", "1"], stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    assert proc.stderr is not None
    line = proc.stderr.readline()
    assert line.startswith("converted") and "Bird.mm3d" in line
    time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGINT)  # the whole process group, as a terminal does
    assert proc.wait(timeout=60) == 130
    manifest = json.loads((out / MANIFEST_NAME).read_text())["outputs"]
    assert sorted(manifest) == ["a/Bird.glb"]
    assert sha(out / "a" / "Bird.glb") == manifest["a/Bird.glb"]["files"]["a/Bird.glb"]
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()) == \
        [MANIFEST_NAME, "a/Bird.glb"]
    assert not (out / ".mm3d2x-staging").exists()


def test_summary_table_names_each_failure() -> None:
    import io

    from mm3d2x.batch import BatchReport
    from mm3d2x.batch.progress import BarProgress, summary_text

    report = BatchReport("out", ["glb"], inputs=[
        InputReport("a.mm3d", "a.mm3d", "converted"),
        InputReport("b.mm3d", "b.mm3d", "skipped"),
        InputReport("c.mm3d", "c.mm3d", "failed", error={
            "code": "truncated", "type": "TruncatedError", "message": "ends early",
            "file": "c.mm3d", "section": "groups", "offset": 40})])
    assert summary_text(report).splitlines() == [
        "1 converted, 1 up to date, 1 failed in 0.0 s",
        "  failed: c.mm3d: c.mm3d, section groups, offset 40: ends early [truncated]"]
    stream = io.StringIO()
    bar = BarProgress(stream)
    bar.start(3, 1)
    for item in report.inputs:
        bar.advance(item)
    bar.finish(report)
    text = stream.getvalue()
    for cell in ("converted", "up to date", "failed", "ends early [truncated]"):
        assert cell in text


def test_an_option_for_some_formats_only_is_no_warning(tmp_path: Path) -> None:
    """``--quantize`` in a glb + usdc batch applies to the glb: nothing to say. For a
    usdc-only batch it applies nowhere: one warning, which ``strict`` does not count."""
    bird = copy_sample("ms3d_bird", tmp_path / "src")
    both = convert_many([bird], tmp_path / "both", "glb,usdc", executor="inline",
                        quantize=True, strict=True)
    assert both.exit_code == 0
    assert [w for w in both.inputs[0].warnings if w["code"] == "option-not-applicable"] == []
    usd = convert_many([bird], tmp_path / "usd", "usdc", executor="inline", quantize=True,
                       strict=True)
    assert usd.exit_code == 0
    notes = [w for w in usd.inputs[0].warnings if w["code"] == "option-not-applicable"]
    assert len(notes) == 1 and "--quantize" in notes[0]["message"]


@pytest.mark.slow
def test_a_worker_over_its_time_limit_is_replaced(tmp_path: Path) -> None:
    slow_file(tmp_path / "src" / "a_slow.mm3d")
    copy_sample("ms3d_bird", tmp_path / "src" / "b")
    report = convert_many([tmp_path / "src"], tmp_path / "out", "glb", jobs=1, timeout=1)
    assert [(r.status, r.error and r.error["code"]) for r in report.inputs] == [
        ("failed", "time-limit"), ("converted", None)]
    assert (tmp_path / "out" / "b" / "Bird.glb").is_file()


@pytest.mark.slow
def test_every_format_is_byte_identical_run_to_run(tmp_path: Path) -> None:
    src = tmp_path / "src"
    copy_sample("md3_teleporter", src / "t")
    copy_sample("mm3d_model_equal_test", src / "e")
    formats = "mm3d,glb,gltf,usda,usdc,usd,usdz"
    first = convert_many([src], tmp_path / "one", formats, executor="inline")
    second = convert_many([src], tmp_path / "two", formats, jobs=1)
    assert first.exit_code == second.exit_code == 0
    one, two = tree(tmp_path / "one"), tree(tmp_path / "two")
    assert one.keys() == two.keys() and len(one) >= 14
    assert [n for n in one if one[n] != two[n]] == []
