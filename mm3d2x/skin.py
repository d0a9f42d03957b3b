"""Skin preparation shared by the glTF and USD writers: the influences a skinned mesh
can use (an existing joint, a finite weight above the evaluator's epsilon), renormalised
per vertex as the program does when skinning, and which vertices have none — those are
bound to a never-animated rest root joint so they stay where they are."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import anim
from .scene import Scene


@dataclass(frozen=True)
class SkinWeights:
    """Per vertex: up to four (joint, weight) pairs, weights summing to 1 or all 0."""

    #: (V, 4) scene joint per slot (0 where the slot is unused).
    joints: np.ndarray
    #: (V, 4) normalised weights (0 where the slot is unused).
    weights: np.ndarray

    @property
    def used(self) -> np.ndarray:
        """(V, 4) whether each slot carries a weight."""
        return np.asarray(self.weights > 0)

    @property
    def unweighted(self) -> np.ndarray:
        """(V,) vertices without a usable influence (bound to the rest root)."""
        return np.asarray(~self.used.any(axis=1))


def usable_weights(scene: Scene) -> SkinWeights:
    """The usable, renormalised influences of every vertex (all zero without joints)."""
    n = scene.vertex_count
    if not scene.joints or len(scene.vertex_influences) != n:
        return SkinWeights(np.zeros((n, 4), np.int64), np.zeros((n, 4)))
    joints, weights = anim.effective_weights(scene.vertex_influences)
    joints = np.asarray(joints, np.int64)
    weights = np.asarray(weights, np.float64)
    ok = (joints >= 0) & (joints < len(scene.joints)) & np.isfinite(weights) & (weights > 0)
    weights = np.where(ok, weights, 0.0)
    total = weights.sum(axis=1, keepdims=True)
    weights = np.divide(weights, total, out=np.zeros_like(weights), where=total > 0)
    return SkinWeights(np.where(ok, joints, 0), weights)


def needs_rest_root(scene: Scene, vertices: np.ndarray | None = None,
                    skin: SkinWeights | None = None) -> bool:
    """Whether some vertex (of ``vertices``, default all) has no usable influence
    (``skin``: the scene's :func:`usable_weights` when the caller has them)."""
    if not scene.joints or scene.vertex_count == 0:
        return False
    unweighted = (usable_weights(scene) if skin is None else skin).unweighted
    return bool(unweighted[vertices].any() if vertices is not None else unweighted.any())
