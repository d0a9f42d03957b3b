"""``--split-clips``: beside OUT, one file per clip (OUT.CLIP.ext) with the model and
that clip alone, posed as the program poses the clip; all files appear together or
none does."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_sample

import mm3d2x
from mm3d2x import anim
from mm3d2x.cli import main
from mm3d2x.report import MM3DError


def _animations(path: Path) -> list[dict]:
    data = path.read_bytes()
    length = struct.unpack_from("<I", data, 12)[0]
    return list(json.loads(data[20:20 + length]).get("animations", []))


def test_one_glb_per_clip_beside_the_model(tmp_path: Path) -> None:
    src = shared_sample("mm3d_model_equal_test")
    out = tmp_path / "equal.glb"
    assert main([str(src), str(out), "--split-clips", "-q"]) == 0
    expected = {"updown": "skeletal_0", "rotate": "skeletal_1", "updown_frame": "frame_0",
                "rotate_frame": "frame_1"}
    files = {p.name for p in tmp_path.iterdir()}
    assert files == {"equal.glb"} | {f"equal.{n}.glb" for n in expected}
    assert len(_animations(out)) == 4  # the model keeps every clip
    scene, _ = mm3d2x.read(src)
    size = float(np.ptp(scene.positions, axis=0).max())
    for name, cid in expected.items():
        path = tmp_path / f"equal.{name}.glb"
        animations = _animations(path)
        original = scene.find_clip(cid)[1]
        # Alone in its file, a clip keeps its own name.
        assert [a["name"] for a in animations] == [original.name]
        assert animations[0]["extras"]["name"] == original.name
        back, _ = mm3d2x.read(path)
        (back_id, back_clip), = list(back.clips())
        assert back_clip.name == original.name and back_clip.kind == original.kind
        for f in range(original.frame_count):
            t = f / anim.clip_fps(original)
            gap = np.abs(mm3d2x.vertex_positions(back, back_id, t)
                         - mm3d2x.vertex_positions(scene, cid, t)).max()
            assert gap <= 1e-5 * size, (name, f, gap)


def test_split_follows_the_clip_selection_and_any_format(tmp_path: Path) -> None:
    src = shared_sample("md2_faerie")
    out = tmp_path / "faerie.usda"
    report = mm3d2x.convert(src, out, clips=["run", "frame:attack"], split_clips=True)
    assert not any(e.severity == "error" for e in report)
    names = sorted(p.name for p in tmp_path.iterdir() if p.suffix == ".usda")
    assert names == ["faerie.attack.usda", "faerie.run.usda", "faerie.usda"]
    back, _ = mm3d2x.read(tmp_path / "faerie.run.usda")
    assert [c.name for _, c in back.clips()] == ["run"]


def test_a_failing_clip_file_leaves_nothing(tmp_path: Path) -> None:
    src = shared_sample("mm3d_model_equal_test")
    (tmp_path / "equal.rotate_frame.glb").mkdir()  # a folder where a clip file must go
    before = {p.name for p in tmp_path.iterdir()}
    with pytest.raises(MM3DError):
        mm3d2x.convert(src, tmp_path / "equal.glb", split_clips=True)
    assert {p.name for p in tmp_path.iterdir()} == before


def test_hostile_clip_names_stay_beside_the_model(tmp_path: Path) -> None:
    src = shared_sample("ms3d_bird")
    scene, _ = mm3d2x.read(src)
    scene.skeletal_clips[0].name = "../../escape/..\\x"
    mm3d2x.write(scene, tmp_path / "bird.glb", split_clips=True)
    written = sorted(p.name for p in tmp_path.iterdir())
    assert len(written) == 2 and "bird.glb" in written
    assert all("/" not in n and "\\" not in n and not n.startswith(".") for n in written)


def test_a_clip_file_never_replaces_the_input(tmp_path: Path) -> None:
    src = tmp_path / "bird.Keyframe.mm3d"
    src.write_bytes(shared_sample("ms3d_bird").read_bytes())
    before = src.read_bytes()
    with pytest.raises(mm3d2x.UsageError, match="would replace the input"):
        mm3d2x.convert(src, tmp_path / "bird.mm3d", split_clips=True)
    assert src.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bird.Keyframe.mm3d"]
