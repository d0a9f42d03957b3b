"""Which poses a contact sheet shows, posed by the one evaluator (mm3d2x.anim)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..anim import (
    clip_fps,
    frame_index,
    frame_vertex_normals,
    skeletal_world_matrices,
    skin_corner_normals,
    skin_positions,
)
from ..normals import corner_normals
from ..report import UsageError
from ..scene import Clip, FrameClip, Scene


@dataclass(frozen=True)
class PosedTile:
    """One pose to draw: the posed vertices (V, 3) and corner normals (T, 3, 3)."""

    label: str
    clip_id: str | None
    frame: int | None
    time: float | None
    positions: np.ndarray
    normals: np.ndarray
    #: Index of the sheet row (0: the rest pose, then one per clip).
    row: int


def spread_frames(frame_count: int, wanted: int) -> list[int]:
    """``wanted`` frames spread evenly over a clip, first and last included."""
    count = max(int(frame_count), 1)
    k = min(int(wanted), count)
    if k <= 1:
        return [0]
    return sorted({int(round(i * (count - 1) / (k - 1))) for i in range(k)})


def selected_clips(scene: Scene, selectors: list[str] | None) -> list[tuple[str, Clip]]:
    """The clips a selector list names (all when ``None``); an unknown one is a usage
    error that lists the clips there are."""
    try:
        return scene.select_clips(selectors)
    except KeyError as exc:
        raise UsageError(str(exc.args[0])) from None


def plan_tiles(
    scene: Scene, selectors: list[str] | None, frames: int, *, legacy_loop: bool = True
) -> list[PosedTile]:
    """The rest pose, then ``frames`` poses of each selected clip."""
    rest_normals = corner_normals(scene).final
    rest = np.asarray(scene.positions, dtype=np.float64)
    tiles = [PosedTile("rest pose", None, None, None, rest, rest_normals, 0)]
    for row, (cid, clip) in enumerate(selected_clips(scene, selectors), start=1):
        fps = clip_fps(clip)
        title = f"{clip.kind} {clip.name!r}" if clip.name else f"{clip.kind} {cid}"
        for f in spread_frames(clip.frame_count, frames):
            t = f / fps
            positions, normals = _pose(scene, clip, t, rest_normals, legacy_loop)
            label = f"{title}\nframe {f} of {max(clip.frame_count, 0)}, {t:.2f} s"
            tiles.append(PosedTile(label, cid, f, t, positions, normals, row))
    return tiles


def _pose(
    scene: Scene, clip: Clip, t: float, rest_normals: np.ndarray, legacy_loop: bool
) -> tuple[np.ndarray, np.ndarray]:
    tris = np.asarray(scene.triangles, dtype=np.int64).reshape(-1, 3)
    if isinstance(clip, FrameClip):
        f = frame_index(scene, clip, t, legacy_loop=legacy_loop)
        if f is None or f >= clip.positions.shape[0]:
            return np.asarray(scene.positions, dtype=np.float64), rest_normals
        positions = np.asarray(clip.positions[f], dtype=np.float64)
        return positions, frame_vertex_normals(scene, clip, f)[tris]
    world = skeletal_world_matrices(scene, clip, np.array([t]), legacy_loop=legacy_loop)[0]
    return skin_positions(scene, world), skin_corner_normals(scene, world, rest_normals)
