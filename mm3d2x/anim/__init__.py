"""Animation evaluation: rest skeleton, pose at time t, skinning, frame clips, baking.

Every backend and test uses these functions for pose maths (spec sections 3–7).

Conventions: column vectors, 4×4 matrices ``M @ [x, y, z, 1]``; quaternions (x, y, z, w)
Hamilton; Euler (rx, ry, rz) radians meaning ``R = Rz·Ry·Rx``; float64 throughout.
Times are seconds; the pose functions take arrays of times and evaluate all of them
at once.
"""

from __future__ import annotations

from . import inverse
from .bake import (
    SUBFRAME_TOLERANCE,
    FrameBake,
    SkeletalBake,
    bake_frame_clip,
    bake_skeletal,
    interpolate_samples,
    rest_bbox_diagonal,
)
from .bounds import posed_bounds
from .clips import (
    FALLBACK_FRAME_FPS,
    FALLBACK_SKELETAL_FPS,
    animated_joints,
    clip_duration,
    clip_fps,
    effective_loop,
    report_loop_mode,
)
from .evaluate import point_transforms, vertex_positions
from .frames import (
    FRAME_EPSILON,
    frame_index,
    frame_indices,
    frame_point_matrices,
    frame_range_vertex_normals,
    frame_vertex_normals,
)
from .inverse import keys_from_local, keys_from_world, resample_grid
from .keyed import DenseTracks, evaluate_dense, frame_times_of
from .pose import LocalPose, local_to_world, skeletal_local_pose, skeletal_world_matrices
from .rotations import (
    affine_inverse,
    compose_matrix,
    decompose_matrix,
    euler_to_matrix,
    euler_to_quat,
    matrix_to_euler,
    matrix_to_euler_exact,
    matrix_to_quat,
    quat_multiply,
    quat_nlerp,
    quat_slerp,
    quat_to_matrix,
    rigid_inverse,
)
from .skeleton import joint_order, joint_parents, rest_local_matrices, rest_world_matrices
from .skinning import (
    WEIGHT_EPSILON,
    effective_weights,
    pose_points,
    rest_point_matrices,
    skin_corner_normals,
    skin_positions,
    skinning_matrices,
)
from .subframe import RestRig
from .uv import animated_uvs, uv_channels, uv_matrices

__all__ = [
    "inverse",
    "keys_from_local",
    "keys_from_world",
    "resample_grid",
    "posed_bounds",
    "SUBFRAME_TOLERANCE",
    "FALLBACK_FRAME_FPS",
    "FALLBACK_SKELETAL_FPS",
    "FRAME_EPSILON",
    "WEIGHT_EPSILON",
    "DenseTracks",
    "FrameBake",
    "LocalPose",
    "RestRig",
    "SkeletalBake",
    "affine_inverse",
    "animated_joints",
    "animated_uvs",
    "bake_frame_clip",
    "bake_skeletal",
    "clip_duration",
    "clip_fps",
    "compose_matrix",
    "decompose_matrix",
    "effective_loop",
    "report_loop_mode",
    "effective_weights",
    "evaluate_dense",
    "euler_to_matrix",
    "euler_to_quat",
    "frame_index",
    "frame_times_of",
    "frame_indices",
    "frame_point_matrices",
    "frame_range_vertex_normals",
    "frame_vertex_normals",
    "interpolate_samples",
    "joint_order",
    "joint_parents",
    "local_to_world",
    "matrix_to_euler",
    "matrix_to_euler_exact",
    "matrix_to_quat",
    "point_transforms",
    "pose_points",
    "quat_multiply",
    "quat_nlerp",
    "quat_slerp",
    "quat_to_matrix",
    "rest_bbox_diagonal",
    "rest_local_matrices",
    "rest_point_matrices",
    "rest_world_matrices",
    "rigid_inverse",
    "skeletal_local_pose",
    "skeletal_world_matrices",
    "skin_corner_normals",
    "skin_positions",
    "skinning_matrices",
    "uv_channels",
    "uv_matrices",
    "vertex_positions",
]
