"""The fork's MM3D2020 samples converted to glTF and USD: the validators pass, three.js
and UsdSkel pose them like the 1.x originals wherever the two programs agree (keyed
frames of skeletal clips, whole frames of frame clips), and between frames as the fork
plays them (slerp, per-vertex blending)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pxr import Usd
from test_consumers import FRAME_TOLERANCE, Plan, Pose, _check, _three_pose
from test_gltf_writer import assert_valid
from test_mm3d2020_samples import _fully_keyed_frames, _path_2020, _read_1x
from test_usd_skel import UsdSkelPoser
from test_usd_writer import validate as validate_usd

import mm3d2x
from mm3d2x import anim
from mm3d2x.scene import SkeletalClip

CLIP_SAMPLES = ["cal3d_cally", "md2_faerie", "md3_teleporter", "mm3d_model_equal_test",
                "ms3d_bird"]


def _agreeing_frames(old_clip) -> list[int]:  # type: ignore[no-untyped-def]
    if isinstance(old_clip, SkeletalClip):
        return _fully_keyed_frames(old_clip)
    return list(range(old_clip.frame_count))


def _plan(folder: str, tmp: Path) -> Plan:
    src = _path_2020(folder)
    new, _ = mm3d2x.read(src)
    old = _read_1x(folder)
    glb = tmp / f"{folder}.glb"
    mm3d2x.convert(src, glb)
    import json
    import struct

    data = glb.read_bytes()
    (length,) = struct.unpack_from("<I", data, 12)
    doc = json.loads(data[20:20 + length])
    index_of = {a.get("extras", {}).get("clip_id"): i
                for i, a in enumerate(doc.get("animations", []))}
    poses: list[Pose] = []
    expected = []
    for (cid, clip), (_, ref) in zip(new.clips(), old.clips(), strict=True):
        fps = anim.clip_fps(clip)
        for f in _agreeing_frames(ref):
            poses.append(Pose(index_of[cid], cid, f / fps, False))
            expected.append(anim.vertex_positions(old, ref, f / fps))
        for f in range(int(anim.clip_duration(clip) * fps) - 1):
            poses.append(Pose(index_of[cid], cid, (f + 0.5) / fps, True))
            expected.append(anim.vertex_positions(new, clip, (f + 0.5) / fps))
    used = np.unique(np.asarray(new.triangles, dtype=np.int64))
    diagonal = anim.rest_bbox_diagonal(new)
    # Per-key clips are sampled where their keys are: played back linearly (lerp,
    # slerp) the samples are the fork's motion, so mid-frames hold the frame tolerance.
    limits = np.full(len(poses), FRAME_TOLERANCE * diagonal)
    return Plan(folder, new, glb, poses, np.stack(expected), used, diagonal, limits,
                np.full(len(poses), -1), np.zeros(len(poses), bool))


@pytest.fixture(scope="module", params=CLIP_SAMPLES)
def plan(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Plan:
    return _plan(request.param, tmp_path_factory.mktemp(request.param))


@pytest.mark.external
def test_gltf_output_validates(plan: Plan) -> None:
    assert_valid(plan.glb)


@pytest.mark.external
def test_three_poses_like_the_1x_original(plan: Plan, tmp_path: Path) -> None:
    rest, poses = _three_pose(plan, tmp_path)
    _check(plan, "three.js", rest, poses)


@pytest.mark.parametrize("folder", CLIP_SAMPLES)
def test_usd_output_validates_and_usdskel_poses_like_the_1x_original(
        folder: str, tmp_path: Path) -> None:
    src = _path_2020(folder)
    new, _ = mm3d2x.read(src)
    old = _read_1x(folder)
    out = tmp_path / "m.usdc"
    mm3d2x.convert(src, out)
    stage = Usd.Stage.Open(str(out))
    errors, warnings = validate_usd(stage)
    assert not errors and not warnings, (errors, warnings)
    poser = UsdSkelPoser(stage)
    tcps = stage.GetTimeCodesPerSecond()
    table = stage.GetRootLayer().customLayerData["mm3d2x"]["clips"]
    tolerance = FRAME_TOLERANCE * anim.rest_bbox_diagonal(new)
    compared = 0
    for (cid, clip), (_, ref) in zip(new.clips(), old.clips(), strict=True):
        entry = table[cid]
        fps = entry["fps"]
        assert entry["endTimeCode"] - entry["startTimeCode"] == pytest.approx(
            ref.frame_count / fps * tcps)
        for f in _agreeing_frames(ref):
            got = poser.points(entry["startTimeCode"] + f / fps * tcps)
            worst = np.abs(got - anim.vertex_positions(old, ref, f / fps)).max()
            assert worst <= tolerance, (cid, f, worst)
            compared += 1
        for f in range(ref.frame_count - 1):  # between frames: as the fork plays it
            t = (f + 0.5) / fps
            got = poser.points(entry["startTimeCode"] + t * tcps)
            worst = np.abs(got - anim.vertex_positions(new, clip, t)).max()
            assert worst <= tolerance, (cid, f + 0.5, worst)
    assert compared
