"""Reading a UsdSkel rig: joints (rest = bind), skin weights, animation as MM3D keys.

MM3D keys are deltas on the rest local transform (``local(t) = rest · key(t)``) in a
hierarchy whose roots live in model space. A USD animation is sampled through UsdSkel
(joint transforms in skeleton space at each time code), moved into model space by the
skeleton's world transform (and the up-axis fix), made local to the MM3D parent and
divided by the rest local transform. Keys are written at every sampled frame, so the
pose at each frame time is exactly the source's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel

from ... import anim
from ...anim import matrix_to_euler_exact
from ...report import Report
from ...scene import MAX_INFLUENCES, InfluenceKind, Influences, Joint, JointKeys

#: Key tracks whose deltas stay below this at every frame are left out.
CONSTANT_TRACK_TOLERANCE = 1e-9


def usd_to_numpy_matrices(values) -> np.ndarray:  # type: ignore[no-untyped-def]
    """USD row-vector matrices → (N, 4, 4) column-vector float64."""
    arr = np.asarray(values, np.float64).reshape(-1, 4, 4)
    return np.ascontiguousarray(np.swapaxes(arr, -1, -2))


def gf_matrix(m) -> np.ndarray:  # type: ignore[no-untyped-def]
    """One Gf.Matrix4d → (4, 4) column-vector."""
    return np.array(m, np.float64).reshape(4, 4).T


def rigid_part(matrices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Matrices with their scale removed (rotation orthonormalised), and the scales."""
    t, q, s = anim.decompose_matrix(matrices)
    return anim.compose_matrix(t, q), s


@dataclass
class SkeletonData:
    """One skeleton as read, with maps between USD joint slots and scene joints."""

    query: UsdSkel.SkeletonQuery
    prim: Usd.Prim
    #: (4, 4) skeleton space → model space (up-axis fix · skeleton world transform).
    to_model: np.ndarray
    #: (J_usd,) scene joint index per USD slot, -1 for dropped slots (our rest root).
    scene_index: np.ndarray
    joints: list[Joint]
    #: (J_scene, 4, 4) rest local matrices (rigid).
    rest_local: np.ndarray


def read_skeleton(cache: UsdSkel.Cache, skeleton: UsdSkel.Skeleton, up_fix: np.ndarray,
                  xform_cache: UsdGeom.XformCache, report: Report) -> SkeletonData:
    """Joints of ``skeleton`` with rest = bind pose in model space."""
    query = cache.GetSkelQuery(skeleton)
    prim = skeleton.GetPrim()
    tokens = [str(t) for t in query.GetJointOrder()]
    count = len(tokens)
    parents_usd = np.asarray(query.GetTopology().GetParentIndices(), np.int64)
    to_model = up_fix @ gf_matrix(xform_cache.GetLocalToWorldTransform(prim))
    custom = prim.GetCustomDataByKey("mm3d2x") or {}
    own = isinstance(custom, dict) and len(custom.get("sceneJointIndices", [])) == count
    scene_index = (np.asarray(custom["sceneJointIndices"], np.int64) if own
                   else np.arange(count, dtype=np.int64))
    kept = np.nonzero(scene_index >= 0)[0]
    scene_count = len(kept)
    slot_of_scene = np.full(scene_count, -1, np.int64)
    slot_of_scene[scene_index[kept]] = kept

    bind = skeleton.GetBindTransformsAttr().Get()
    if bind is not None and len(bind) == count:
        bind_skel = usd_to_numpy_matrices(bind)
    else:
        report.info("bind-pose-missing", f"{prim.GetPath()}: no bindTransforms; the rest pose is used")
        bind_skel = usd_to_numpy_matrices(query.ComputeJointSkelTransforms(Usd.TimeCode.Default(), True))
    world, scales = rigid_part(to_model @ bind_skel)
    if np.abs(np.abs(scales) - 1.0).max(initial=0.0) > 1e-4:
        report.warn("joint-scale-dropped", f"{prim.GetPath()}: joint bind transforms carry scale; dropped")

    names_attr = skeleton.GetJointNamesAttr().Get()
    names = list(custom.get("jointNames", [])) if own else (
        [str(n) for n in names_attr] if names_attr is not None and len(names_attr) == count
        else [t.rsplit("/", 1)[-1] for t in tokens])
    parent_scene = np.array([scene_index[p] if p >= 0 else -1 for p in parents_usd.tolist()], np.int64)

    rest_usd = skeleton.GetRestTransformsAttr().Get()
    if own and rest_usd is not None and len(rest_usd) == count:
        local_slot, _ = rigid_part(usd_to_numpy_matrices(rest_usd))
    else:
        parent_world = np.where((parents_usd >= 0)[:, None, None],
                                world[np.clip(parents_usd, 0, None)], np.eye(4))
        local_slot = anim.rigid_inverse(parent_world) @ world
    rest_local = local_slot[slot_of_scene]
    rotations = matrix_to_euler_exact(rest_local[:, :3, :3])
    joints = [
        Joint(name=str(names[u]), parent=int(parent_scene[u]),
              rotation=rotations[j], translation=rest_local[j, :3, 3].copy())
        for j, u in enumerate(slot_of_scene.tolist())
    ]
    stored_parents = custom.get("sceneJointParents") if own else None
    if stored_parents is not None and len(stored_parents) == scene_count:
        for j, p in enumerate(stored_parents):
            joints[j].parent = int(p)
    return SkeletonData(query, prim, to_model, scene_index, joints, rest_local)


def model_joint_transforms(skel: SkeletonData, codes: np.ndarray) -> np.ndarray:
    """(n, J_scene, 4, 4) model-space joint transforms at each time code."""
    slot_of_scene = np.full(len(skel.joints), -1, np.int64)
    kept = np.nonzero(skel.scene_index >= 0)[0]
    slot_of_scene[skel.scene_index[kept]] = kept
    out = np.empty((len(codes), len(skel.joints), 4, 4))
    for i, code in enumerate(np.asarray(codes, np.float64).tolist()):
        skel_space = usd_to_numpy_matrices(skel.query.ComputeJointSkelTransforms(Usd.TimeCode(code)))
        out[i] = (skel.to_model @ skel_space)[slot_of_scene]
    world, _ = rigid_part(out)
    return world


def keys_from_transforms(joints: list[Joint], parents: np.ndarray, rest_local: np.ndarray,
                         world: np.ndarray) -> dict[int, JointKeys]:
    """MM3D keys at frames 0…n-1 reproducing the model-space ``world`` (n, J, 4, 4)."""
    size = float(np.abs(rest_local[:, :3, 3]).max(initial=0.0)) if len(joints) else 1.0
    return anim.inverse.keys_from_world(world, parents, rest_local, size=size)


def read_influences(query: UsdSkel.SkinningQuery, point_count: int, skel: SkeletonData,
                    report: Report) -> Influences:
    """Up to 4 influences per vertex in scene joint indices (the strongest kept)."""
    result = query.ComputeVaryingJointInfluences(point_count, Usd.TimeCode.Default())
    out = Influences.empty(point_count)
    if not result:
        return out
    indices, weights = result
    k = query.GetNumInfluencesPerComponent()
    idx = np.asarray(indices, np.int64).reshape(point_count, k)
    w = np.asarray(weights, np.float64).reshape(point_count, k)
    order = query.GetJointOrder()
    if order:
        skel_tokens = {str(t): i for i, t in enumerate(skel.query.GetJointOrder())}
        remap = np.array([skel_tokens.get(str(t), -1) for t in order], np.int64)
        idx = np.where((idx >= 0) & (idx < len(remap)), remap[np.clip(idx, 0, len(remap) - 1)], -1)
    in_range = (idx >= 0) & (idx < len(skel.scene_index))
    scene_joint = np.where(in_range, skel.scene_index[np.clip(idx, 0, len(skel.scene_index) - 1)], -1)
    w = np.where(scene_joint >= 0, w, 0.0)
    scene_joint = np.where(w > 0, scene_joint, -1)
    if k > MAX_INFLUENCES:
        report.warn("influence-limit",
                    f"{query.GetPrim().GetPath()}: {k} influences per vertex; the 4 strongest kept")
    strongest = np.argsort(-w, axis=1, kind="stable")[:, :MAX_INFLUENCES]
    w = np.take_along_axis(w, strongest, axis=1)
    scene_joint = np.take_along_axis(scene_joint, strongest, axis=1)
    total = w.sum(axis=1, keepdims=True)
    w = np.divide(w, total, out=np.zeros_like(w), where=total > 0)
    slots = min(k, MAX_INFLUENCES)
    out.joints[:, :slots] = np.where(w > 0, scene_joint, -1)[:, :slots]
    out.weights[:, :slots] = np.where(w > 0, w, 0.0)[:, :slots]
    out.kinds[:, :slots] = InfluenceKind.CUSTOM
    return out
