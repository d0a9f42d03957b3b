"""Contact-sheet previews: the rest pose and K frames of each clip, textured, lit and
labelled, rendered offscreen (``mm3d2x preview``; ``render_preview`` for batch tools).

Poses come from :mod:`mm3d2x.anim`; drawing needs the ``preview`` extra (moderngl on an
offscreen OpenGL context: Mesa's software EGL works without display or GPU).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..orientation import stand_up
from ..report import Report, UsageError
from ..scene import Scene
from ._poses import PosedTile, plan_tiles
from ._sheet import SheetLayout, compose_sheet

#: Default size (pixels) of each tile's picture, labels excluded.
DEFAULT_TILE_SIZE = (256, 256)
#: Default number of frames shown per clip.
DEFAULT_FRAMES = 4
MAX_FRAMES = 64
MAX_TILE_SIDE = 4096
#: Upper bound of the whole sheet (pixels), so a model with many clips cannot ask
#: for an image nobody can open.
MAX_SHEET_PIXELS = 64 * 1024 * 1024


@dataclass(frozen=True)
class PreviewTile:
    """One picture of the sheet: what it shows and where.

    ``box`` is the picture's (x, y, width, height) in the sheet, pixels, top-left
    origin; ``view_projection`` maps model-space points to OpenGL clip space for it.
    """

    label: str
    clip_id: str | None  # None: the rest pose
    frame: int | None
    time: float | None
    box: tuple[int, int, int, int]
    view_projection: np.ndarray


@dataclass(frozen=True)
class PreviewSheet:
    """What :func:`render_preview` wrote."""

    path: Path
    size: tuple[int, int]
    tiles: list[PreviewTile]
    #: Background colour of every picture (RGB, 0–255), for tools that mask the model.
    background: tuple[int, int, int]


def parse_size(text: str) -> tuple[int, int]:
    """``"WxH"`` → (W, H), each 32 … 4096 pixels."""
    parts = text.lower().split("x")
    try:
        w, h = (int(p) for p in parts)
    except ValueError:
        raise UsageError(f"size must be WIDTHxHEIGHT in pixels (e.g. 256x256), not {text!r}") from None
    return _checked_size((w, h))


def _checked_size(size: tuple[int, int]) -> tuple[int, int]:
    w, h = (int(v) for v in size)
    if not (32 <= w <= MAX_TILE_SIDE and 32 <= h <= MAX_TILE_SIDE):
        raise UsageError(f"tile size must be 32 to {MAX_TILE_SIDE} pixels a side, not {w}x{h}")
    return w, h


def render_preview(
    scene: Scene,
    path: str | os.PathLike[str],
    *,
    clips: list[str] | None = None,
    frames: int = DEFAULT_FRAMES,
    size: tuple[int, int] = DEFAULT_TILE_SIZE,
    legacy_loop: bool = True,
    up_axis: str = "auto",
) -> PreviewSheet:
    """Render a contact sheet of ``scene`` to the PNG ``path`` (written atomically).

    The first tile shows the rest pose; then one row per clip (all clips, or those
    ``clips`` selects: ids, names, ``skeletal:NAME`` / ``frame:NAME``) with ``frames``
    evenly spread frames, first and last included. ``size`` is each picture's
    (width, height). All tiles share one camera, so sizes and motion compare.
    ``up_axis`` as ``--up-axis``: ``auto`` stands up a scene whose source declares Z-up,
    ``z`` turns any scene, ``y`` shows the numbers as they are.
    Raises :class:`~mm3d2x.report.UsageError` for bad arguments or an unknown clip and
    :class:`~mm3d2x.report.OutputError` when the file cannot be written.
    """
    if not 1 <= int(frames) <= MAX_FRAMES:
        raise UsageError(f"frames must be 1 to {MAX_FRAMES}, not {frames}")
    tile_size = _checked_size(size)
    if up_axis not in ("auto", "y", "z"):
        raise UsageError(f"up_axis must be auto, y or z, not {up_axis!r}")
    scene = stand_up(scene, up_axis, Report())
    posed = plan_tiles(scene, clips, int(frames), legacy_loop=legacy_loop)
    layout = SheetLayout.for_tiles(posed, tile_size, columns=max(int(frames), 1))
    if layout.width * layout.height > MAX_SHEET_PIXELS:
        raise UsageError(f"the sheet would be {layout.width}x{layout.height} pixels; "
                         "choose fewer clips (--clips), frames or a smaller size")
    from ._render import TileRenderer  # needs the optional extra; imported when drawing

    renderer = TileRenderer(scene, tile_size, posed)
    try:
        images = [renderer.draw(tile) for tile in posed]
    finally:
        renderer.release()
    target = Path(path)
    compose_sheet(target, scene, posed, images, layout)
    tiles = [
        PreviewTile(label=p.label, clip_id=p.clip_id, frame=p.frame, time=p.time,
                    box=layout.boxes[i], view_projection=renderer.view_projection.copy())
        for i, p in enumerate(posed)
    ]
    return PreviewSheet(path=target, size=(layout.width, layout.height), tiles=tiles,
                        background=renderer.background)


__all__ = [
    "DEFAULT_FRAMES",
    "DEFAULT_TILE_SIZE",
    "PosedTile",
    "PreviewSheet",
    "PreviewTile",
    "parse_size",
    "render_preview",
]
