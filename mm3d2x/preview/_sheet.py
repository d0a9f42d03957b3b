"""Laying tiles out on a contact sheet, labelling them and writing the PNG."""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import staged_output
from ..scene import Scene
from ._poses import PosedTile

GAP = 6
SHEET_COLOUR = (18, 20, 26)
TEXT_COLOUR = (226, 230, 238)
DIM_TEXT_COLOUR = (150, 158, 172)


def _font_size(tile_width: int) -> int:
    return int(min(max(round(tile_width / 20), 10), 28))


@dataclass(frozen=True)
class SheetLayout:
    """Where every tile's picture goes (x, y, w, h), and the sheet's size."""

    width: int
    height: int
    boxes: list[tuple[int, int, int, int]]
    font_size: int
    header: int
    label: int

    @classmethod
    def for_tiles(
        cls, tiles: list[PosedTile], size: tuple[int, int], *, columns: int
    ) -> SheetLayout:
        w, h = size
        font = _font_size(w)
        header = 2 * font + 2 * GAP
        label = 2 * (font + 3) + GAP
        rows = max(t.row for t in tiles) + 1
        # Row 0 holds the rest pose and, beside it, room for the clip list.
        columns = max(columns, 2)
        boxes: list[tuple[int, int, int, int]] = []
        column_of_row = [0] * rows
        for t in tiles:
            col = column_of_row[t.row]
            column_of_row[t.row] += 1
            x = GAP + col * (w + GAP)
            y = header + t.row * (h + label + GAP)
            boxes.append((x, y, w, h))
        width = GAP + columns * (w + GAP)
        height = header + rows * (h + label + GAP)
        return cls(width, height, boxes, font, header, label)


def _load_font(size: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: one bitmap size only
        return ImageFont.load_default()


def _fit(draw: Any, text: str, font: Any, width: int) -> str:
    if draw.textlength(text, font=font) <= width:
        return text
    while text and draw.textlength(text + "…", font=font) > width:
        text = text[:-1]
    return text + "…"


def _summary(scene: Scene) -> list[str]:
    clip_count = len(scene.skeletal_clips) + len(scene.frame_clips)
    lines = [
        f"{scene.vertex_count} vertices, {scene.triangle_count} triangles",
        f"{len(scene.joints)} joints, {len(scene.points)} points",
        f"{len(scene.skeletal_clips)} skeletal + {len(scene.frame_clips)} frame clips"
        if clip_count else "no clips",
    ]
    return lines


def compose_sheet(
    path: Path,
    scene: Scene,
    tiles: list[PosedTile],
    pictures: list[np.ndarray],
    layout: SheetLayout,
) -> None:
    """Paste the pictures, write the labels and save the PNG atomically."""
    from PIL import Image, ImageDraw

    sheet = Image.new("RGB", (layout.width, layout.height), SHEET_COLOUR)
    draw = ImageDraw.Draw(sheet)
    font = _load_font(layout.font_size)
    small = _load_font(max(layout.font_size - 2, 9))
    title = f"{scene.name or 'model'}"
    source = scene.source.path.name if scene.source.path is not None else ""
    draw.text((GAP, GAP), _fit(draw, title, font, layout.width - 2 * GAP), font=font,
              fill=TEXT_COLOUR)
    if source and source != title:
        draw.text((GAP, GAP + layout.font_size + 4), _fit(draw, source, small, layout.width),
                  font=small, fill=DIM_TEXT_COLOUR)
    for tile, picture, (x, y, w, h) in zip(tiles, pictures, layout.boxes, strict=True):
        sheet.paste(Image.fromarray(picture, "RGB"), (x, y))
        first, _, second = tile.label.partition("\n")
        draw.text((x, y + h + 3), _fit(draw, first, font, w), font=font, fill=TEXT_COLOUR)
        if second:
            draw.text((x, y + h + 3 + layout.font_size + 3), _fit(draw, second, small, w),
                      font=small, fill=DIM_TEXT_COLOUR)
    rest_x, rest_y, rest_w, _ = layout.boxes[0]
    text_x = rest_x + rest_w + 2 * GAP
    for i, line in enumerate(_summary(scene)):
        draw.text((text_x, rest_y + i * (layout.font_size + 6)),
                  _fit(draw, line, font, layout.width - text_x - GAP), font=font, fill=TEXT_COLOUR)
    buffer = io.BytesIO()
    sheet.save(buffer, format="PNG", optimize=True)
    with staged_output(path) as stage:
        stage.write_bytes(path.name, buffer.getvalue())
