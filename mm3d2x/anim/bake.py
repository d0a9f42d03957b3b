"""Clips sampled for exporters (spec 5.8, 7): dense per-frame samples or sparse ones.

Sparse bakes keep key times (plus 0, the end and the first-key jump samples) and add
frame samples until linear-translation / slerp-rotation playback of the samples stays
within ``tolerance × rest-bbox diagonal`` of the exact pose at every frame time. The
error is measured on the skinning matrices: for each joint, how far the corners of the
rest bounding box (vertices, points and joints) move between the exact and the
interpolated ``world · bind⁻¹``. A skinned vertex is a weighted mean of such images of
a point inside that box, so this bounds the error of every vertex and point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..report import Report
from ..scene import FrameClip, Scene, SkeletalClip
from .clips import animated_joints, clip_fps, effective_loop
from .frames import frame_point_matrices
from .pose import LocalPose, local_to_world, pack_tracks, skeletal_local_pose
from .rotations import compose_matrix, quat_slerp, rigid_inverse, sign_continuous
from .skeleton import compose_hierarchy, joint_parents, rest_world_matrices
from .skinning import pose_points, rest_point_matrices

#: Jump samples sit this fraction of a frame before a non-looping track's first key.
JUMP_FRACTION = 1e-3
#: Safety cap on refinement passes of a sparse bake (each adds ≥ 1 sample).
_MAX_REFINE_PASSES = 100_000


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


def _clip_id(scene: Scene, clip: SkeletalClip | FrameClip) -> str:
    try:
        return scene.clip_id_of(clip)
    except KeyError:
        return ""


def jump_times(scene: Scene, clip: SkeletalClip, fps: float) -> np.ndarray:
    """Times k/fps − δ (δ = 1/(1000·fps)) before every track's first key k > 0: the
    rest value held up to there makes linear playback step within δ."""
    firsts = []
    for kind in ("rotation", "translation"):
        f = pack_tracks(scene, clip, kind).first_frames
        firsts.append(f[(f > 0) & (f < int(clip.frame_count))])
    k = np.unique(np.concatenate(firsts)) if firsts else np.zeros(0)
    return (k - JUMP_FRACTION) / fps


def frame_times(frame_count: int, fps: float) -> np.ndarray:
    """(N+1,) times f/fps for f = 0…N−1, then the end T = N/fps."""
    n = max(int(frame_count), 0)
    return np.append(np.arange(n, dtype=np.float64) / fps, n / fps)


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
    fps = clip_fps(clip, report)
    count = max(int(clip.frame_count), 0)
    loop = effective_loop(scene, clip, legacy_loop=legacy_loop)
    dense = frame_times(count, fps)
    extra = np.zeros(0) if loop else jump_times(scene, clip, fps)
    candidates = np.unique(np.concatenate([dense, extra]))
    pose = skeletal_local_pose(scene, clip, candidates, legacy_loop=legacy_loop)
    if sparse and count > 0 and scene.joints:
        keep = _sparse_selection(scene, clip, candidates, pose, dense[:-1], extra,
                                 fps, tolerance)
        candidates = candidates[keep]
        pose = LocalPose(pose.translations[keep], pose.rotations[keep])
    world = local_to_world(scene, pose)
    joints = animated_joints(scene)
    return SkeletalBake(
        clip_id=_clip_id(scene, clip),
        name=clip.name,
        fps=fps,
        frame_count=count,
        duration=count / fps,
        loop=loop,
        stored_loop=bool(clip.loop),
        times=candidates,
        joints=joints,
        translations=pose.translations[:, joints],
        rotations=sign_continuous(pose.rotations[:, joints]),
        point_matrices=pose_points(scene, world, report),
    )


def rest_bbox_corners(scene: Scene) -> np.ndarray:
    """(8, 3) corners of the box around rest vertices, points and joints."""
    parts = [np.asarray(scene.positions, dtype=np.float64).reshape(-1, 3),
             rest_world_matrices(scene)[:, :3, 3], rest_point_matrices(scene)[:, :3, 3]]
    pts = np.concatenate(parts)
    if pts.shape[0] == 0:
        pts = np.zeros((1, 3))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    sel = (np.arange(8)[:, None] >> np.arange(3)[None, :]) & 1
    return np.where(sel == 1, hi, lo)


def rest_bbox_diagonal(scene: Scene) -> float:
    """Length of the rest bounding-box diagonal (1.0 for an empty model)."""
    c = rest_bbox_corners(scene)
    d = float(np.linalg.norm(c[7] - c[0]))
    return d if d > 0.0 else 1.0


def interpolate_samples(
    times: np.ndarray, pose: LocalPose, at: np.ndarray
) -> LocalPose:
    """Playback of samples as glTF LINEAR does it: lerp translations, slerp rotations."""
    if times.shape[0] == 1:
        rep = np.zeros(at.shape[0], dtype=np.int64)
        return LocalPose(pose.translations[rep], pose.rotations[rep])
    i = np.clip(np.searchsorted(times, at, side="right") - 1, 0, times.shape[0] - 2)
    s = np.clip((at - times[i]) / (times[i + 1] - times[i]), 0.0, 1.0)
    ta, tb = pose.translations[i], pose.translations[i + 1]
    trans = ta + s[:, None, None] * (tb - ta)
    rot = quat_slerp(pose.rotations[i], pose.rotations[i + 1],
                     np.broadcast_to(s[:, None], (at.shape[0], pose.rotations.shape[1])))
    return LocalPose(trans, rot)


def _sparse_selection(
    scene: Scene,
    clip: SkeletalClip,
    candidates: np.ndarray,
    pose: LocalPose,
    check: np.ndarray,
    extra: np.ndarray,
    fps: float,
    tolerance: float,
) -> np.ndarray:
    """Boolean mask over ``candidates`` of the samples a sparse bake keeps."""
    limit = tolerance * rest_bbox_diagonal(scene)
    corners = np.append(rest_bbox_corners(scene), np.ones((8, 1)), axis=1)  # (8, 4)
    parents = joint_parents(scene)
    inv_bind = rigid_inverse(rest_world_matrices(scene))

    check_idx = np.searchsorted(candidates, check)
    exact_pose = LocalPose(pose.translations[check_idx], pose.rotations[check_idx])
    exact = compose_hierarchy(parents, compose_matrix(exact_pose.translations,
                                                      exact_pose.rotations)) @ inv_bind

    key_frames = []
    for kind in ("rotation", "translation"):
        f = pack_tracks(scene, clip, kind).frames
        key_frames.append(f[(f >= 0) & (f <= int(clip.frame_count))])
    key_times = np.unique(np.concatenate(key_frames)) / fps
    wanted = np.concatenate([[candidates[0], candidates[-1]], key_times, extra])
    keep = np.isin(candidates, wanted)
    keep |= np.isclose(candidates[:, None], wanted[None, :], rtol=0, atol=1e-12).any(axis=1)

    def errors_at(rows: np.ndarray) -> np.ndarray:
        idx = np.flatnonzero(keep)
        played = interpolate_samples(candidates[idx],
                                     LocalPose(pose.translations[idx], pose.rotations[idx]),
                                     check[rows])
        approx = compose_hierarchy(parents, compose_matrix(played.translations,
                                                           played.rotations)) @ inv_bind
        moved = np.einsum("njab,cb->njca", (approx - exact[rows])[..., :3, :], corners)
        return np.linalg.norm(moved, axis=-1).max(axis=(1, 2))

    error = errors_at(np.arange(check.shape[0]))
    for _ in range(_MAX_REFINE_PASSES):
        bad = error > limit
        if not bad.any():
            break
        # Worst failing frame of each gap between kept samples becomes a sample.
        gap = np.searchsorted(candidates[keep], check, side="right")
        order = np.lexsort((-error, gap))
        first_of_gap = np.ones(order.shape[0], dtype=bool)
        first_of_gap[1:] = gap[order][1:] != gap[order][:-1]
        worst = order[first_of_gap]
        worst = worst[bad[worst]]
        keep[check_idx[worst]] = True
        # Only frames of the gaps just split can change.
        rows = np.flatnonzero(np.isin(gap, gap[worst]))
        error[rows] = errors_at(rows)
    return keep


def bake_frame_clip(
    scene: Scene, clip: FrameClip, *, legacy_loop: bool = True, report: Report | None = None
) -> FrameBake:
    """Sample a frame clip at every frame plus the end."""
    fps = clip_fps(clip, report)
    count = max(int(clip.frame_count), 0)
    loop = effective_loop(scene, clip, legacy_loop=legacy_loop)
    times = frame_times(count, fps)
    if count == 0:
        if report is not None:
            report.info("frame-clip-empty", f"frame clip {clip.name!r} has no frames",
                        section="frame animations")
        frames = np.array([-1], dtype=np.int64)
        points = rest_point_matrices(scene)[None]
    else:
        frames = np.append(np.arange(count, dtype=np.int64), 0 if loop else count - 1)
        points = np.stack([frame_point_matrices(scene, clip, int(f)) for f in frames])
    return FrameBake(
        clip_id=_clip_id(scene, clip),
        name=clip.name,
        fps=fps,
        frame_count=count,
        duration=count / fps,
        loop=loop,
        stored_loop=bool(clip.loop),
        times=times,
        frames=frames,
        point_matrices=points,
    )
