"""The layer's large computed arrays, evaluated before the USD library is loaded.

Corner normals, skin influences and the extents hint are pure numpy work over every
triangle or vertex, with temporaries several times the size of their results. Doing
it first, and keeping only the float32 results, means those temporaries never sit on
top of the USD library's own memory, nor of the arrays the layer already holds: the
conversion's peak memory is the larger of the two phases, not their sum. Nothing here
imports ``pxr``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ... import anim
from ...options import WriteOptions
from ...scene import Scene
from ...skin import usable_weights


@dataclass(frozen=True)
class SkinInfluences:
    """Per vertex, its ``k`` usable influences first (k = the largest count, ≥ 1)."""

    #: (V, k) scene joint of each influence (0 where unused).
    joints: np.ndarray
    #: (V, k) weights summing to 1 per vertex, 0 where unused.
    weights: np.ndarray
    #: (V, k) whether each influence is used.
    valid: np.ndarray
    #: (V,) vertices without a usable influence (bound to the rest root).
    at_rest: np.ndarray
    k: int


@dataclass
class LayerValues:
    """What :func:`evaluate` computed for one scene and its write options. The writer
    drops the arrays once the layer holds them (:meth:`release`)."""

    #: (3T, 3) float32 corner normals as written; None when the mesh holds none.
    corner_normals: np.ndarray | None
    #: Skin influences; None without joints or vertices.
    skin: SkinInfluences | None
    #: Whether some vertex has no usable influence (the skeleton gets a rest root).
    needs_rest_root: bool
    #: float32 (lo, hi) of every pose of every clip, rounded outward; None without a mesh.
    extents_hint: tuple[np.ndarray, np.ndarray] | None

    def release(self) -> None:
        """Drop the per-corner and per-vertex arrays (written; the layer has copies)."""
        self.corner_normals = None
        self.skin = None


def writes_normals(scene: Scene, options: WriteOptions) -> bool:
    """Whether the mesh holds normals: rest normals alone would be wrong during frame
    clips, so without frame-clip normals it holds none and consumers compute them."""
    with_frames = any(c.kind == "frame" or getattr(c, "morph", None) is not None
                      for _cid, c in scene.clips())
    return scene.vertex_count > 0 and (options.usd_frame_normals or not with_frames)


def corner_normals32(scene: Scene, options: WriteOptions) -> np.ndarray:
    """(3T, 3) float32 corner normals of the kind ``options.normals`` picks."""
    from ...normals import corner_normals

    normals = corner_normals(scene)
    chosen = normals.vn if options.normals == "vn" else normals.final
    return np.ascontiguousarray(chosen.reshape(-1, 3), np.float32)


def skin_influences(scene: Scene) -> SkinInfluences:
    """Each vertex's usable influences moved to the front and cut to the largest count;
    vertices with none are marked to bind to the rest root."""
    skin = usable_weights(scene)
    joints, weights, used = skin.joints, skin.weights, skin.used
    per_vertex = used.sum(axis=1)
    k = max(int(per_vertex.max(initial=0)), 1)
    front = np.argsort(~used, axis=1, kind="stable")
    joints = np.take_along_axis(joints, front, axis=1)[:, :k]
    weights = np.take_along_axis(np.where(used, weights, 0.0), front, axis=1)[:, :k]
    valid = weights > 0
    joints = np.clip(joints, 0, max(len(scene.joints) - 1, 0))
    weights = np.where(valid, weights, 0.0)
    totals = weights.sum(axis=1, keepdims=True)
    weights = np.divide(weights, totals, out=np.zeros_like(weights), where=totals > 0)
    return SkinInfluences(joints, weights, valid, per_vertex == 0, k)


def extents_hint(scene: Scene, options: WriteOptions) -> tuple[np.ndarray, np.ndarray]:
    """The float32 box of every pose of every clip, rounded outward: a hint must hold
    the geometry, and float32's nearest value may not."""
    lo, hi = anim.posed_bounds(scene, [cid for cid, _c in scene.clips()],
                               legacy_loop=options.legacy_loop)
    lo32, hi32 = lo.astype(np.float32), hi.astype(np.float32)
    lo32 = np.where(lo32 > lo, np.nextafter(lo32, np.float32(-np.inf)), lo32)
    hi32 = np.where(hi32 < hi, np.nextafter(hi32, np.float32(np.inf)), hi32)
    return lo32, hi32


def evaluate(scene: Scene, options: WriteOptions) -> LayerValues:
    """The large arrays the layer of ``scene`` is written from."""
    has_mesh = scene.vertex_count > 0
    skinned = bool(scene.joints) and has_mesh
    skin = skin_influences(scene) if skinned else None
    return LayerValues(
        corner_normals=corner_normals32(scene, options) if writes_normals(scene, options) else None,
        skin=skin,
        needs_rest_root=bool(skin is not None and skin.at_rest.any()),
        extents_hint=extents_hint(scene, options) if has_mesh else None,
    )
