"""Turning a Z-up scene to Y-up: the turned scene, posed by the evaluator, is the
original pose turned — for every sample, clip and time, vertices and points — and
``info`` reports the rest bounding box that tells a user which axis is up."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import SAMPLE_FILES, SHARED, read_text_maybe_gz, require, sample_export

import mm3d2x
from mm3d2x import anim
from mm3d2x.cli import main
from mm3d2x.orientation import Z_UP_TO_Y_UP, z_up_to_y_up

#: Poses of the turned scene equal the turned poses within this × the model size.
POSE_TOLERANCE = 1e-6


def _all_samples() -> list[Path]:
    paths = []
    for folder, name in sorted(SAMPLE_FILES.items()):
        paths.append(SHARED / "samples" / folder / name)
        paths.append(SHARED / "samples-mm3d2020" / folder / name.replace(".mm3d", ".mm3d2020.mm3d"))
    return paths


def _size(scene: mm3d2x.Scene) -> float:
    return float(np.ptp(scene.positions, axis=0).max()) if scene.vertex_count else 1.0


@pytest.mark.parametrize("path", _all_samples(), ids=lambda p: f"{p.parent.parent.name}/{p.name}")
def test_turned_scene_poses_are_the_turned_poses(path: Path) -> None:
    require(path.is_file(), str(path))
    scene, _ = mm3d2x.read(path)
    turned = z_up_to_y_up(scene)
    size = _size(scene)
    r4 = np.eye(4)
    r4[:3, :3] = Z_UP_TO_Y_UP
    # Rest vertices turn exactly (a signed permutation of the axes).
    assert np.array_equal(turned.positions, scene.positions @ Z_UP_TO_Y_UP.T)
    assert turned.up_axis == "y"
    for cid, clip in scene.clips():
        duration = max(int(clip.frame_count), 1) / anim.clip_fps(clip)
        for t in np.linspace(0.0, duration, 9):
            expected = mm3d2x.vertex_positions(scene, cid, t) @ Z_UP_TO_Y_UP.T
            got = mm3d2x.vertex_positions(turned, cid, t)
            assert np.abs(got - expected).max() <= POSE_TOLERANCE * size, (cid, t)
            if scene.points:
                expected_p = r4 @ anim.point_transforms(scene, cid, t)
                got_p = anim.point_transforms(turned, cid, t)
                assert np.abs(got_p - expected_p).max() <= POSE_TOLERANCE * size, (cid, t)


def test_turning_leaves_the_callers_scene_alone() -> None:
    path = SHARED / "samples" / "cal3d_cally" / "cally.mm3d"
    require(path.is_file(), str(path))
    scene, _ = mm3d2x.read(path)
    before = scene.positions.copy(), [j.rotation.copy() for j in scene.joints]
    z_up_to_y_up(scene)
    assert np.array_equal(scene.positions, before[0])
    assert all(np.array_equal(j.rotation, r) for j, r in zip(scene.joints, before[1], strict=True))


def _obj_box(folder: str, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box of the program's own OBJ export of a sample (its ``v`` lines)."""
    text = read_text_maybe_gz(sample_export(folder, name))
    v = np.array([[float(x) for x in line.split()[1:4]] for line in text.splitlines()
                  if line.startswith("v ")])
    return v.min(axis=0), v.max(axis=0)


@pytest.mark.parametrize("folder,obj", [("cal3d_cally", "cally.obj"), ("ms3d_bird", "Bird.obj"),
                                        ("md2_faerie", "faerie.obj")])
def test_info_reports_the_rest_bounding_box(folder: str, obj: str,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    path = SHARED / "samples" / folder / SAMPLE_FILES[folder]
    require(path.is_file(), str(path))
    assert main(["info", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    box = doc["bounding_box"]
    lo, hi = _obj_box(folder, obj)
    # The OBJ holds the same vertices printed with 6 significant digits.
    scale = float(np.abs(np.concatenate([lo, hi])).max())
    assert np.allclose(box["min"], lo, atol=1e-5 * scale)
    assert np.allclose(box["max"], hi, atol=1e-5 * scale)
    assert np.allclose(box["size"], hi - lo, atol=2e-5 * scale)
    assert doc["up_axis"] == "y" and doc["meters_per_unit"] is None
    assert main(["info", str(path)]) == 0
    assert "rest bounding box: min (" in capsys.readouterr().out


def test_info_reports_the_declared_units(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from pxr import Sdf, UsdGeom

    fox = SHARED / "foreign-samples" / "Fox.glb"
    require(fox.is_file(), str(fox))
    assert main(["info", str(fox), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["meters_per_unit"] == 1.0  # glTF: metres
    quad = SHARED / "foreign-samples" / "handmade_skinned_quad.usda"
    require(quad.is_file(), str(quad))
    layer = Sdf.Layer.FindOrOpen(str(quad))
    copy = tmp_path / "quad_cm.usda"
    layer.Export(str(copy))
    edited = Sdf.Layer.FindOrOpen(str(copy))
    edited.pseudoRoot.SetInfo(UsdGeom.Tokens.metersPerUnit, 0.01)
    edited.Save()
    assert main(["info", str(copy), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["meters_per_unit"] == 0.01
