"""The rig: Skeleton (joints parents first, bind = world rest, rest = local rest) and
the mesh's skin primvars.

USD matrices are row-vector (translation in the last row): our column-vector matrices
are transposed on the way out. Joints are not prims, so their original names, their
scene indices and the extra root's path go in the Skeleton's ``customData["mm3d2x"]``.
Vertices without a usable weight must stay at rest; UsdSkel has no "unskinned vertex",
so they are bound with weight 1 to an extra root joint (identity, never animated) that
is the parent of every real root. The extra joint exists only when some vertex needs it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Sdf, Vt

from ... import anim
from ...report import Report
from ...scene import Scene
from .evaluated import SkinInfluences
from .mesh import MeshPrim
from .names import prim_names
from .specs import UNIFORM, Author, T

#: Joint name of the extra never-animated root.
REST_ROOT_NAME = "mm3d2x_rest_root"


@dataclass
class Rig:
    """The skeleton as written: USD joint order and the maps to scene joints."""

    #: (J,) scene joint index per USD joint slot, -1 for the extra rest root.
    scene_joint: np.ndarray
    #: (scene J,) USD slot of each scene joint.
    slot_of_joint: np.ndarray
    paths: list[str]
    rest_root: bool
    #: (J, 4, 4) column-vector local rest per USD slot.
    rest_local: np.ndarray
    #: (J, 4, 4) column-vector world rest per USD slot.
    rest_world: np.ndarray


def to_usd_matrices(matrices: np.ndarray) -> Vt.Matrix4dArray:
    """Column-vector (N, 4, 4) → USD's row-vector Matrix4dArray."""
    return Vt.Matrix4dArray.FromNumpy(np.ascontiguousarray(np.swapaxes(matrices, -1, -2)))


def build_rig(scene: Scene, *, needs_rest_root: bool, report: Report) -> Rig:
    """Order joints parents first and give each a unique path."""
    parents = anim.joint_parents(scene, report)
    order = anim.joint_order(scene, report)
    local = anim.rest_local_matrices(scene)
    world = anim.rest_world_matrices(scene, report)
    names = prim_names([j.name or "joint" for j in scene.joints],
                       reserved=[REST_ROOT_NAME] if needs_rest_root else [])
    path_of: dict[int, str] = {}
    prefix = REST_ROOT_NAME + "/" if needs_rest_root else ""
    for j in order.tolist():
        p = int(parents[j])
        path_of[j] = (path_of[p] + "/" if p >= 0 else prefix) + names[j]
    scene_joint = order.astype(np.int64)
    paths = [path_of[j] for j in order.tolist()]
    rest_local = local[order]
    rest_world = world[order]
    if needs_rest_root:
        scene_joint = np.concatenate([[-1], scene_joint])
        paths = [REST_ROOT_NAME] + paths
        eye = np.eye(4)[None]
        rest_local = np.concatenate([eye, rest_local])
        rest_world = np.concatenate([eye, rest_world])
    slot_of_joint = np.full(len(scene.joints), -1, np.int64)
    slot_of_joint[scene_joint[scene_joint >= 0]] = np.nonzero(scene_joint >= 0)[0]
    return Rig(scene_joint, slot_of_joint, paths, needs_rest_root, rest_local, rest_world)


def author_skeleton(author: Author, path: Sdf.Path, scene: Scene, rig: Rig) -> Sdf.Path:
    """Define the Skeleton prim with joints, bind and rest transforms."""
    author.define(path, "Skeleton")
    author.attribute(path, "joints", T.TokenArray, UNIFORM).set(Vt.TokenArray(rig.paths))
    author.attribute(path, "jointNames", T.TokenArray, UNIFORM).set(
        Vt.TokenArray([p.rsplit("/", 1)[-1] for p in rig.paths]))
    author.attribute(path, "bindTransforms", T.Matrix4dArray, UNIFORM).set(
        to_usd_matrices(rig.rest_world))
    author.attribute(path, "restTransforms", T.Matrix4dArray, UNIFORM).set(
        to_usd_matrices(rig.rest_local))
    original = [scene.joints[j].name if j >= 0 else "" for j in rig.scene_joint.tolist()]
    author.set_custom_data(path, "mm3d2x", {
        "jointNames": Vt.StringArray(original),
        "sceneJointIndices": Vt.IntArray.FromNumpy(rig.scene_joint.astype(np.int32)),
        "sceneJointParents": Vt.IntArray([int(j.parent) for j in scene.joints]),
        "restRootJoint": REST_ROOT_NAME if rig.rest_root else "",
    })
    author.apply_schema(path, "SkelBindingAPI")
    return path


def skin_arrays(skin: SkinInfluences, rig: Rig) -> tuple[np.ndarray, np.ndarray, int]:
    """(V·k) joint slots and weights of the influences; vertices with nothing usable
    bind to the rest root with weight 1."""
    slots = np.where(skin.valid, rig.slot_of_joint[skin.joints], 0)
    weights = np.array(skin.weights, copy=True)
    at_rest = skin.at_rest
    if at_rest.any():
        slots[at_rest] = 0  # slot 0 is the rest root when it exists
        weights[at_rest] = 0.0
        weights[at_rest, 0] = 1.0
    return slots.reshape(-1), weights.reshape(-1), skin.k


def bind_mesh(mesh: MeshPrim, skeleton: Sdf.Path, skin: SkinInfluences, rig: Rig) -> None:
    """Apply SkelBindingAPI on the mesh: skeleton, joint indices/weights, geomBind."""
    author = mesh.author
    author.apply_schema(mesh.path, "SkelBindingAPI")
    author.relationship(mesh.path, "skel:skeleton", [skeleton])
    slots, weights, k = skin_arrays(skin, rig)
    mesh.primvar("skel:jointIndices", T.IntArray, "vertex", k).set(
        Vt.IntArray.FromNumpy(slots.astype(np.int32)))
    mesh.primvar("skel:jointWeights", T.FloatArray, "vertex", k).set(
        Vt.FloatArray.FromNumpy(weights.astype(np.float32)))
    author.attribute(mesh.path, "primvars:skel:geomBindTransform", T.Matrix4d).set(
        to_usd_matrices(np.eye(4)[None])[0])
