"""``--up-axis`` and ``--units`` in real consumers.

cally comes from Cal3D, a Z-up format: 178 units tall along +Z. With ``--up-axis z``
three.js (loading the .glb) and UsdSkel (posing the .usdc) see it standing on +Y — its
height along +Y, its feet where its lowest Z was — and pose it as the turned evaluator
does. A USD file that declares Z-up is turned once by default and never twice.
``--units`` gives glTF outputs in metres and USD outputs their metersPerUnit.
"""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import NODE_MODULES, ROOT, require, shared_sample
from pxr import Sdf, Usd, UsdGeom
from test_usd_skel import UsdSkelPoser

import mm3d2x
from mm3d2x import anim
from mm3d2x.cli import main
from mm3d2x.orientation import Z_UP_TO_Y_UP

TOOLS = ROOT / "tests" / "tools"
#: Allowed gap of three.js and UsdSkel (float32) to the turned evaluator, × size.
CONSUMER_TOLERANCE = 1e-6


def _size(points: np.ndarray) -> float:
    return float(np.ptp(points, axis=0).max())


def _glb(path: Path) -> tuple[dict, bytes]:
    data = path.read_bytes()
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20:20 + length])
    return doc, data[20 + length + 8:]


def _vertex_ids(doc: dict, binary: bytes) -> np.ndarray:
    """Scene vertex of every glTF vertex (primitives in order, as three.js lists them)."""
    ids = []
    for mesh in doc["meshes"]:
        for prim in mesh["primitives"]:
            acc = doc["accessors"][prim["attributes"]["_MM3D_VERTEX"]]
            view = doc["bufferViews"][acc["bufferView"]]
            start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
            stride = view.get("byteStride", 4)
            rows = np.frombuffer(binary, np.uint8, count=stride * (acc["count"] - 1) + 4,
                                 offset=start)
            rows = np.lib.stride_tricks.as_strided(rows, (acc["count"], 4), (stride, 1))
            pairs = np.ascontiguousarray(rows).view("<u2").reshape(-1, 2).astype(np.int64)
            ids.append(pairs[:, 0] + (pairs[:, 1] << 16))
    return np.concatenate(ids)


def _three(glb: Path, poses: list[tuple[int, float]], tmp: Path) -> tuple[np.ndarray, np.ndarray]:
    require((NODE_MODULES / "three" / "package.json").is_file() and shutil.which("node") is not None,
            "node and three.js (make tools)")
    spec = tmp / "spec.json"
    spec.write_text(json.dumps({"poses": [{"animation": a, "time": t} for a, t in poses]}))
    out = tmp / "three.bin"
    proc = subprocess.run(["node", str(TOOLS / "three_pose.mjs"), str(NODE_MODULES), str(glb),
                           str(out), str(spec)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    data = out.read_bytes()
    length = struct.unpack_from("<I", data, 0)[0]
    header = json.loads(data[4:4 + length])
    positions = np.frombuffer(data[4 + length:], np.float64)
    positions = positions.reshape(1 + header["pose_count"], header["vertex_count"], 3)
    return positions[0], positions[1:]


def _assert_stands_on_y(rest: np.ndarray, source: np.ndarray, scale: float = 1.0) -> None:
    """Output rest box = the Z-up source box turned: height on +Y, feet at the lowest Z."""
    lo, hi = rest.min(axis=0), rest.max(axis=0)
    s_lo, s_hi = source.min(axis=0) * scale, source.max(axis=0) * scale
    tol = 1e-5 * _size(source) * scale
    assert abs((hi[1] - lo[1]) - (s_hi[2] - s_lo[2])) <= tol  # height along +Y
    assert abs(lo[1] - s_lo[2]) <= tol and abs(hi[1] - s_hi[2]) <= tol  # feet low, head high
    assert abs(lo[2] + s_hi[1]) <= tol and abs(hi[2] + s_lo[1]) <= tol  # old −Y is now +Z
    assert np.argmax(hi - lo) == 1  # cally is taller than her arm span


def test_three_sees_cally_standing_and_posed_as_the_turned_evaluator(tmp_path: Path) -> None:
    src = shared_sample("cal3d_cally")
    scene, _ = mm3d2x.read(src)
    out = tmp_path / "cally.glb"
    report = mm3d2x.convert(src, out, up_axis="z")
    assert report.has("up-axis-z")
    clip = scene.skeletal_clips[0]
    times = [f / anim.clip_fps(clip) for f in range(0, clip.frame_count + 1, 4)]
    rest, poses = _three(out, [(0, t) for t in times], tmp_path)
    ids = _vertex_ids(*_glb(out))
    _assert_stands_on_y(rest, scene.positions)
    size = _size(scene.positions)
    worst = 0.0
    for t, pose in zip(times, poses, strict=True):
        expected = mm3d2x.vertex_positions(scene, "skeletal_0", t) @ Z_UP_TO_Y_UP.T
        worst = max(worst, float(np.abs(pose - expected[ids]).max()))
    assert worst <= CONSUMER_TOLERANCE * size, worst / size


def test_usdskel_sees_cally_standing_and_posed_as_the_turned_evaluator(tmp_path: Path) -> None:
    src = shared_sample("cal3d_cally")
    scene, _ = mm3d2x.read(src)
    out = tmp_path / "cally.usdc"
    assert main([str(src), str(out), "--up-axis", "z", "-q"]) == 0
    stage = Usd.Stage.Open(str(out))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    poser = UsdSkelPoser(stage)
    _assert_stands_on_y(poser.points(Usd.TimeCode.Default()), scene.positions)
    entry = stage.GetRootLayer().customLayerData["mm3d2x"]["clips"]["skeletal_0"]
    tcps = stage.GetTimeCodesPerSecond()
    size = _size(scene.positions)
    worst = 0.0
    for f in range(entry["frameCount"] + 1):
        code = entry["startTimeCode"] + f / entry["fps"] * tcps
        expected = mm3d2x.vertex_positions(scene, "skeletal_0", f / entry["fps"]) @ Z_UP_TO_Y_UP.T
        worst = max(worst, float(np.abs(poser.points(code) - expected).max()))
    assert worst <= CONSUMER_TOLERANCE * size, worst / size


def _declared_z_up_copy(tmp_path: Path) -> Path:
    """cally as USD whose stage declares Z-up, so its numbers stand in Z-up."""
    plain = tmp_path / "cally_plain.usda"
    mm3d2x.convert(shared_sample("cal3d_cally"), plain)
    layer = Sdf.Layer.FindOrOpen(str(plain))
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.upAxis, UsdGeom.Tokens.z)
    zup = tmp_path / "cally_zup.usda"
    layer.Export(str(zup))
    return zup


@pytest.mark.parametrize("up_axis", ["auto", "z"])
def test_declared_z_up_usd_is_turned_once(up_axis: str, tmp_path: Path) -> None:
    zup = _declared_z_up_copy(tmp_path)
    scene, _ = mm3d2x.read(zup)
    assert scene.up_axis == "z"  # the reader reports the axis, it does not turn
    source, _ = mm3d2x.read(shared_sample("cal3d_cally"))
    assert np.allclose(scene.positions, source.positions, atol=1e-4)
    out = tmp_path / "cally.glb"
    mm3d2x.convert(zup, out, up_axis=up_axis)
    back, _ = mm3d2x.read(out)
    _assert_stands_on_y(back.positions, source.positions)


def test_up_axis_y_keeps_the_numbers(tmp_path: Path) -> None:
    src = shared_sample("cal3d_cally")
    out = tmp_path / "cally.glb"
    report = mm3d2x.convert(src, out, up_axis="y")
    assert not report.has("up-axis-z")
    back, _ = mm3d2x.read(out)
    source, _ = mm3d2x.read(src)
    assert np.allclose(back.positions, source.positions, atol=1e-4)


@pytest.mark.parametrize("units,meters", [("cm", 0.01), ("mm", 0.001), ("in", 0.0254),
                                          ("ft", 0.3048), ("m", 1.0), ("0.5", 0.5)])
def test_units_give_metres_in_gltf_and_meters_per_unit_in_usd(units: str, meters: float,
                                                              tmp_path: Path) -> None:
    src = shared_sample("cal3d_cally")
    source, _ = mm3d2x.read(src)
    glb = tmp_path / "cally.glb"
    assert main([str(src), str(glb), "--units", units, "--up-axis", "z", "-q"]) == 0
    doc, _ = _glb(glb)
    prim = doc["meshes"][0]["primitives"]
    lo = np.min([doc["accessors"][p["attributes"]["POSITION"]]["min"] for p in prim], axis=0)
    hi = np.max([doc["accessors"][p["attributes"]["POSITION"]]["max"] for p in prim], axis=0)
    height = float(np.ptp(source.positions[:, 2]))
    assert abs((hi[1] - lo[1]) - height * meters) <= 1e-6 * height * meters
    usd = tmp_path / "cally.usda"
    assert main([str(src), str(usd), "--units", units, "-q"]) == 0
    stage = Usd.Stage.Open(str(usd))
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(meters, rel=1e-12)
    points = np.asarray(UsdGeom.Mesh(next(p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)))
                        .GetPointsAttr().Get(Usd.TimeCode.Default()))
    assert abs(float(np.ptp(points[:, 2])) - height) <= 1e-5 * height  # numbers kept


def test_meters_per_unit_is_an_alias_and_not_both(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    src = shared_sample("ms3d_bird")
    usd = tmp_path / "b.usda"
    assert main([str(src), str(usd), "--meters-per-unit", "0.01", "-q"]) == 0
    assert UsdGeom.GetStageMetersPerUnit(Usd.Stage.Open(str(usd))) == pytest.approx(0.01)
    out = tmp_path / "c.usda"
    assert main([str(src), str(out), "--meters-per-unit", "0.01", "--units", "cm"]) == 2
    assert "--units" in capsys.readouterr().err and not out.exists()
    assert main([str(src), str(out), "--units", "furlong"]) == 2
    assert "furlong" in capsys.readouterr().err


def test_scale_stays_an_explicit_factor(tmp_path: Path) -> None:
    src = shared_sample("ms3d_bird")
    source, _ = mm3d2x.read(src)
    out = tmp_path / "b.glb"
    mm3d2x.convert(src, out, units="cm", scale=2.0)
    back, _ = mm3d2x.read(out)
    assert np.allclose(back.positions, source.positions * 0.02, atol=1e-6)
