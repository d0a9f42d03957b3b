"""OpenUSD backend: scenes to .usda / .usdc / .usdz (UsdSkel rig, clips, materials) and
USD files back to scenes. See :mod:`mm3d2x.usd._writer` for the stage layout and
:mod:`mm3d2x.usd._clips` for how clips are stored."""

from __future__ import annotations

from pathlib import Path

from ..options import WriteOptions
from ..report import Report
from ..scene import Scene
from .read.isolated import read_scene


def write_scene(scene: Scene, path: Path, *, options: WriteOptions, report: Report) -> None:
    """Write ``scene`` as .usda / .usdc / .usd (with textures beside it) or .usdz."""
    from .write.evaluated import evaluate

    # The large arrays first, before the USD library is loaded (see .write.evaluated).
    values = evaluate(scene, options)
    from .write.writer import write_scene as _write

    _write(scene, path, options=options, report=report, values=values)


__all__ = ["read_scene", "write_scene"]
