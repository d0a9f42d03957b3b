"""Clips sampled for exporters (spec 5.8, 7): dense per-frame samples or sparse ones.

Sparse bakes keep key times (plus 0, the end and the first-key jump samples) and add
frame samples until linear-translation / slerp-rotation playback of the samples stays
within ``tolerance × rest-bbox diagonal`` of the exact pose at every frame time. The
error is measured on the skinning matrices: for each joint, how far the corners of the
box around what it moves (its influenced vertices and points, its rest position) move
between the exact and the interpolated ``world · bind⁻¹``. A skinned vertex is a
weighted mean of such images, so this bounds the error of every vertex and point.

Dense bakes also get samples inside frame intervals where players' slerp between
frames would stray from the program's NLERP between keys by more than
``SUBFRAME_TOLERANCE`` × diagonal, measured the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..arrays import sorted_unique
from ..report import Report
from ..scene import FrameClip, Interpolation, Playback, Scene, SkeletalClip
from .clips import animated_joints, clip_duration, clip_fps, effective_loop
from .frames import frames_point_matrices, per_key_point_matrices
from .keyed import clip_length, frame_times_of
from .pose import (
    LocalPose,
    PackedTracks,
    TrackSegments,
    local_to_world,
    pack_tracks,
    skeletal_local_pose,
    skeletal_world_matrices,
)
from .rotations import compose_matrix, quat_slerp, rigid_inverse, sign_continuous
from .skeleton import compose_hierarchy, joint_parents, rest_world_matrices
from .skinning import pose_points, rest_point_matrices
from .subframe import JUMP_INTERVAL_FRAMES, RestRig, joint_boxes, refine_between_samples

#: Jump samples sit this fraction of a frame before a non-looping track's first key.
JUMP_FRACTION = 1e-3
#: Safety cap on refinement passes of a sparse bake (each adds ≥ 1 sample).
_MAX_REFINE_PASSES = 100_000
#: Between frames, how far (× rest bbox diagonal, bounded via the bbox corners) a
#: player's interpolation may stray from the program's motion before samples are added.
SUBFRAME_TOLERANCE = 1e-3
#: Sample intervals shorter than this many frames are first-key jumps.
_JUMP_INTERVAL_FRAMES = JUMP_INTERVAL_FRAMES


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
    scales: np.ndarray | None = None


@dataclass
class FrameBake:
    """A frame clip sampled for exporters: ``times`` (F+1,) = f/fps plus the end at
    ``duration``; ``frames`` (F+1,) the frame shown from each time on;
    ``point_matrices`` (F+1, P, 4, 4). ``blend``: the source blends linearly from each
    sample to the next (per-key clips; jump samples δ before step keys make steps),
    rather than showing each frame until the next one."""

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
    blend: bool = False


def _clip_id(scene: Scene, clip: SkeletalClip | FrameClip) -> str:
    try:
        return scene.clip_id_of(clip)
    except KeyError:
        return ""


def _clip_header(
    scene: Scene, clip: SkeletalClip | FrameClip, legacy_loop: bool, report: Report | None
) -> dict[str, Any]:
    """The fields both bake results share: id, name, usable fps, frames, duration and
    the effective and stored loop."""
    fps = clip_fps(clip, report)
    count = max(int(clip.frame_count), 0)
    return {
        "clip_id": _clip_id(scene, clip),
        "name": clip.name,
        "fps": fps,
        "frame_count": count,
        "duration": clip_duration(clip),
        "loop": effective_loop(scene, clip, legacy_loop=legacy_loop),
        "stored_loop": bool(clip.loop),
    }


def jump_times(scene: Scene, clip: SkeletalClip, fps: float) -> np.ndarray:
    """Times k/fps − δ (δ = 1/(1000·fps)) before every track's first key k > 0: the
    rest value held up to there makes linear playback step within δ."""
    firsts = []
    for kind in ("rotation", "translation"):
        f = pack_tracks(scene, clip, kind).first_frames
        firsts.append(f[(f > 0) & (f < int(clip.frame_count))])
    k = sorted_unique(np.concatenate(firsts)) if firsts else np.zeros(0)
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
    subframe_tolerance: float | None = SUBFRAME_TOLERANCE,
    rest: RestRig | None = None,
) -> SkeletalBake:
    """Sample a skeletal clip at every frame plus the end (dense), or at key times
    with samples added where interpolation strays > tolerance × bbox (sparse).

    Dense bakes also get samples inside frame intervals where a player's slerp between
    frames would stray more than ``subframe_tolerance`` × bbox from the program's own
    motion (None: frames only). ``rest``: the scene's :class:`RestRig`, for the bakes
    of several clips of one unchanged scene to share what that check derives from the
    rest pose (made anew when absent or made for another scene)."""
    header = _clip_header(scene, clip, legacy_loop, report)
    if clip.playback is Playback.PER_KEY:
        return _bake_per_key(scene, clip, header, legacy_loop, report)
    fps, count, loop = header["fps"], header["frame_count"], header["loop"]
    dense = frame_times(count, fps)
    extra = np.zeros(0) if loop else jump_times(scene, clip, fps)
    candidates = sorted_unique(np.concatenate([dense, extra]))
    segments: dict[str, tuple[PackedTracks, TrackSegments]] = {}
    pose = skeletal_local_pose(scene, clip, candidates, legacy_loop=legacy_loop,
                               segments=segments)
    if sparse and count > 0 and scene.joints:
        keep = _sparse_selection(scene, clip, candidates, pose, dense[:-1], extra,
                                 fps, tolerance)
        candidates = candidates[keep]
        pose = LocalPose(pose.translations[keep], pose.rotations[keep])
    world = local_to_world(scene, pose)
    if not sparse and count > 0 and scene.joints and subframe_tolerance is not None:
        candidates, pose, world = refine_between_samples(
            scene, clip, candidates, pose, world, segments, fps, subframe_tolerance,
            legacy_loop, rest)
    joints = animated_joints(scene)
    return SkeletalBake(
        **header,
        times=candidates,
        joints=joints,
        translations=pose.translations[:, joints],
        rotations=sign_continuous(pose.rotations[:, joints]),
        point_matrices=pose_points(scene, world, report),
    )


def per_key_sample_times(times: np.ndarray, key_frames: list[np.ndarray],
                         step_frames: list[np.ndarray], length: float, fps: float
                         ) -> np.ndarray:
    """Samples at which linear playback (lerp, slerp) of per-key motion is exact: 0,
    every key time, the end, and a sample δ before each step key (the held value)."""
    keys = np.concatenate([times[f] for f in key_frames]) if key_frames else np.zeros(0)
    steps = np.concatenate([times[f] for f in step_frames]) if step_frames else np.zeros(0)
    whole = np.arange(int(math.floor(length)) + 1, dtype=np.float64)
    jumps = steps[steps > JUMP_FRACTION] - JUMP_FRACTION
    frames = np.concatenate([[0.0, length], keys, jumps, whole])
    frames = frames[(frames >= 0.0) & (frames <= length)]
    return sorted_unique(frames) / fps


def _bake_per_key(scene: Scene, clip: SkeletalClip, header: dict[str, Any],
                  legacy_loop: bool, report: Report | None) -> SkeletalBake:
    """Per-key clips: keys are sampled where they are, so players' linear playback
    of the samples is the source's motion (within δ at step keys)."""
    fps, count = header["fps"], header["frame_count"]
    times = frame_times_of(clip.frame_times, count)
    tracks = [t for k in clip.keys.values() for t in (k.rotation, k.translation, k.scale)
              if len(t)]
    key_frames = [np.asarray(t.frames, np.int64) for t in tracks]
    key_frames = [f[(f >= 0) & (f < count)] for f in key_frames]
    steps = [np.asarray(t.frames, np.int64)[t.modes() == Interpolation.STEP] for t in tracks]
    steps = [f[(f >= 0) & (f < count)] for f in steps]
    length = clip_length(clip.length, count)
    if not math.isfinite(length) or length < 0:
        length = float(count)
    samples = per_key_sample_times(times, key_frames, steps, length, fps)
    pose = skeletal_local_pose(scene, clip, samples, legacy_loop=legacy_loop)
    world = skeletal_world_matrices(scene, clip, samples, legacy_loop=legacy_loop)
    joints = animated_joints(scene)
    scales = None if pose.scales is None else pose.scales[:, joints]
    return SkeletalBake(
        **header,
        times=samples,
        joints=joints,
        translations=pose.translations[:, joints],
        rotations=sign_continuous(pose.rotations[:, joints]),
        point_matrices=_points_of(scene, clip, world, samples, legacy_loop, report),
        scales=scales,
    )


def _points_of(scene: Scene, clip: SkeletalClip, world: np.ndarray, samples: np.ndarray,
               legacy_loop: bool, report: Report | None) -> np.ndarray:
    if clip.morph is None:
        return pose_points(scene, world, report)
    return np.stack([pose_points(scene, w, report, base=per_key_point_matrices(
        scene, clip.morph, float(t), legacy_loop=legacy_loop))
        for w, t in zip(world, samples, strict=True)]) if samples.size else \
        rest_point_matrices(scene)[None][:0]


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


class _PoseError:
    """How far playback of a pose strays from the exact pose, bounded per joint: the
    largest displacement a joint's skinning-matrix error gives a corner of the box
    around what that joint moves (the vertices and points it influences, and its own
    rest position). A skinned vertex is a weighted mean of such images, so this bounds
    the error of every vertex and point."""

    def __init__(self, scene: Scene, tolerance: float) -> None:
        self.limit = tolerance * rest_bbox_diagonal(scene)
        self.parents = joint_parents(scene)
        rest = rest_world_matrices(scene)
        self.inv_bind = rigid_inverse(rest)
        self.corners = joint_boxes(scene, rest[:, :3, 3])  # (J, 4, 8)

    def skinning(self, pose: LocalPose) -> np.ndarray:
        local = compose_matrix(pose.translations, pose.rotations)
        return compose_hierarchy(self.parents, local) @ self.inv_bind

    def between(self, exact: np.ndarray, played: np.ndarray) -> np.ndarray:
        """(n,) errors of (n, J, 4, 4) skinning matrices against exact ones."""
        moved = (played - exact)[..., :3, :] @ self.corners  # (n, J, 3, 8)
        return np.sqrt(np.einsum("njac,njac->njc", moved, moved)).max(axis=(1, 2))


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
    err = _PoseError(scene, tolerance)
    limit = err.limit
    check_idx = np.searchsorted(candidates, check)
    exact = err.skinning(LocalPose(pose.translations[check_idx], pose.rotations[check_idx]))

    key_frames = []
    for kind in ("rotation", "translation"):
        f = pack_tracks(scene, clip, kind).frames
        key_frames.append(f[(f >= 0) & (f <= int(clip.frame_count))])
    key_times = sorted_unique(np.concatenate(key_frames)) / fps
    wanted = np.concatenate([[candidates[0], candidates[-1]], key_times, extra])
    keep = np.isin(candidates, wanted)
    keep |= np.isclose(candidates[:, None], wanted[None, :], rtol=0, atol=1e-12).any(axis=1)

    def errors_at(rows: np.ndarray) -> np.ndarray:
        idx = np.flatnonzero(keep)
        played = interpolate_samples(candidates[idx],
                                     LocalPose(pose.translations[idx], pose.rotations[idx]),
                                     check[rows])
        return err.between(exact[rows], err.skinning(played))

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
    header = _clip_header(scene, clip, legacy_loop, report)
    fps, count, loop = header["fps"], header["frame_count"], header["loop"]
    if clip.playback is Playback.PER_KEY and count > 0:
        return _bake_frames_per_key(scene, clip, header, legacy_loop)
    times = frame_times(count, fps)
    if count == 0:
        if report is not None:
            report.info("clip-empty", f"frame clip {clip.name!r} has no frames",
                        section="frame animations")
        frames = np.array([-1], dtype=np.int64)
        points = rest_point_matrices(scene)[None]
    else:
        frames = np.append(np.arange(count, dtype=np.int64), 0 if loop else count - 1)
        points = frames_point_matrices(scene, clip, frames)
    return FrameBake(
        **header,
        times=times,
        frames=frames,
        point_matrices=points,
    )


def _bake_frames_per_key(scene: Scene, clip: FrameClip, header: dict[str, Any],
                         legacy_loop: bool) -> FrameBake:
    """A per-key frame clip: its frames at their times, blended linearly from one to
    the next as the source does per vertex; a frame reached by a step key of any
    vertex gets a sample δ before it showing the frame before."""
    fps, count, loop = header["fps"], header["frame_count"], header["loop"]
    times = frame_times_of(clip.frame_times, count)
    length = clip_length(clip.length, count)
    if not math.isfinite(length) or length < times[-1]:
        length = float(times[-1])
    frames = np.arange(count, dtype=np.int64)
    if clip.key_modes is not None:
        stepped = np.flatnonzero((np.asarray(clip.key_modes) == Interpolation.STEP).any(axis=1))
        stepped = stepped[(stepped > 0) & (times[stepped] - times[stepped - 1] > JUMP_FRACTION)]
    else:
        stepped = np.zeros(0, np.int64)
    at = np.concatenate([times, times[stepped] - JUMP_FRACTION, [length]])
    shown = np.concatenate([frames, stepped - 1, [0 if loop else count - 1]])
    order = np.argsort(at, kind="stable")
    at, shown = at[order], shown[order]
    samples = at / fps
    points = np.stack([per_key_point_matrices(scene, clip, float(t), legacy_loop=legacy_loop)
                       for t in samples])
    return FrameBake(**header, times=samples, frames=shown, point_matrices=points, blend=True)
