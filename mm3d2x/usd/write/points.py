"""Points (attachment tags) as Xform prims with a single transform op.

The op's default is the rest pose; clips add time samples (see :mod:`._clips`). The
original name, Euler rotation, position and influences go in ``customData["mm3d2x"]``
so the reader restores them exactly.
"""

from __future__ import annotations

import numpy as np
from pxr import Gf, Sdf, Vt

from ... import anim
from ...scene import Scene
from .names import prim_names
from .specs import UNIFORM, Attribute, Author, T

TRANSFORM_OP = "xformOp:transform"


def to_gf_matrix(m: np.ndarray) -> Gf.Matrix4d:
    """A column-vector (4, 4) matrix as USD's row-vector Gf.Matrix4d."""
    return Gf.Matrix4d(np.ascontiguousarray(m.T).tolist())


def author_points(
    author: Author, parent: Sdf.Path, scene: Scene, *, reserved: list[str]
) -> tuple[list[Attribute], np.ndarray]:
    """Define one Xform per point under ``parent``; returns their transform ops and the
    (P, 4, 4) rest matrices."""
    if not scene.points:
        return [], np.zeros((0, 4, 4))
    rest = anim.rest_point_matrices(scene)
    names = prim_names([p.name or "point" for p in scene.points], reserved=reserved)
    infl = scene.point_influences
    ops = []
    for pi, (point, name) in enumerate(zip(scene.points, names, strict=True)):
        path = parent.AppendChild(name)
        author.define(path, "Xform").SetInfo("displayName", point.name)
        custom = {"index": pi, "name": point.name,
                  "rotation": Gf.Vec3d(*map(float, point.rotation)),
                  "position": Gf.Vec3d(*map(float, point.position))}
        if pi < len(infl):
            custom["influenceJoints"] = Vt.IntArray.FromNumpy(infl.joints[pi].astype(np.int32))
            custom["influenceKinds"] = Vt.IntArray.FromNumpy(infl.kinds[pi].astype(np.int32))
            custom["influenceWeights"] = Vt.DoubleArray.FromNumpy(infl.weights[pi].astype(np.float64))
        author.set_custom_data(path, "mm3d2x", custom)
        op = author.attribute(path, TRANSFORM_OP, T.Matrix4d)
        author.attribute(path, "xformOpOrder", T.TokenArray, UNIFORM).set(
            Vt.TokenArray([TRANSFORM_OP]))
        op.set(to_gf_matrix(rest[pi]))
        ops.append(op)
    return ops, rest
