"""State shared by the glTF reader's parts: the parsed asset, its node graph at rest, and
whether the mm3d2x writer made it (then extras restore what glTF cannot hold)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ... import anim
from ...options import ReadOptions
from ...report import Report
from ..write.skin import ROLE
from .document import GltfFile
from .nodes import node_order, node_parents, rest_trs, trs_matrices, world_matrices


class ReaderBase:
    """The parsed asset and its rest node transforms."""

    def __init__(self, doc: GltfFile, options: ReadOptions, report: Report) -> None:
        self.doc = doc
        self.options = options
        self.report = report
        self.tree = doc.tree
        self.nodes = doc.items("nodes")
        asset_extras = self.tree["asset"].get("extras") or {}
        self.asset_extras = asset_extras if isinstance(asset_extras, dict) else {}
        self.own = str(self.asset_extras.get("converter", "")).startswith("mm3d2x")
        self.parents = node_parents(doc)
        self.order = node_order(self.parents)
        self.rest = rest_trs(doc)
        self.rest_local = trs_matrices(self.rest.translation, self.rest.rotation,
                                       self.rest.scale)
        self.rest_world = world_matrices(self.rest_local, self.parents, self.order)
        self.reachable = self._reachable_nodes()
        #: Texture index → the path text the source stored (writer's extras).
        self.texture_paths: dict[int, str] = {}

    def _extras(self, obj: dict[str, Any]) -> dict[str, Any]:
        extras = obj.get("extras")
        return extras if isinstance(extras, dict) and self.own else {}

    def _reachable_nodes(self) -> np.ndarray:
        scenes = self.doc.items("scenes")
        if scenes:
            roots = scenes[int(self.tree.get("scene", 0))].get("nodes", [])
        else:
            roots = [i for i in range(len(self.nodes)) if self.parents[i] < 0]
        mark = np.zeros(len(self.nodes), dtype=bool)
        mark[np.asarray(roots, np.int64)] = True
        for i in self.order:
            if self.parents[i] >= 0 and mark[self.parents[i]]:
                mark[i] = True
        return mark

    def _role(self, node: int) -> str | None:
        return self._extras(self.nodes[node]).get(ROLE)

    def _rigid_world(self, world: np.ndarray, what: str) -> np.ndarray:
        """World matrices with scale removed (MM3D transforms are rigid)."""
        t, q, s = anim.decompose_matrix(world)
        if np.any(np.abs(s - 1.0) > 1e-4):
            self.report.warn("joint-scale-dropped",
                             f"{what} carry scale; MM3D joints are rigid: scale dropped")
        return anim.compose_matrix(t, q)

    def _model_name(self) -> str:
        if "model_name" in self.asset_extras and self.own:
            return str(self.asset_extras["model_name"])
        scenes = self.doc.items("scenes")
        if scenes and scenes[int(self.tree.get("scene", 0))].get("name"):
            return str(scenes[int(self.tree.get("scene", 0))]["name"])
        return Path(self.doc.name).stem if self.doc.name != "<bytes>" else "model"

    def _metadata(self) -> list[tuple[str, str]]:
        if self.own and isinstance(self.asset_extras.get("mm3d_metadata"), list):
            return [(str(k), str(v)) for k, v in self.asset_extras["mm3d_metadata"]]
        asset = self.tree["asset"]
        return [(f"gltf_{k}", str(asset[k])) for k in ("generator", "copyright") if k in asset]
