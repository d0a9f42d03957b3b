"""Round trips mm3d → usdc / usda → scene: geometry, UVs, weights, rest matrices, names,
materials, metadata, and the pose of every clip at every frame; usdc → glb validates."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from strategies import assert_scenes_equal, scenes
from test_usd_writer import rigged_scene, static_scene

import mm3d2x
from mm3d2x import anim
from mm3d2x.options import Options
from mm3d2x.report import Report
from mm3d2x.scene import Scene
from mm3d2x.usd import read_scene, write_scene

#: Fields compared separately below (their representation may change on the way).
NOT_COMPARED_AS_IS = (
    "source",  # the read-back scene comes from the USD file
    "editor",  # editor state is not exported
    "textures.resolved",  # the copy beside the layer
    "textures.data",  # a .usdz carries the image's bytes instead of a file
    "vertex_influences",  # written normalised (compared as effective weights)
    "joints.rotation",  # any Euler triple of the same rest matrix (compared as matrices)
    "groups.triangles",  # overlaps resolve to the last group (compared per triangle)
    "skeletal_clips",  # keys come back dense (compared as poses)
    "frame_clips",  # compared as poses
    "meters_per_unit",  # the stage declares the unit the writer chose (checked below)
)


def roundtrip(scene: Scene, path: Path, **options: object) -> tuple[Scene, Report]:
    opts = Options.from_kwargs(**options)
    write_scene(scene, path, options=opts, report=Report())
    report = Report()
    return read_scene(path, options=Options(), report=report), report


def _weight_matrix(scene: Scene) -> np.ndarray:
    joints, weights = anim.effective_weights(scene.vertex_influences)
    out = np.zeros((scene.vertex_count, max(len(scene.joints), 1)))
    rows = np.repeat(np.arange(scene.vertex_count), joints.shape[1])
    ok = (joints.ravel() >= 0) & (weights.ravel() > 0)
    np.add.at(out, (rows[ok], joints.ravel()[ok]), weights.ravel()[ok])
    return out


def assert_same_model(a: Scene, b: Scene) -> None:
    """Everything the USD file carries, compared with the original."""
    diag = max(float(np.linalg.norm(np.ptp(a.positions, axis=0))), 1e-9) if a.vertex_count else 1.0
    tolerance = 1e-5 * diag
    assert_scenes_equal(a, b, atol=1e-6, ignore=NOT_COMPARED_AS_IS, check_dtype=False)
    assert b.meters_per_unit == 1.0  # the writer's default stage unit
    assert np.array_equal(a.triangle_groups(), b.triangle_groups())
    assert np.allclose(_weight_matrix(a), _weight_matrix(b), atol=1e-6)
    assert np.allclose(anim.rest_local_matrices(a), anim.rest_local_matrices(b), atol=1e-5)
    for (cid, ca), (cid_b, cb) in zip(a.clips(), b.clips(), strict=True):
        assert cid == cid_b and ca.name == cb.name
        fps = anim.clip_fps(ca)
        assert anim.clip_fps(cb) == pytest.approx(fps, rel=1e-6)
        assert cb.frame_count == max(ca.frame_count, 0)
        assert cb.loop == anim.effective_loop(a, ca)
        for f in range(ca.frame_count):
            pa = anim.vertex_positions(a, ca, f / fps)
            pb = anim.vertex_positions(b, cb, f / fps)
            assert np.abs(pa - pb).max(initial=0.0) <= tolerance, (cid, f)
            ta = anim.point_transforms(a, ca, f / fps)
            tb = anim.point_transforms(b, cb, f / fps)
            assert np.allclose(ta, tb, atol=max(tolerance, 1e-6)), (cid, f)


@pytest.mark.parametrize("suffix", [".usdc", ".usda"])
@pytest.mark.parametrize("layout", ["timeline", "variants"])
def test_synthetic_roundtrip(tmp_path: Path, suffix: str, layout: str) -> None:
    for i, scene in enumerate([rigged_scene(tmp_path), static_scene()]):
        back, report = roundtrip(scene, tmp_path / f"s{i}{suffix}", usd_clips=layout)
        assert_same_model(scene, back)
        assert not report.warnings


@pytest.mark.parametrize("suffix", [".usdc", ".usda"])
def test_sample_roundtrip(sample_path: Path, tmp_path: Path, suffix: str) -> None:
    scene, _ = mm3d2x.read(sample_path)
    back, _ = roundtrip(scene, tmp_path / ("m" + suffix))
    assert_same_model(scene, back)


def test_roundtrip_from_bytes(tmp_path: Path) -> None:
    scene = rigged_scene(tmp_path)
    write_scene(scene, tmp_path / "m.usdc", options=Options(), report=Report())
    back, _ = mm3d2x.read((tmp_path / "m.usdc").read_bytes(), format=".usdc", base_dir=tmp_path)
    assert_same_model(scene, back)


@pytest.mark.slow
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                  HealthCheck.too_slow])
@given(scene=scenes(with_editor=False), layout=st.sampled_from(["timeline", "variants"]),
       suffix=st.sampled_from([".usdc", ".usda"]))
def test_random_scenes_roundtrip(tmp_path: Path, scene: Scene, layout: str, suffix: str) -> None:
    # Points blended from several joints are covered by test_usd_skel's dedicated test;
    # anim.pose_points cannot evaluate them for several times at once yet.
    assume(not (scene.point_influences.count_per_object() > 1).any())
    back, _ = roundtrip(scene, tmp_path / ("r" + suffix), usd_clips=layout)
    assert_same_model(scene, back)


@pytest.mark.external
def test_usdc_to_glb_validates(tmp_path: Path) -> None:
    from conftest import ROOT, gltf_validator_dir, shared_sample

    validator = gltf_validator_dir()
    usdc = tmp_path / "bird.usdc"
    mm3d2x.convert(shared_sample("ms3d_bird"), usdc)
    glb = tmp_path / "bird.glb"
    mm3d2x.convert(usdc, glb)
    result = subprocess.run(["node", str(ROOT / "tests" / "tools" / "gltf_validate.mjs"),
                             str(validator), str(glb)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    verdict = json.loads(result.stdout.strip().splitlines()[-1])
    assert verdict["errors"] == 0, verdict["messages"]
    # The clip made the trip: one animation in the glb.
    from pygltflib import GLTF2

    assert len(GLTF2().load(str(glb)).animations) == 1
