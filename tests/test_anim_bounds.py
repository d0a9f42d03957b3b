"""anim.posed_bounds: the box around every frame pose of the chosen clips (the USD
model's extentsHint): exact for frame clips, a containing box for skeletal ones."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import mm3d2x
from mm3d2x import anim


def _every_pose_box(scene: mm3d2x.Scene) -> tuple[np.ndarray, np.ndarray]:
    poses = [np.asarray(scene.positions, np.float64)]
    for cid, clip in scene.clips():
        fps = anim.clip_fps(clip)
        poses += [anim.vertex_positions(scene, cid, f / fps)
                  for f in range(int(clip.frame_count) + 1)]
    stacked = np.concatenate(poses)
    return stacked.min(axis=0), stacked.max(axis=0)


def test_bounds_hold_every_pose(sample_path: Path) -> None:
    scene, _ = mm3d2x.read(sample_path)
    ids = [cid for cid, _c in scene.clips()]
    want_lo, want_hi = _every_pose_box(scene)
    lo, hi = anim.posed_bounds(scene, ids)
    diagonal = float(np.linalg.norm(want_hi - want_lo))
    if not scene.skeletal_clips:
        assert np.allclose(lo, want_lo, atol=1e-9) and np.allclose(hi, want_hi, atol=1e-9)
    lo2, hi2 = anim.posed_bounds(scene, ids, 2.0)
    assert np.allclose(lo2, 2 * lo) and np.allclose(hi2, 2 * hi)
    # The skeletal clips' bound contains every pose, and is not absurdly loose.
    assert np.all(lo <= want_lo + 1e-9 * diagonal)
    assert np.all(hi >= want_hi - 1e-9 * diagonal)
    assert float(np.linalg.norm(hi - lo)) <= 3 * diagonal
