"""What every pass of the USD reader reads: the opened stage, the options, where
diagnostics go, and what the stage says about itself. Built once, never changed."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pxr import Usd, UsdGeom

from ...options import ReadOptions
from ...report import Report
from .skel import gf_matrix, rigid_part


@dataclass(frozen=True)
class ReadContext:
    """One opened stage; ``own`` is the mm3d2x layer data when this package wrote the
    file (then customData restores what USD cannot hold), else None."""

    stage: Usd.Stage
    path: Path
    options: ReadOptions
    report: Report
    #: Where textures are looked up (and confined to).
    base_dir: Path
    predicate: Any  # Usd traversal predicate: instance proxies included
    own: dict[str, Any] | None
    #: The numbers stay as the stage holds them; a Z-up stage is reported as scene
    #: data (Scene.up_axis) and the conversion layer turns it, once.
    up_axis: Literal["y", "z"]
    up_fix: np.ndarray  # (4, 4)
    #: Transforms at the default time (the rest pose).
    rest_xforms: UsdGeom.XformCache

    @classmethod
    def of(cls, stage: Usd.Stage, path: Path, options: ReadOptions, report: Report,
           base_dir: Path | None) -> ReadContext:
        """The context of one opened stage. Later edits (clip bindings) go to the
        session layer only, never to the input's layers."""
        layer_data = stage.GetRootLayer().customLayerData.get("mm3d2x")
        stage.SetEditTarget(stage.GetSessionLayer())
        return cls(stage=stage, path=path, options=options, report=report,
                   base_dir=base_dir or path.parent,
                   predicate=Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate),
                   own=layer_data if isinstance(layer_data, dict) and "clips" in layer_data
                   else None,
                   up_axis="z" if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z else "y",
                   up_fix=np.eye(4),
                   rest_xforms=UsdGeom.XformCache(Usd.TimeCode.Default()))

    def prims(self) -> Iterator[Usd.Prim]:
        """Every prim of the stage, instance proxies included, in stage order."""
        return iter(self.stage.Traverse(self.predicate))

    def prim_world(self, prim: Usd.Prim, xforms: UsdGeom.XformCache) -> np.ndarray:
        """(4, 4) rigid model-space transform of ``prim`` at the cache's time."""
        world, _ = rigid_part(self.up_fix @ gf_matrix(xforms.GetLocalToWorldTransform(prim)))
        return world
