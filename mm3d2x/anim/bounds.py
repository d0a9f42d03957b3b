"""Bounds of a model over its poses: the box every frame of the given clips stays in."""

from __future__ import annotations

import numpy as np

from ..scene import Scene
from .clips import clip_fps
from .evaluate import vertex_positions


def posed_bounds(scene: Scene, clip_ids: list[str], scale: float = 1.0, *,
                 legacy_loop: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(min, max) over every vertex of the rest pose and of each given clip at every
    frame time ``f / fps`` and at its end, times ``scale``; zeros for no vertices."""
    if scene.vertex_count == 0:
        return np.zeros(3), np.zeros(3)
    rest = np.asarray(scene.positions, np.float64)
    lo, hi = rest.min(axis=0), rest.max(axis=0)
    clips = dict(scene.clips())
    for cid in clip_ids:
        clip = clips[cid]
        fps = clip_fps(clip)
        count = max(int(clip.frame_count), 0)
        for f in range(count + 1):
            p = np.asarray(vertex_positions(scene, cid, f / fps,
                                                  legacy_loop=legacy_loop), np.float64)
            lo = np.minimum(lo, p.min(axis=0))
            hi = np.maximum(hi, p.max(axis=0))
    return lo * scale, hi * scale
