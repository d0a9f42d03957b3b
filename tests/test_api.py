"""The library surface: read / write / convert dispatch, options, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import shared_sample

import mm3d2x
from mm3d2x.report import MM3DError, UnsupportedVersionError, UsageError


def test_read_path_and_bytes_agree_and_bytes_use_base_dir() -> None:
    path = shared_sample("ms3d_bird")
    scene_a, report_a = mm3d2x.read(path)
    scene_b, _ = mm3d2x.read(path.read_bytes(), base_dir=path.parent)
    scene_c, report_c = mm3d2x.read(path.read_bytes())
    assert np.array_equal(scene_a.positions, scene_b.positions)
    assert scene_a.textures[0].resolved == scene_b.textures[0].resolved == path.parent / "Bird_Skin.png"
    assert scene_c.textures[0].resolved is None  # bytes without base_dir: nowhere to look
    assert report_c.has("texture-missing") and not report_a.has("texture-missing")


def test_errors_name_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "x.mm3d"
    bad.write_bytes(b"MM3D2020" + bytes(30))
    with pytest.raises(UnsupportedVersionError) as info:
        mm3d2x.read(bad)
    assert "x.mm3d" in str(info.value) and "MM3D2020" in str(info.value)
    assert isinstance(info.value, MM3DError)


def test_unknown_option_and_extension_are_usage_errors(tmp_path: Path) -> None:
    src = shared_sample("ms3d_bird")
    with pytest.raises(UsageError):
        mm3d2x.convert(src, tmp_path / "a.glb", no_such_option=1)
    with pytest.raises(UsageError):
        mm3d2x.convert(src, tmp_path / "a.obj")
    with pytest.raises(UsageError):
        mm3d2x.convert(src, tmp_path / "a.glb", clips=["not a clip"])
    assert not list(tmp_path.iterdir())


def test_write_dispatches_on_extension(tmp_path: Path) -> None:
    scene, _ = mm3d2x.read(shared_sample("mm3d_model_equal_test"))
    for suffix, magic in ((".mm3d", b"MISFIT3D"), (".glb", b"glTF"), (".usdc", b"PXR-USDC")):
        out = tmp_path / ("m" + suffix)
        report = mm3d2x.write(scene, out)
        assert isinstance(report, mm3d2x.Report)
        assert out.read_bytes()[: len(magic)] == magic


def test_vertex_positions_selects_clip_kinds() -> None:
    scene, _ = mm3d2x.read(shared_sample("mm3d_model_equal_test"))
    # "rotate" names both a skeletal and a frame clip: the plain name means the skeletal one.
    t = 3 / 15
    skel = mm3d2x.vertex_positions(scene, "rotate", t)
    explicit = mm3d2x.vertex_positions(scene, "skeletal:rotate", t)
    frame = mm3d2x.vertex_positions(scene, "frame:rotate", t)
    assert np.array_equal(skel, explicit)
    assert np.allclose(frame, scene.frame_clips[1].positions[3])
    # The 2008 program baked the frame clip from the skeletal one (spec §12.2).
    assert np.abs(skel - frame).max() < 2e-5


def test_report_says_which_loop_rule_was_used(tmp_path: Path) -> None:
    old = shared_sample("mm3d_model_equal_test")  # format 1.5: no stored loop bits
    assert mm3d2x.convert(old, tmp_path / "a.glb").has("legacy-loop")
    assert mm3d2x.convert(old, tmp_path / "b.glb", legacy_loop=False).has("legacy-loop-off")
    # An MM3D output keeps the stored bits (loop off), and says so.
    assert mm3d2x.convert(old, tmp_path / "d.mm3d").has("legacy-loop-kept-off")
    new = shared_sample("ms3d_bird")  # format 1.7: the stored bit decides, nothing to say
    report = mm3d2x.convert(new, tmp_path / "c.glb")
    assert not report.has("legacy-loop") and not report.has("legacy-loop-off")


@pytest.mark.parametrize("folder", ["mm3d_model_equal_test", "md3_teleporter"])
def test_scale_applies_to_mm3d_output_and_motion(folder: str, tmp_path: Path) -> None:
    src = shared_sample(folder)
    scene, _ = mm3d2x.read(src)
    mm3d2x.convert(src, tmp_path / "big.mm3d", scale=2.5)
    big, _ = mm3d2x.read(tmp_path / "big.mm3d")
    f32 = np.float32(2.5)
    assert np.allclose(big.positions, scene.positions * f32, rtol=1e-6, atol=1e-6)
    # Rigid motion commutes with uniform scale: every clip's pose is the scaled pose.
    # (The output is a 1.7 file keeping the stored loop bits, so a pre-1.7 source is
    # compared as today's program plays it.)
    for cid, clip in scene.clips():
        for t in (0.0, 0.5 * clip.frame_count / clip.fps):
            want = mm3d2x.vertex_positions(scene, cid, t, legacy_loop=False) * 2.5
            got = mm3d2x.vertex_positions(big, cid, t)
            assert np.abs(got - want).max() <= 1e-5 * max(1.0, np.abs(want).max()), cid
    # UVs, names and weights are untouched.
    assert np.array_equal(big.uvs, scene.uvs)
    assert [g.name for g in big.groups] == [g.name for g in scene.groups]


def test_clip_selection_applies_to_mm3d_output(tmp_path: Path) -> None:
    src = shared_sample("mm3d_model_equal_test")
    mm3d2x.convert(src, tmp_path / "one.mm3d", clips=["frame:rotate", "skeletal_0"])
    scene, _ = mm3d2x.read(tmp_path / "one.mm3d")
    assert [c.name for c in scene.skeletal_clips] == ["updown"]
    assert [c.name for c in scene.frame_clips] == ["rotate"]
    original, _ = mm3d2x.read(src)
    assert np.array_equal(scene.frame_clips[0].positions, original.frame_clips[1].positions)
