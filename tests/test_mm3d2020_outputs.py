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


# -- what the samples do not hold: a clip with joint keys and vertex frames, scale keys --


def _synthetic(tmp: Path, data: bytes, name: str) -> tuple[object, Path, Path]:
    src = tmp / f"{name}.mm3d"
    src.write_bytes(data)
    glb = tmp / f"{name}.glb"
    mm3d2x.convert(src, glb)
    return mm3d2x.read(src)[0], src, glb


def _complex_file() -> bytes:
    from test_mm3d2020_synthetic import (
        LERP,
        ONE_TRI,
        TRANSLATE,
        TRI_VERTS,
        TWO_JOINTS_21,
        V21,
        all_to,
        anim21,
        animations,
        build,
        key21,
        run21,
    )

    frames = [run21(LERP, [(0, 0, 0), (1, 0, 0), (0, 1, 0)]),
              run21(LERP, [(0, 0, 1), (1, 0, 1), (0, 1, 1)])]
    keys = [key21(LERP, TRANSLATE, 0, 0, (0, 0, 0)), key21(LERP, TRANSLATE, 0, 1, (0, 4, 0))]
    return build(TRI_VERTS, ONE_TRI, TWO_JOINTS_21, all_to(0), animations(
        anim21(b"both", 3, [0.0, 2.0], 2.0, frames=frames, joints=keys)), **V21)


def _scale_file() -> bytes:
    from test_mm3d2020_synthetic import _skeletal_file

    return _skeletal_file()


def _glb_doc(path: Path) -> dict:
    import json
    import struct

    data = path.read_bytes()
    (length,) = struct.unpack_from("<I", data, 12)
    return json.loads(data[20:20 + length])


def test_complex_clip_is_one_gltf_animation_with_both_channel_kinds(tmp_path: Path) -> None:
    scene, _, glb = _synthetic(tmp_path, _complex_file(), "both")
    doc = _glb_doc(glb)
    (animation,) = doc["animations"]
    paths = {c["target"]["path"] for c in animation["channels"]}
    assert {"translation", "rotation", "weights"} <= paths
    assert len(doc["meshes"][0]["primitives"][0]["targets"]) == 2


def test_scale_keys_become_gltf_scale_channels(tmp_path: Path) -> None:
    _, _, glb = _synthetic(tmp_path, _scale_file(), "scale")
    doc = _glb_doc(glb)
    (animation,) = doc["animations"]
    assert "scale" in {c["target"]["path"] for c in animation["channels"]}


def _synthetic_plan(tmp: Path, data: bytes, name: str) -> Plan:
    scene, _, glb = _synthetic(tmp, data, name)
    doc = _glb_doc(glb)
    (cid, clip), = list(scene.clips())
    poses, expected = [], []
    fps = anim.clip_fps(clip)
    total = anim.clip_duration(clip) * fps
    for f in np.arange(0.0, total + 1e-9, 0.25):
        poses.append(Pose(0, cid, f / fps, False))
        expected.append(anim.vertex_positions(scene, clip, f / fps))
    assert doc["animations"][0]["extras"]["clip_id"] == cid
    diagonal = anim.rest_bbox_diagonal(scene)
    return Plan(name, scene, glb, poses, np.stack(expected),
                np.unique(np.asarray(scene.triangles)), diagonal,
                np.full(len(poses), FRAME_TOLERANCE * diagonal), np.full(len(poses), -1),
                np.zeros(len(poses), bool))


@pytest.mark.external
@pytest.mark.parametrize("name", ["both", "scale"])
def test_three_plays_complex_and_scale_clips_as_the_fork(name: str, tmp_path: Path) -> None:
    data = _complex_file() if name == "both" else _scale_file()
    plan = _synthetic_plan(tmp_path, data, name)
    assert_valid(plan.glb)
    rest, poses = _three_pose(plan, tmp_path)
    _check(plan, "three.js", rest, poses)


def test_uv_animation_becomes_an_animated_usd_transform2d(tmp_path: Path) -> None:
    from pxr import UsdShade
    from test_mm3d2020_synthetic import _uv_file

    src = tmp_path / "uv.mm3d"
    # A textured material on the animated group, so the texture reads coordinates.
    data = _uv_file(loop=True)
    src.write_bytes(data)
    scene, _ = mm3d2x.read(src)
    from mm3d2x.scene import Material, MaterialShading, Texture

    png = tmp_path / "t.png"
    from PIL import Image

    Image.new("RGB", (2, 2)).save(png)
    scene.textures = [Texture(path="t.png", resolved=png)]
    scene.materials = [Material(name="m", shading=MaterialShading.TEXTURED, texture=0)]
    scene.groups[0].material = 0
    from mm3d2x.scene import SkeletalClip

    scene.skeletal_clips = [SkeletalClip(name="clock", fps=10.0, frame_count=16)]
    out = tmp_path / "uv.usda"
    report = mm3d2x.write(scene, out)
    stage = Usd.Stage.Open(str(out))
    errors, warnings = validate_usd(stage)
    assert not errors and not warnings, (errors, warnings)
    xf = next(UsdShade.Shader(p) for p in stage.Traverse()
              if p.GetName() == "UvTransform")
    assert xf.GetIdAttr().Get() == "UsdTransform2d"
    tcps = stage.GetTimeCodesPerSecond()
    uv = scene.uv_animations[0]
    for t in np.linspace(0.0, 1.6, 33):
        code = t * tcps
        angle = np.radians(xf.GetInput("rotation").Get(code))
        s = np.array(xf.GetInput("scale").Get(code))
        move = np.array(xf.GetInput("translation").Get(code))
        c, si = np.cos(angle), np.sin(angle)
        # UsdTransform2d: st' = translation + R(rotation) · (scale ⊙ st).
        got = np.array([[c * s[0], -si * s[1], move[0]], [si * s[0], c * s[1], move[1]]])
        want = anim.uv_matrices(uv, np.array([t]))[0]
        assert np.abs(got - want).max() < 1e-6, (t, got, want)
    assert not [e for e in report if e.code == "uv-animation-dropped"]


def test_uv_animation_is_reported_dropped_in_gltf(tmp_path: Path) -> None:
    from test_mm3d2020_synthetic import _uv_file

    src = tmp_path / "uv.mm3d"
    src.write_bytes(_uv_file(loop=True))
    report = mm3d2x.convert(src, tmp_path / "uv.glb")
    assert [e.severity for e in report if e.code == "uv-animation-dropped"] == ["warning"]


@pytest.mark.parametrize("layout", ["timeline", "variants"])
def test_complex_clip_morphs_then_skins_in_usdskel(layout: str, tmp_path: Path) -> None:
    src = tmp_path / "both.mm3d"
    src.write_bytes(_complex_file())
    scene, _ = mm3d2x.read(src)
    out = tmp_path / "both.usdc"
    report = mm3d2x.write(scene, out, usd_clips=layout)
    assert not [e for e in report if e.code == "vertex-frames-dropped"]
    stage = Usd.Stage.Open(str(out))
    errors, warnings = validate_usd(stage)
    assert not errors and not warnings, (errors, warnings)
    poser = UsdSkelPoser(stage)
    tcps = stage.GetTimeCodesPerSecond()
    entry = stage.GetRootLayer().customLayerData["mm3d2x"]["clips"]["skeletal_0"]
    (clip,) = scene.skeletal_clips
    for t in np.linspace(0.0, 0.2, 9):
        got = poser.points(entry["startTimeCode"] + t * tcps)
        want = anim.vertex_positions(scene, clip, t)
        assert np.abs(got - want).max() < 1e-5, (t, got, want)


@pytest.mark.external
@pytest.mark.parametrize("folder", ["cal3d_cally", "mm3d_model_equal_test", "obj_spider"])
def test_maverick_opens_a_fork_model_written_as_1_7(folder: str, tmp_path: Path) -> None:
    """A fork user's way back: the 1.7 file opens in the real program, whose OBJ export
    shows our geometry."""
    from test_mm3d_interop import assert_obj_shows, program_obj

    scene, _ = mm3d2x.read(_path_2020(folder))
    model = tmp_path / "back.mm3d"
    mm3d2x.write(scene, model)
    assert_obj_shows(read_mm3d_file(model), program_obj(model, tmp_path / "export"))


def read_mm3d_file(path: Path):  # type: ignore[no-untyped-def]
    return mm3d2x.read(path)[0]


def test_all_step_channels_get_step_samplers(tmp_path: Path) -> None:
    _, _, glb = _synthetic(tmp_path, _scale_file(), "steps")
    doc = _glb_doc(glb)
    (animation,) = doc["animations"]
    kinds = {(c["target"]["node"], c["target"]["path"]):
             animation["samplers"][c["sampler"]]["interpolation"] for c in animation["channels"]}
    root = next(i for i, n in enumerate(doc["nodes"]) if n.get("name") == "root")
    # The root's only rotation key steps; its translation keys are linear.
    assert kinds[(root, "rotation")] == "STEP"
    assert kinds[(root, "translation")] == "LINEAR"
