"""posed_bounds (skinned a block of frames at a time) is the box of what
vertex_positions poses at every frame."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_sample
from test_subframe import random_rig

from mm3d2x import anim, read
from mm3d2x.scene import Scene


def box_frame_by_frame(scene: Scene, clip_ids: list[str]) -> np.ndarray:
    points = [np.asarray(scene.positions, np.float64)]
    clips = dict(scene.clips())
    for cid in clip_ids:
        fps = anim.clip_fps(clips[cid])
        for f in range(int(clips[cid].frame_count) + 1):
            points.append(anim.vertex_positions(scene, cid, f / fps))
    stacked = np.concatenate(points)
    return np.stack([stacked.min(axis=0), stacked.max(axis=0)])


@pytest.mark.parametrize("source", ["cal3d_cally", "ms3d_bird", "rig"])
def test_posed_bounds_match_every_frame(source: str) -> None:
    scene = random_rig(5) if source == "rig" else read(shared_sample(source))[0]
    ids = [cid for cid, _clip in scene.clips()]
    got = np.stack(anim.posed_bounds(scene, ids, 2.0))
    np.testing.assert_allclose(got, 2.0 * box_frame_by_frame(scene, ids), rtol=0, atol=1e-12)
