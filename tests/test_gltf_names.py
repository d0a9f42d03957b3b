"""glTF animation names are unique within a file (players look clips up by name), the
original names stay in ``extras``, and the morph-target warning names its remedies."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import pytest
from conftest import shared_sample

import mm3d2x
from mm3d2x.naming import unique_clip_names as animation_names
from mm3d2x.scene import FrameClip, Scene, SkeletalClip


def _glb_json(path: Path) -> dict:
    data = path.read_bytes()
    length = struct.unpack_from("<I", data, 12)[0]
    return json.loads(data[20:20 + length])


def test_shared_names_get_a_suffix_and_keep_the_original(tmp_path: Path) -> None:
    out = tmp_path / "equal.glb"
    mm3d2x.convert(shared_sample("mm3d_model_equal_test"), out)
    animations = _glb_json(out)["animations"]
    names = [a["name"] for a in animations]
    assert len(set(names)) == len(names) == 4
    by_id = {a["extras"]["clip_id"]: a for a in animations}
    # The skeletal clips keep their names: a lookup by name finds them.
    assert by_id["skeletal_0"]["name"] == "updown"
    assert by_id["skeletal_1"]["name"] == "rotate"
    assert by_id["frame_0"]["name"] == "updown_frame"
    assert by_id["frame_1"]["name"] == "rotate_frame"
    assert by_id["frame_0"]["extras"]["name"] == "updown"
    assert by_id["frame_1"]["extras"]["name"] == "rotate"


def test_reading_back_restores_the_original_names(tmp_path: Path) -> None:
    out = tmp_path / "equal.glb"
    mm3d2x.convert(shared_sample("mm3d_model_equal_test"), out)
    scene, _ = mm3d2x.read(out)
    assert sorted((c.kind, c.name) for _, c in scene.clips()) == [
        ("frame", "rotate"), ("frame", "updown"), ("skeletal", "rotate"), ("skeletal", "updown")]


def test_names_never_take_another_clips_name() -> None:
    scene = Scene()
    scene.skeletal_clips = [SkeletalClip("a"), SkeletalClip("a"), SkeletalClip("a_2")]
    scene.frame_clips = [FrameClip("a"), FrameClip("a_frame"), FrameClip("b")]
    names = animation_names(list(scene.clips()))
    assert len(set(names.values())) == 6
    assert names["skeletal_0"] == "a" and names["skeletal_2"] == "a_2"
    assert names["frame_1"] == "a_frame" and names["frame_2"] == "b"
    assert names["skeletal_1"] not in ("a", "a_2")
    assert names["frame_0"] not in ("a", "a_frame", "a_2")


@pytest.mark.parametrize("suffix", [".glb"])
def test_morph_target_warning_names_the_remedies(suffix: str, tmp_path: Path) -> None:
    report = mm3d2x.convert(shared_sample("md2_faerie"), tmp_path / ("f" + suffix))
    warning = next(e for e in report if e.code == "morph-targets-many")
    assert "--clips" in warning.message and "--vertex-anim none" in warning.message
    # Following the advice silences it.
    quiet = mm3d2x.convert(shared_sample("md2_faerie"), tmp_path / ("g" + suffix),
                           vertex_anim="none")
    assert not any(e.code == "morph-targets-many" for e in quiet)
    few = mm3d2x.convert(shared_sample("md2_faerie"), tmp_path / ("h" + suffix), clips=["run"])
    assert not any(e.code == "morph-targets-many" for e in few)
