"""posed_bounds: exact for frame clips; for skeletal clips a box that holds every
vertex vertex_positions poses at every frame of every clip and at its end, and stays
close to the exact box on the shared samples."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import SAMPLE_FILES, shared_sample
from test_subframe import random_rig

from mm3d2x import anim, read
from mm3d2x.anim.bounds import pose_times
from mm3d2x.scene import Scene, SkeletalClip

#: Largest ratio, per axis, of a skeletal bound's size to the exact box's size on the
#: shared samples (measured: 1.07, ms3d_bird; cal3d_cally 1.016).
SAMPLE_LOOSENESS = 1.5


def every_pose(scene: Scene, clip_ids: list[str]) -> np.ndarray:
    """(n, 3) rest vertices and every vertex at each clip's frames (by number and by
    the clip's own frame times) and at its end."""
    points = [np.asarray(scene.positions, np.float64)]
    clips = dict(scene.clips())
    for cid in clip_ids:
        clip = clips[cid]
        fps = anim.clip_fps(clip)
        times = set(pose_times(clip).tolist()) | {f / fps for f in range(int(clip.frame_count) + 1)}
        points += [np.asarray(anim.vertex_positions(scene, cid, t), np.float64) for t in sorted(times)]
    return np.concatenate(points)


def _scene(source: str) -> Scene:
    return random_rig(int(source[3:])) if source.startswith("rig") else read(shared_sample(source))[0]


@pytest.mark.parametrize("source", [*SAMPLE_FILES, *(f"rig{seed}" for seed in range(12))])
def test_posed_bounds_contain_every_pose(source: str) -> None:
    scene = _scene(source)
    ids = [cid for cid, _clip in scene.clips()]
    points = every_pose(scene, ids)
    want_lo, want_hi = points.min(axis=0), points.max(axis=0)
    lo, hi = anim.posed_bounds(scene, ids)
    slack = 1e-12 * max(1.0, float(np.abs(points).max()))
    assert np.all(lo <= want_lo + slack) and np.all(hi >= want_hi - slack)
    lo2, hi2 = anim.posed_bounds(scene, ids, 2.0)
    np.testing.assert_allclose(np.stack([lo2, hi2]), 2.0 * np.stack([lo, hi]), rtol=0, atol=0)
    if not any(isinstance(clip, SkeletalClip) for _cid, clip in scene.clips()):
        # Frame clips and the rest pose: the exact box.
        np.testing.assert_allclose(np.stack([lo, hi]), np.stack([want_lo, want_hi]),
                                   rtol=0, atol=slack)
    elif not source.startswith("rig"):
        size = want_hi - want_lo
        assert np.all(hi - lo <= SAMPLE_LOOSENESS * size + slack)


def test_weights_on_missing_joints_pull_toward_the_origin() -> None:
    """A vertex half bound to a joint the skeleton lacks is blended with the origin by
    the skinning; the bound holds it."""
    scene = random_rig(3)
    influences = scene.vertex_influences
    joints = np.asarray(influences.joints).copy()
    weights = np.asarray(influences.weights, np.float64).copy()
    joints[:, 1], weights[:, 1] = len(scene.joints) + 5, weights[:, 0]
    influences.joints[...] = joints
    influences.weights[...] = weights
    scene.positions[...] = np.asarray(scene.positions) + 100.0  # far from the origin
    scene.skeletal_clips[0].keys.clear()  # joints at rest: the joints' boxes are the rest box
    ids = [cid for cid, _clip in scene.clips()]
    points = every_pose(scene, ids)
    lo, hi = anim.posed_bounds(scene, ids)
    assert np.all(lo <= points.min(axis=0) + 1e-9) and np.all(hi >= points.max(axis=0) - 1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_written_extents_hint_holds_the_bound(tmp_path: Path, seed: int) -> None:
    """The USD model's float32 extentsHint is rounded outward from posed_bounds."""
    from pxr import Usd, UsdGeom

    from mm3d2x.options import Options
    from mm3d2x.report import Report
    from mm3d2x.usd import write_scene

    scene = random_rig(seed)
    scene.positions[...] = np.asarray(scene.positions) * 1.2345678  # off float32's grid
    out = tmp_path / "rig.usda"
    write_scene(scene, out, options=Options(), report=Report())
    stage = Usd.Stage.Open(str(out))
    hint = np.asarray(UsdGeom.ModelAPI(stage.GetDefaultPrim()).GetExtentsHint(), np.float64)
    lo, hi = anim.posed_bounds(scene, [cid for cid, _clip in scene.clips()])
    assert np.all(hint[0] <= lo) and np.all(hint[1] >= hi)
    # ... by at most one float32 step.
    assert np.all(hint[0] >= np.nextafter(lo.astype(np.float32), np.float32(-np.inf)))
    assert np.all(hint[1] <= np.nextafter(hi.astype(np.float32), np.float32(np.inf)))
