"""Bounded cost: each input class that used to take unbounded time or memory is
refused with exit 1 (or left out with a warning) before the work is done. Time and
memory figures are measured in benchmarks/bench_safety.py, not here."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from hostile import (
    deep_chain_mm3d,
    fan_scene,
    frames_times_joints_mm3d,
    glb,
    minimal_gltf,
    with_animation,
)
from PIL import Image

import mm3d2x
from mm3d2x.cli import main
from mm3d2x.limits import LimitError, Limits, parent_depths
from mm3d2x.report import FormatError, MM3DError
from mm3d2x.scene import Material, MaterialShading, Texture


def run(*argv: str, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = main(list(argv))
    return code, capsys.readouterr().err


def test_frames_times_joints_is_refused_before_the_bake(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "m.mm3d").write_bytes(frames_times_joints_mm3d(2000, 30000))
    code, err = run(str(tmp_path / "m.mm3d"), str(tmp_path / "m.glb"), capsys=capsys)
    assert code == 1 and "--max-samples" in err and "60000000" in err
    assert not (tmp_path / "m.glb").exists()
    # A smaller claim of the same shape is within the limit.
    (tmp_path / "s.mm3d").write_bytes(frames_times_joints_mm3d(20, 300))
    code, err = run(str(tmp_path / "s.mm3d"), str(tmp_path / "s.glb"), capsys=capsys)
    assert code == 0, err


@pytest.mark.parametrize("end", [1e5, 1e9, float("inf"), 3.4e38])
def test_huge_key_times_are_refused(end: float, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "a.glb").write_bytes(glb(with_animation(minimal_gltf(), end)))
    code, err = run(str(tmp_path / "a.glb"), str(tmp_path / "a.mm3d"), capsys=capsys)
    assert code == 1 and "--max-frames" in err, err
    assert not (tmp_path / "a.mm3d").exists()


def test_an_ordinary_key_time_still_converts(tmp_path: Path) -> None:
    scene, _ = mm3d2x.read(glb(with_animation(minimal_gltf(), 2.0)), format=".glb")
    assert scene.skeletal_clips[0].frame_count == 61


def test_deep_chains_are_refused_and_depths_are_linear(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "c.mm3d").write_bytes(deep_chain_mm3d(1500))
    code, err = run(str(tmp_path / "c.mm3d"), str(tmp_path / "c.usda"), capsys=capsys)
    assert code == 1 and "--max-joint-depth" in err
    assert not (tmp_path / "c.usda").exists()
    chain = np.arange(-1, 99_999, dtype=np.int64)  # 100,000 joints in one chain
    assert np.array_equal(parent_depths(chain), np.arange(100_000))


def test_joint_count_limit(tmp_path: Path) -> None:
    with pytest.raises(LimitError, match="--max-joints"):
        mm3d2x.read(deep_chain_mm3d(50), limits=Limits(max_joints=10))


def test_parent_cycles_are_detected() -> None:
    with pytest.raises(ValueError, match="cycle"):
        parent_depths(np.array([1, 0, -1], np.int64))


def test_a_gltf_node_cycle_is_a_format_error(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    tree = minimal_gltf(nodes=[{"mesh": 0, "children": [1]}, {"children": [0]}])
    (tmp_path / "cycle.glb").write_bytes(glb(tree))
    code, err = run(str(tmp_path / "cycle.glb"), str(tmp_path / "o.mm3d"), capsys=capsys)
    assert code == 1 and "cycle" in err


@pytest.mark.parametrize("stride", [-12, -4, 0, 8, 3, 256, 1.5, "12"])
def test_bad_byte_strides_are_format_errors(stride: object) -> None:
    tree = minimal_gltf()
    tree["bufferViews"][0]["byteStride"] = stride
    with pytest.raises(FormatError, match="byteStride"):
        mm3d2x.read(glb(tree), format=".glb")


@pytest.mark.parametrize("change, words", [
    ({"byteOffset": -4}, "byteOffset"),
    ({"byteOffset": 2}, "byteOffset"),
    ({"count": -1}, "negative"),
    ({"count": 1000}, "past its bufferView"),
])
def test_accessor_ranges_are_checked(change: dict, words: str) -> None:
    tree = minimal_gltf()
    tree["accessors"][0].update(change)
    with pytest.raises(FormatError, match=words):
        mm3d2x.read(glb(tree), format=".glb")


def test_out_of_range_indices_are_a_format_error() -> None:
    tree = minimal_gltf()
    data = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32).tobytes() + \
        np.array([0, 1, 7], np.uint16).tobytes() + b"\0\0"
    import base64
    tree["buffers"][0]["uri"] = "data:application/octet-stream;base64," + \
        base64.b64encode(data).decode()
    with pytest.raises(FormatError, match="indices|index"):
        mm3d2x.read(glb(tree), format=".glb")


def test_counts_without_data_are_refused(tmp_path: Path) -> None:
    tree = minimal_gltf()
    tree["accessors"][0] = {"componentType": 5126, "count": 10**12, "type": "VEC3"}
    with pytest.raises(LimitError, match="--max-elements"):
        mm3d2x.read(glb(tree), format=".glb")


def test_high_valence_smoothing_is_bounded(tmp_path: Path) -> None:
    scene = fan_scene(2000)  # 2000² corner pairs at the shared vertex
    mm3d2x.write(scene, tmp_path / "fan.mm3d")
    with pytest.raises(LimitError, match="valence"):
        mm3d2x.convert(tmp_path / "fan.mm3d", tmp_path / "fan.glb",
                       limits=Limits(max_elements=1_000_000))
    assert not (tmp_path / "fan.glb").exists()
    mm3d2x.convert(tmp_path / "fan.mm3d", tmp_path / "fan.glb")  # the default allows it


def test_image_pixels_are_checked_from_the_header(tmp_path: Path) -> None:
    out = io.BytesIO()
    Image.new("L", (3000, 3000), 0).save(out, format="PNG")  # 9 MP in a few KB
    (tmp_path / "big.png").write_bytes(out.getvalue())
    scene = fan_scene(4)
    scene.uvs = np.zeros((len(scene.triangles), 3, 2))
    scene.textures = [Texture("big.png", tmp_path / "big.png")]
    scene.materials = [Material("m", shading=MaterialShading.TEXTURED, texture=0)]
    from mm3d2x.scene import Group

    scene.groups = [Group("g", np.arange(len(scene.triangles)), material=0)]
    report = mm3d2x.write(scene, tmp_path / "s.glb", limits=Limits(max_image_pixels=1_000_000))
    assert any("max-image-pixels" in e.message for e in report.warnings), report.entries
    assert b"image/png" not in (tmp_path / "s.glb").read_bytes()


def test_output_size_limit(tmp_path: Path) -> None:
    scene = fan_scene(100)
    with pytest.raises(LimitError, match="--max-output-size"):
        mm3d2x.write(scene, tmp_path / "f.gltf", limits=Limits(max_output_size=1000))
    assert list(tmp_path.iterdir()) == []


def test_limits_are_positive_integers() -> None:
    with pytest.raises(MM3DError):
        Limits.from_kwargs(max_frames=0)
    with pytest.raises(MM3DError):
        Limits.from_kwargs(max_nothing=3)
    assert json.dumps(Limits().__dict__)  # plain numbers, documented in SECURITY.md
