"""Animation evaluation: rest skeleton, pose at time t, skinning, frame clips, baking.

CONTRACT STUB — the names, signatures and result types below are fixed; bodies are
being implemented. Every backend and test uses these and nothing else for pose maths.

Conventions: column vectors, 4×4 matrices ``M @ [x, y, z, 1]``; quaternions (x, y, z, w)
Hamilton; Euler (rx, ry, rz) radians meaning ``R = Rz·Ry·Rx``; float64 throughout.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .report import Report
from .scene import Clip, FrameClip, Influences, Scene, SkeletalClip

#: Frame rates substituted for unusable stored ones (fps <= 0, NaN, inf).
FALLBACK_SKELETAL_FPS = 30.0
FALLBACK_FRAME_FPS = 10.0
#: Bias (in frames) so that t = f/fps lands on frame f in frame clips.
FRAME_EPSILON = 1e-4
#: Influence weights at or below this are ignored when skinning vertices.
WEIGHT_EPSILON = 1e-5


# -- rotations -------------------------------------------------------------------------

def euler_to_matrix(angles: np.ndarray) -> np.ndarray:
    """(..., 3) Euler radians → (..., 3, 3) rotation ``Rz·Ry·Rx``."""
    raise NotImplementedError


def euler_to_quat(angles: np.ndarray) -> np.ndarray:
    """(..., 3) Euler radians → (..., 4) unit quaternion (x, y, z, w) = qz⊗qy⊗qx."""
    raise NotImplementedError


def quat_to_matrix(quats: np.ndarray) -> np.ndarray:
    """(..., 4) quaternion (x, y, z, w), normalised first → (..., 3, 3)."""
    raise NotImplementedError


def matrix_to_quat(matrices: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation → (..., 4) unit quaternion (x, y, z, w), w >= 0."""
    raise NotImplementedError


def matrix_to_euler(matrices: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation → (..., 3) Euler radians, the reference program's formula."""
    raise NotImplementedError


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a⊗b of (..., 4) quaternions (x, y, z, w)."""
    raise NotImplementedError


def compose_matrix(translation: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """(..., 3) translation and (..., 4) quaternion → (..., 4, 4) ``[R | t]``."""
    raise NotImplementedError


def decompose_matrix(matrices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(..., 4, 4) → translation (..., 3), quaternion (..., 4), scale (..., 3)."""
    raise NotImplementedError


# -- rest skeleton ---------------------------------------------------------------------

def joint_parents(scene: Scene, report: Report | None = None) -> np.ndarray:
    """(J,) parent per joint, with self, cyclic and invalid parents made roots (-1),
    each reported."""
    raise NotImplementedError


def joint_order(scene: Scene, report: Report | None = None) -> np.ndarray:
    """(J,) joint indices, every parent before its children."""
    raise NotImplementedError


def rest_local_matrices(scene: Scene) -> np.ndarray:
    """(J, 4, 4) ``[R(rotation) | translation]`` of every joint."""
    raise NotImplementedError


def rest_world_matrices(scene: Scene, report: Report | None = None) -> np.ndarray:
    """(J, 4, 4) model-space rest (= bind) transforms, parents composed topologically."""
    raise NotImplementedError


# -- clips -----------------------------------------------------------------------------

def clip_fps(clip: Clip, report: Report | None = None) -> float:
    """The clip's fps, or the fallback (30 skeletal, 10 frame) when unusable."""
    raise NotImplementedError


def clip_duration(clip: Clip, report: Report | None = None) -> float:
    """``T = frame_count / fps`` seconds."""
    raise NotImplementedError


def effective_loop(scene: Scene, clip: Clip, *, legacy_loop: bool = True) -> bool:
    """Whether a clip loops: the stored bit, or True for pre-1.7 files when
    ``legacy_loop`` (the program that wrote them looped by default)."""
    raise NotImplementedError


def animated_joints(scene: Scene) -> np.ndarray:
    """Sorted indices of every joint any skeletal clip has a key for."""
    raise NotImplementedError


# -- skeletal pose ---------------------------------------------------------------------

@dataclass
class LocalPose:
    """Local joint transforms at n times: ``translations`` (n, J, 3), ``rotations``
    (n, J, 4) quaternions (x, y, z, w); rest · key composed (spec 5.4)."""

    translations: np.ndarray
    rotations: np.ndarray


def skeletal_local_pose(
    scene: Scene, clip: SkeletalClip, times: np.ndarray, *, legacy_loop: bool = True
) -> LocalPose:
    """Local TRS of every joint at each time (seconds). Past the end of a
    non-looping clip the last pose holds."""
    raise NotImplementedError


def skeletal_world_matrices(
    scene: Scene, clip: SkeletalClip, times: np.ndarray, *, legacy_loop: bool = True
) -> np.ndarray:
    """(n, J, 4, 4) model-space joint transforms at each time."""
    raise NotImplementedError


def local_to_world(scene: Scene, pose: LocalPose) -> np.ndarray:
    """(n, J, 4, 4) model-space transforms from local TRS (topological order)."""
    raise NotImplementedError


# -- skinning --------------------------------------------------------------------------

def effective_weights(influences: Influences) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4) joints and (N, 4) weights normalised over entries > 1e-5 (others 0,
    joint kept); a row of zeros means "stays at rest"."""
    raise NotImplementedError


def skinning_matrices(scene: Scene, world: np.ndarray) -> np.ndarray:
    """(..., J, 4, 4) ``world · rest_world⁻¹``."""
    raise NotImplementedError


def skin_positions(scene: Scene, world: np.ndarray) -> np.ndarray:
    """Linear-blend skinned vertex positions: (J,4,4) → (V,3), (n,J,4,4) → (n,V,3)."""
    raise NotImplementedError


def skin_corner_normals(scene: Scene, world: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Rotate (T, 3, 3) corner normals by the blended joint rotations (spec 6.3)."""
    raise NotImplementedError


def pose_points(scene: Scene, world: np.ndarray, report: Report | None = None) -> np.ndarray:
    """(P, 4, 4) or (n, P, 4, 4) model-space point transforms under a skeletal pose."""
    raise NotImplementedError


def rest_point_matrices(scene: Scene) -> np.ndarray:
    """(P, 4, 4) model-space rest transforms of the points."""
    raise NotImplementedError


# -- frame clips -----------------------------------------------------------------------

def frame_index(
    scene: Scene, clip: FrameClip, t: float, *, legacy_loop: bool = True
) -> int | None:
    """Frame shown at t: ``floor(t·fps + 1e-4)`` with the frame wrap rule; None when
    the clip has no frames. Past the end of a non-looping clip the last frame holds."""
    raise NotImplementedError


def frame_vertex_normals(scene: Scene, clip: FrameClip, frame: int) -> np.ndarray:
    """(V, 3) per-vertex normals of one frame as the program computes them (spec 7)."""
    raise NotImplementedError


def frame_point_matrices(scene: Scene, clip: FrameClip, frame: int) -> np.ndarray:
    """(P, 4, 4) point transforms stored for one frame."""
    raise NotImplementedError


# -- top level -------------------------------------------------------------------------

def vertex_positions(
    scene: Scene, clip: str | Clip, t: float, *, legacy_loop: bool = True
) -> np.ndarray:
    """The scene's vertices (V, 3) posed by a clip at ``t`` seconds, as the program
    draws them. ``clip``: an id, a clip object, a name, ``skeletal:NAME``/``frame:NAME``."""
    raise NotImplementedError


def point_transforms(
    scene: Scene, clip: str | Clip, t: float, *, legacy_loop: bool = True
) -> np.ndarray:
    """(P, 4, 4) point transforms under a clip at ``t`` seconds."""
    raise NotImplementedError


# -- baking ----------------------------------------------------------------------------

@dataclass
class SkeletalBake:
    """A skeletal clip sampled for exporters.

    ``times`` (n,) seconds, ascending, first 0 and last ``duration``; ``joints`` (k,)
    the joint indices covered (every joint any clip animates); ``translations``
    (n, k, 3) and ``rotations`` (n, k, 4) local TRS, quaternions sign-continuous;
    ``point_matrices`` (n, P, 4, 4) model-space point transforms.
    """

    clip_id: str
    name: str
    fps: float
    frame_count: int
    duration: float
    loop: bool
    stored_loop: bool
    times: np.ndarray
    joints: np.ndarray
    translations: np.ndarray
    rotations: np.ndarray
    point_matrices: np.ndarray


@dataclass
class FrameBake:
    """A frame clip sampled for exporters: ``times`` (F+1,) = f/fps plus the end at
    ``duration``; ``frames`` (F+1,) the frame shown from each time on;
    ``point_matrices`` (F+1, P, 4, 4)."""

    clip_id: str
    name: str
    fps: float
    frame_count: int
    duration: float
    loop: bool
    stored_loop: bool
    times: np.ndarray
    frames: np.ndarray
    point_matrices: np.ndarray


def bake_skeletal(
    scene: Scene,
    clip: SkeletalClip,
    *,
    legacy_loop: bool = True,
    sparse: bool = False,
    tolerance: float = 1e-5,
    report: Report | None = None,
) -> SkeletalBake:
    """Sample a skeletal clip at every frame plus the end (dense), or at key times
    with samples added where interpolation strays > tolerance × bbox (sparse)."""
    raise NotImplementedError


def bake_frame_clip(
    scene: Scene, clip: FrameClip, *, legacy_loop: bool = True, report: Report | None = None
) -> FrameBake:
    """Sample a frame clip at every frame plus the end."""
    raise NotImplementedError
