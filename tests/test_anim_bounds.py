"""anim.posed_bounds: the box around every frame pose of the chosen clips (the USD
model's extentsHint), exact for ordinary models, a containing box for huge ones."""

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


def test_exact_and_conservative_bounds(sample_path: Path) -> None:
    scene, _ = mm3d2x.read(sample_path)
    ids = [cid for cid, _c in scene.clips()]
    want_lo, want_hi = _every_pose_box(scene)
    lo, hi = anim.posed_bounds(scene, ids)
    assert np.allclose(lo, want_lo, atol=1e-9) and np.allclose(hi, want_hi, atol=1e-9)
    lo2, hi2 = anim.posed_bounds(scene, ids, 2.0)
    assert np.allclose(lo2, 2 * lo) and np.allclose(hi2, 2 * hi)
    # The cheap bound of huge models contains every pose, and is not absurdly loose.
    big_lo, big_hi = anim.posed_bounds(scene, ids, exact_limit=0)
    diagonal = float(np.linalg.norm(want_hi - want_lo))
    assert np.all(big_lo <= want_lo + 1e-9 * diagonal)
    assert np.all(big_hi >= want_hi - 1e-9 * diagonal)
    assert float(np.linalg.norm(big_hi - big_lo)) <= 3 * diagonal
