"""The sub-frame refinement as it was before the analytic bound (every interval with a
turn measured at three points): the reference the cheaper check is compared with."""

from __future__ import annotations

import math

import numpy as np

from mm3d2x.anim.bake import _PoseError, interpolate_samples
from mm3d2x.anim.pose import LocalPose, skeletal_local_pose
from mm3d2x.scene import Scene, SkeletalClip

# The constants as they were.
_MAX_SUBFRAME_PASSES = 4
_SMALL_TURN = 0.01
_JUMP_INTERVAL_FRAMES = 0.01

def reference_refinement(
    scene: Scene,
    clip: SkeletalClip,
    times: np.ndarray,
    pose: LocalPose,
    fps: float,
    tolerance: float,
    legacy_loop: bool,
    max_passes: int = _MAX_SUBFRAME_PASSES,
) -> tuple[np.ndarray, LocalPose]:
    """Add samples inside frame intervals where players' slerp between per-frame samples
    strays from the program's NLERP between keys (fast turns over keys several frames
    apart). Checked at a quarter, half and three quarters of each interval; the worst
    failing point of an interval becomes a sample, and the halves are checked again."""
    err = _PoseError(scene, tolerance)
    fractions = np.array([0.25, 0.5, 0.75])
    # Intervals shorter than this are the first-key jumps: steps, not motion.
    min_span = _JUMP_INTERVAL_FRAMES / fps
    # Translations are linear in both; only rotation steps can bend differently. A step
    # below _SMALL_TURN radians on every joint strays by far less than any tolerance
    # (the gap between the two curves shrinks with the square of the step).
    cos_half = np.abs(np.sum(pose.rotations[1:] * pose.rotations[:-1], axis=-1)).min(axis=1)
    check = cos_half < math.cos(_SMALL_TURN / 2)
    for _ in range(max_passes):
        span = np.diff(times)
        rows = np.flatnonzero(check & (span > min_span))
        if rows.size == 0:
            break
        at = (times[rows, None] + span[rows, None] * fractions).ravel()
        exact = err.skinning(skeletal_local_pose(scene, clip, at, legacy_loop=legacy_loop))
        played = err.skinning(interpolate_samples(times, pose, at))
        error = err.between(exact, played).reshape(rows.size, fractions.size)
        bad = error.max(axis=1) > err.limit
        if not bad.any():
            break
        new_times = at.reshape(rows.size, fractions.size)[bad, error[bad].argmax(axis=1)]
        new_pose = skeletal_local_pose(scene, clip, new_times, legacy_loop=legacy_loop)
        order = np.argsort(np.concatenate([times, new_times]), kind="stable")
        is_new = order >= times.shape[0]
        times = np.concatenate([times, new_times])[order]
        pose = LocalPose(
            np.concatenate([pose.translations, new_pose.translations])[order],
            np.concatenate([pose.rotations, new_pose.rotations])[order],
        )
        # Only the two halves of each split interval need another look.
        check = is_new[1:] | is_new[:-1]
    return times, pose
