"""The command line end to end: info (text and JSON), conversion, exit codes, reports,
and that a failed run leaves nothing behind."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from conftest import BUNDLED_SAMPLES, foreign, require, run_cli, shared_sample
from pygltflib import GLTF2

# Counts from each sample's MANIFEST.md (the section headers as stored), independent of us.
MANIFEST_COUNTS = {
    "cal3d_cally": dict(vertices=1844, triangles=3342, groups=17, materials=4, textures=0,
                        joints=37, points=0, skeletal_clips=1, frame_clips=0),
    "md2_faerie": dict(vertices=366, triangles=654, groups=1, materials=1, textures=1,
                       joints=0, points=0, skeletal_clips=0, frame_clips=16),
    "md3_teleporter": dict(vertices=730, triangles=692, groups=4, materials=2, textures=2,
                           joints=0, points=1, skeletal_clips=0, frame_clips=1),
    "mm3d_model_equal_test": dict(vertices=24, triangles=36, groups=3, materials=3, textures=3,
                                  joints=3, points=1, skeletal_clips=2, frame_clips=2),
    "mm3d_model_hidden_test": dict(vertices=296, triangles=588, groups=0, materials=0,
                                   textures=0, joints=0, points=0, skeletal_clips=0,
                                   frame_clips=0),
    "ms3d_bird": dict(vertices=142, triangles=250, groups=1, materials=1, textures=1, joints=12,
                      points=0, skeletal_clips=1, frame_clips=0),
    "obj_spider": dict(vertices=762, triangles=1368, groups=24, materials=5, textures=5,
                       joints=0, points=0, skeletal_clips=0, frame_clips=0),
}
MANIFEST_VERSIONS = {"mm3d_model_equal_test": "1.5", "mm3d_model_hidden_test": "1.5"}


@pytest.mark.parametrize("folder", sorted(MANIFEST_COUNTS))
def test_info_json_counts_match_manifest(folder: str, capsys: pytest.CaptureFixture[str]) -> None:
    path = shared_sample(folder)
    code, out, _ = run_cli("info", str(path), "--json", capsys=capsys)
    assert code == 0
    doc = json.loads(out)
    assert doc["schema"] == 1
    assert doc["version"] == MANIFEST_VERSIONS.get(folder, "1.7")
    assert doc["counts"] == MANIFEST_COUNTS[folder]
    assert all(isinstance(v, int) for v in doc["counts"].values())
    # The section table: offsets ascend and end at the file size.
    offsets = [s["offset"] for s in doc["sections"]]
    assert offsets == sorted(offsets)
    assert doc["sections"][-1]["code"] == 0x3FFF
    assert doc["sections"][-1]["offset"] == path.stat().st_size
    for s in doc["sections"]:
        assert (s["element_size"] is not None) == bool(s["type"] & 0x8000) or s["code"] == 0x3FFF


def test_info_model_equal_test_details(capsys: pytest.CaptureFixture[str]) -> None:
    path = shared_sample("mm3d_model_equal_test")
    code, out, _ = run_cli("info", str(path), "--json", capsys=capsys)
    assert code == 0
    doc = json.loads(out)
    # Spec §12.2: its section table as decoded.
    table = {s["code"]: (s["type"], s["offset"], s["count"]) for s in doc["sections"]}
    assert table[0x1001] == (0x1001, 126, 2)
    assert table[0x0001] == (0x8001, 168, 24)
    assert table[0x0142] == (0x0142, 3021, 3)
    assert table[0x0326] == (0x0326, 14383, 2)
    clips = {c["id"]: c for c in doc["clips"]}
    assert [c["name"] for c in doc["clips"]] == ["updown", "rotate", "updown", "rotate"]
    assert clips["skeletal_0"]["fps"] == 30 and clips["skeletal_0"]["frames"] == 20
    assert clips["skeletal_1"]["fps"] == 15 and clips["skeletal_1"]["frames"] == 8
    assert clips["skeletal_1"]["duration"] == pytest.approx(8 / 15)
    # Pre-1.7: stored loop bit 0, looped by default as its authors saw it.
    assert all(not c["loop"] and c["effective_loop"] for c in doc["clips"])
    assert clips["skeletal_0"]["rotation_keys"] + clips["skeletal_0"]["translation_keys"] == 37
    assert [j["name"] for j in doc["joints"]] == ["Joint 1", "Joint 2", "Joint 3"]
    assert [j["parent"] for j in doc["joints"]] == [-1, 0, 1]
    assert doc["metadata"] == [["key_1", "Value A"], ["key_2", "Value B"]]

    code, out, _ = run_cli("info", str(path), "--json", "--no-legacy-loop", capsys=capsys)
    assert not any(c["effective_loop"] for c in json.loads(out)["clips"])


def test_info_text_lists_joint_tree_and_clips(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_cli("info", str(shared_sample("cal3d_cally")), capsys=capsys)
    assert code == 0
    assert "MM3D 1.7" in out
    assert "cally_walk" in out and "32 frames @ 30.0 fps" in out
    # Children are indented under their parent.
    lines = out.splitlines()
    root = next(i for i, line in enumerate(lines) if line.strip().startswith("Cally "))
    assert len(lines[root + 1]) - len(lines[root + 1].lstrip()) > len(lines[root]) - len(
        lines[root].lstrip()
    )


def test_info_reports_missing_texture(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_cli("info", str(shared_sample("obj_spider")), "--json", capsys=capsys)
    assert code == 0
    doc = json.loads(out)
    found = {t["path"]: t["found"] for t in doc["textures"]}
    assert found[".\\engineflare1.jpg0000"] is False
    assert found[".\\SpiderTex.jpg"] is True
    assert any(w["code"] == "texture-missing" for w in doc["warnings"])


def test_info_resolved_is_absolute(monkeypatch: pytest.MonkeyPatch,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    sample = shared_sample("obj_spider")
    monkeypatch.chdir(sample.parent.parent)  # the model named by a relative path
    code, out, _ = run_cli("info", str(Path(sample.parent.name, sample.name)), "--json",
                           capsys=capsys)
    assert code == 0
    doc = json.loads(out)
    assert doc["format"] == "mm3d"
    texture = next(t for t in doc["textures"] if t["path"] == ".\\SpiderTex.jpg")
    assert Path(texture["resolved"]).is_absolute()
    assert Path(texture["resolved"]) == sample.parent.resolve() / "SpiderTex.jpg"
    assert texture["found"] is True and texture["embedded"] is False
    material = next(m for m in doc["materials"] if m["texture"] and m["texture"]["found"])
    assert Path(material["texture"]["resolved"]).is_absolute()
    missing = next(t for t in doc["textures"] if t["path"] == ".\\engineflare1.jpg0000")
    assert missing == {"index": missing["index"], "path": ".\\engineflare1.jpg0000",
                       "resolved": None, "found": False, "embedded": False}


@pytest.mark.parametrize(("name", "fmt"), [("CesiumMan.glb", "gltf"),
                                           ("CesiumMan_usdwg.usdz", "usd")])
def test_info_embedded_images_are_found(name: str, fmt: str,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    """Images inside the file (a .glb buffer, a .usdz member) are found and embedded;
    the format name is lower-case, as for MM3D."""
    path = foreign(name)
    if fmt == "gltf":  # the container's own account of its image, read independently
        images = GLTF2().load(str(path)).images
        assert images and all(i.bufferView is not None and not i.uri for i in images)
    else:
        with zipfile.ZipFile(path) as package:
            assert any(n.lower().endswith((".png", ".jpg", ".jpeg")) for n in package.namelist())
    code, out, _ = run_cli("info", str(path), "--json", capsys=capsys)
    assert code == 0
    doc = json.loads(out)
    assert doc["format"] == fmt
    assert doc["textures"]
    for texture in doc["textures"]:
        assert texture["found"] is True and texture["embedded"] is True
    assert not any(w["code"] == "texture-missing" for w in doc["warnings"])
    code, out, _ = run_cli("info", str(path), capsys=capsys)
    assert code == 0 and {"gltf": "glTF", "usd": "USD"}[fmt] in out.splitlines()[0]


def test_info_bad_file_exits_1_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.mm3d"
    bad.write_bytes(b"NOTMM3D!" + bytes(20))
    code, out, err = run_cli("info", str(bad), capsys=capsys)
    assert code == 1
    assert out == ""
    assert len(err.strip().splitlines()) == 1 and "bad.mm3d" in err

    missing = tmp_path / "missing.mm3d"
    code, _, err = run_cli("info", str(missing), capsys=capsys)
    assert code == 1 and "missing.mm3d" in err


def test_usage_errors_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert run_cli(capsys=capsys)[0] == 2
    assert run_cli("info", capsys=capsys)[0] == 2
    src = shared_sample("ms3d_bird")
    assert run_cli(str(src), str(tmp_path / "out.xyz"), capsys=capsys)[0] == 2
    assert run_cli(str(src), str(tmp_path / "o.glb"), "--scale", "-1", capsys=capsys)[0] == 2
    code, _, err = run_cli(str(src), str(tmp_path / "o.glb"), "--clips", "nope", capsys=capsys)
    assert code == 2 and "nope" in err
    assert not list(tmp_path.iterdir())


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    import mm3d2x

    code, out, _ = run_cli("--version", capsys=capsys)
    assert code == 0 and out.strip() == f"mm3d2x {mm3d2x.__version__}"


@pytest.mark.parametrize("suffix", [".glb", ".gltf", ".usda", ".usdc", ".usdz", ".mm3d"])
def test_convert_bundled_sample(suffix: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = BUNDLED_SAMPLES / "cally" / "cally.mm3d"
    out = tmp_path / ("cally" + suffix)
    report = tmp_path / "report.json"
    code, _, err = run_cli(str(src), str(out), "--report", str(report), capsys=capsys)
    assert code == 0, err
    assert out.is_file() and out.stat().st_size > 0
    doc = json.loads(report.read_text())
    assert doc["ok"] is True
    # Nothing but the outputs (and the report) was left in the folder.
    leftovers = {p.name for p in tmp_path.iterdir()} - {out.name, "report.json"}
    if suffix == ".gltf":
        leftovers -= {p.name for p in tmp_path.iterdir() if p.suffix in (".bin", ".png", ".jpg")}
    assert not leftovers


def test_bad_input_leaves_no_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "broken.mm3d"
    data = shared_sample("ms3d_bird").read_bytes()
    src.write_bytes(data[: len(data) // 2])
    out = tmp_path / "broken.glb"
    report = tmp_path / "r.json"
    code, _, err = run_cli(str(src), str(out), "--report", str(report), capsys=capsys)
    assert code == 1
    assert "broken.mm3d" in err
    assert not out.exists()
    assert {p.name for p in tmp_path.iterdir()} == {"broken.mm3d", "r.json"}
    doc = json.loads(report.read_text())
    assert doc["ok"] is False and doc["error"]["file"].endswith("broken.mm3d")


def test_unwritable_output_exits_3(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = shared_sample("ms3d_bird")
    code, _, err = run_cli(str(src), str(tmp_path / "no" / "such" / "dir" / "x.glb"), capsys=capsys)
    assert code == 3, err


def test_missing_texture_converts_with_warning(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    work = tmp_path / "model"
    work.mkdir()
    shutil.copy(shared_sample("ms3d_bird"), work / "Bird.mm3d")  # texture not copied
    code, _, err = run_cli(str(work / "Bird.mm3d"), str(tmp_path / "bird.glb"), capsys=capsys)
    assert code == 0
    assert "texture-missing" in err
    assert (tmp_path / "bird.glb").is_file()
    # -q silences warnings.
    code, _, err = run_cli(str(work / "Bird.mm3d"), str(tmp_path / "bird2.glb"), "-q", capsys=capsys)
    assert code == 0 and err == ""


def test_texture_dir_option_finds_texture(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    work = tmp_path / "model"
    work.mkdir()
    shutil.copy(shared_sample("ms3d_bird"), work / "Bird.mm3d")
    textures = tmp_path / "tex"
    textures.mkdir()
    shutil.copy(shared_sample("ms3d_bird").parent / "Bird_Skin.png", textures / "bird_skin.PNG")
    code, out, _ = run_cli("info", str(work / "Bird.mm3d"), "--json", "--texture-dir", str(textures),
                           capsys=capsys)
    assert code == 0
    assert json.loads(out)["textures"][0]["found"] is True


def test_console_script_runs() -> None:
    exe = Path(sys.executable).parent / "mm3d2x"
    require(exe.exists(), "the mm3d2x console script (pip install -e .)")
    proc = subprocess.run([str(exe), "--version"], capture_output=True, text=True, check=False)
    assert proc.returncode == 0 and proc.stdout.startswith("mm3d2x ")
