"""What every pass of the glTF reader reads: the parsed asset, the options, where
diagnostics go, and the asset's node graph at rest. Built once, never changed."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ... import anim
from ...options import ReadOptions
from ...report import Report
from ..write.skin import ROLE
from .document import GltfFile
from .nodes import NodeTRS, node_order, node_parents, rest_trs, trs_matrices, world_matrices


@dataclass(frozen=True)
class ReadContext:
    """The parsed asset and its rest node transforms; ``own`` tells whether the mm3d2x
    writer made it (then extras restore what glTF cannot hold)."""

    doc: GltfFile
    options: ReadOptions
    report: Report
    tree: dict[str, Any]
    nodes: list[dict[str, Any]]
    asset_extras: dict[str, Any]
    own: bool
    parents: np.ndarray  # (N,) parent node, -1 for roots
    order: np.ndarray  # node indices, parents before children
    rest: NodeTRS
    rest_local: np.ndarray  # (N, 4, 4)
    rest_world: np.ndarray  # (N, 4, 4)
    reachable: np.ndarray  # (N,) bool: under the drawn scene

    @classmethod
    def of(cls, doc: GltfFile, options: ReadOptions, report: Report) -> ReadContext:
        """The context of one parsed asset."""
        tree = doc.tree
        nodes = doc.items("nodes")
        asset_extras = tree["asset"].get("extras") or {}
        asset_extras = asset_extras if isinstance(asset_extras, dict) else {}
        parents = node_parents(doc)
        order = node_order(parents)
        rest = rest_trs(doc)
        rest_local = trs_matrices(rest.translation, rest.rotation, rest.scale)
        return cls(doc=doc, options=options, report=report, tree=tree, nodes=nodes,
                   asset_extras=asset_extras,
                   own=str(asset_extras.get("converter", "")).startswith("mm3d2x"),
                   parents=parents, order=order, rest=rest, rest_local=rest_local,
                   rest_world=world_matrices(rest_local, parents, order),
                   reachable=_reachable_nodes(doc, tree, parents, order))

    def extras(self, obj: dict[str, Any]) -> dict[str, Any]:
        """The writer's extras of a glTF object (none for assets it did not write)."""
        extras = obj.get("extras")
        return extras if isinstance(extras, dict) and self.own else {}

    def role(self, node: int) -> str | None:
        """What the writer made a node for (joint, point, rest_root), if it did."""
        return self.extras(self.nodes[node]).get(ROLE)

    def rigid_world(self, world: np.ndarray, what: str) -> np.ndarray:
        """World matrices with scale removed (MM3D transforms are rigid)."""
        t, q, s = anim.decompose_matrix(world)
        if np.any(np.abs(s - 1.0) > 1e-4):
            self.report.warn("joint-scale-dropped",
                             f"{what} carry scale; MM3D joints are rigid: scale dropped")
        return anim.compose_matrix(t, q)

    def model_name(self) -> str:
        """The writer's model name, else the scene's name, else the file's stem."""
        if "model_name" in self.asset_extras and self.own:
            return str(self.asset_extras["model_name"])
        scenes = self.doc.items("scenes")
        if scenes and scenes[int(self.tree.get("scene", 0))].get("name"):
            return str(scenes[int(self.tree.get("scene", 0))]["name"])
        return Path(self.doc.name).stem if self.doc.name != "<bytes>" else "model"

    def metadata(self) -> list[tuple[str, str]]:
        """The writer's MM3D metadata, else the asset's generator and copyright."""
        if self.own and isinstance(self.asset_extras.get("mm3d_metadata"), list):
            return [(str(k), str(v)) for k, v in self.asset_extras["mm3d_metadata"]]
        asset = self.tree["asset"]
        return [(f"gltf_{k}", str(asset[k])) for k in ("generator", "copyright") if k in asset]


def _reachable_nodes(doc: GltfFile, tree: dict[str, Any], parents: np.ndarray,
                     order: np.ndarray) -> np.ndarray:
    scenes = doc.items("scenes")
    if scenes:
        roots = scenes[int(tree.get("scene", 0))].get("nodes", [])
    else:
        roots = [i for i in range(len(parents)) if parents[i] < 0]
    mark = np.zeros(len(parents), dtype=bool)
    mark[np.asarray(roots, np.int64)] = True
    for i in order:
        if parents[i] >= 0 and mark[parents[i]]:
            mark[i] = True
    return mark
