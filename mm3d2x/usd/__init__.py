"""OpenUSD backend: scenes to .usda / .usdc / .usdz (UsdSkel rig, clips, materials) and
USD files back to scenes. See :mod:`mm3d2x.usd._writer` for the stage layout and
:mod:`mm3d2x.usd._clips` for how clips are stored."""

from __future__ import annotations

from .read.reader import read_scene
from .write.writer import write_scene

__all__ = ["read_scene", "write_scene"]
