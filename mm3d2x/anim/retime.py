"""Clips played by per-key rules turned into clips of the classic kind (keys at whole
frames, every key linear, frames shown as stored), for outputs that only hold those
(MM3D 1.7). What cannot be kept is said in the report.

- Skeletal keys all at whole frames keep their values and frames; a step key gets a
  hold key one frame before it, so every whole frame shows what the source shows.
  Keys at fractional times are resampled at every whole frame.
- Frame clips are sampled at every whole frame (what the source shows there).
- A clip with both joint keys and vertex frames becomes a skeletal and a frame clip
  of the same name; scale keys, rest scales, UV animations, corner colours and
  additive blending are dropped.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np

from ..report import Report
from ..scene import (
    FrameClip,
    Interpolation,
    JointKeys,
    KeyTrack,
    Playback,
    Scene,
    SkeletalClip,
)
from .frames import per_key_frame_positions, per_key_point_matrices
from .keyed import clip_length, frame_times_of
from .pose import per_key_deltas
from .rotations import matrix_to_euler, quat_to_matrix

_STEP = int(Interpolation.STEP)


def _whole_frames(length: float) -> int:
    return max(int(math.ceil(length - 1e-9)), 0) if math.isfinite(length) else 0


def classic_scene(scene: Scene, report: Report, *, output: str = "MM3D 1.7") -> Scene:
    """``scene`` itself when every clip is classic already; else a copy whose clips
    are (see the module's description)."""
    per_key = [c for _, c in scene.clips() if c.playback is Playback.PER_KEY]
    extra = (scene.uv_animations or scene.corner_colors is not None
             or any(m.additive for m in scene.materials)
             or any(not np.all(np.asarray(j.scale) == 1.0) for j in scene.joints)
             or any(not np.all(np.asarray(p.scale) == 1.0) for p in scene.points))
    if not per_key and not extra:
        return scene
    out = copy.copy(scene)
    _drop_unkept(out, report, output)
    if per_key:
        report.info("slerp-as-nlerp", f"{output} blends rotations by normalised lerp and "
                    "wraps looping clips across the loop point; the source's slerp and "
                    "wrap rules agree with it at its keys, not always between them")
    skeletal, frames = [], []
    for clip in scene.skeletal_clips:
        if clip.playback is not Playback.PER_KEY:
            skeletal.append(clip)
            continue
        skeletal.append(_classic_skeletal(scene, clip, report, output))
        if clip.morph is not None:
            report.warn("clip-split", f"clip {clip.name!r} plays joint keys and vertex "
                        f"frames together; {output} keeps them as a skeletal and a frame "
                        "clip of that name")
            frames.append(_classic_frames(scene, clip.morph, report, output))
    for fclip in scene.frame_clips:
        frames.append(fclip if fclip.playback is not Playback.PER_KEY
                      else _classic_frames(scene, fclip, report, output))
    out.skeletal_clips, out.frame_clips = skeletal, frames
    return out


def _drop_unkept(out: Scene, report: Report, output: str) -> None:
    if out.uv_animations:
        report.warn("uv-animation-dropped", f"{len(out.uv_animations)} UV animation(s) "
                    f"dropped: {output} has none")
        out.uv_animations = []
    if out.corner_colors is not None:
        report.warn("corner-colors-dropped", f"triangle corner colours dropped: {output} "
                    "has none")
        out.corner_colors = None
    if any(m.additive for m in out.materials):
        report.warn("additive-blend-dropped", f"additive blending of materials dropped: "
                    f"{output} has none")
        out.materials = [dataclasses.replace(m, additive=False) for m in out.materials]
    scaled = [j.name for j in out.joints if not np.all(np.asarray(j.scale) == 1.0)]
    scaled += [p.name for p in out.points if not np.all(np.asarray(p.scale) == 1.0)]
    if scaled:
        report.warn("rest-scale-dropped", f"rest scales of {len(scaled)} joint(s)/point(s) "
                    f"dropped: {output} has none")
        out.joints = [dataclasses.replace(j, scale=np.ones(3)) for j in out.joints]
        out.points = [dataclasses.replace(p, scale=np.ones(3)) for p in out.points]


def _classic_skeletal(scene: Scene, clip: SkeletalClip, report: Report, output: str
                      ) -> SkeletalClip:
    count = int(clip.frame_count)
    times = frame_times_of(clip.frame_times, count)
    length = clip_length(clip.length, count)
    total = _whole_frames(length)
    if any(len(k.scale) for k in clip.keys.values()):
        report.warn("scale-keys-dropped", f"clip {clip.name!r}: scale keys dropped: "
                    f"{output} has none")
    key_times = [times[np.asarray(t.frames, np.int64)] for k in clip.keys.values()
                 for t in (k.rotation, k.translation)]
    whole = all(np.allclose(t, np.round(t), rtol=0, atol=1e-6) for t in key_times)
    out = SkeletalClip(name=clip.name, fps=clip.fps, frame_count=total, loop=clip.loop)
    if whole and np.isclose(length, round(length)):
        steps = 0
        for joint, keys in clip.keys.items():
            rot, steps_r = _whole_track(keys.rotation, times)
            trans, steps_t = _whole_track(keys.translation, times)
            out.keys[joint] = JointKeys(rotation=rot, translation=trans)
            steps += steps_r + steps_t
        if steps:
            report.info("step-keys-held", f"clip {clip.name!r}: {steps} step key(s) written "
                        "as a hold key one frame before each (exact at whole frames)")
        return out
    report.warn("frame-times-resampled", f"clip {clip.name!r}: keys at fractional times "
                f"resampled at each of its {total} whole frames ({output} keys whole "
                "frames)")
    fps = clip.fps if math.isfinite(clip.fps) and clip.fps > 0 else 30.0
    tk, qk, _ = per_key_deltas(scene, clip, np.arange(total) / fps)
    euler = matrix_to_euler(quat_to_matrix(qk)) if total else np.zeros((0, len(scene.joints), 3))
    frames = np.arange(total, dtype=np.int64)
    for joint in clip.keys:
        if not 0 <= int(joint) < len(scene.joints):
            continue
        out.keys[joint] = JointKeys(rotation=KeyTrack(frames, euler[:, joint].copy()),
                                    translation=KeyTrack(frames, tk[:, joint].copy()))
    return out


def _whole_track(track: KeyTrack, times: np.ndarray) -> tuple[KeyTrack, int]:
    if not len(track):
        return KeyTrack(), 0
    frames = np.round(times[np.asarray(track.frames, np.int64)]).astype(np.int64)
    values = np.asarray(track.values, np.float64).reshape(-1, 3)
    modes = track.modes()
    out_f, out_v, steps = [], [], 0
    for i in range(frames.size):
        if modes[i] == _STEP and i > 0 and frames[i] - 1 > frames[i - 1]:
            out_f.append(frames[i] - 1)
            out_v.append(values[i - 1])
            steps += 1
        out_f.append(frames[i])
        out_v.append(values[i])
    return KeyTrack(np.array(out_f, np.int64), np.array(out_v).reshape(-1, 3)), steps


def _classic_frames(scene: Scene, clip: FrameClip, report: Report, output: str
                    ) -> FrameClip:
    count = int(clip.frame_count)
    times = frame_times_of(clip.frame_times, count)
    length = clip_length(clip.length, count)
    total = _whole_frames(length)
    uniform = times.size == total and np.array_equal(times, np.arange(total))
    if not uniform:
        report.warn("frame-times-resampled", f"frame clip {clip.name!r}: resampled at each "
                    f"of its {total} whole frames ({output} stores one frame per frame)")
    fps = clip.fps if math.isfinite(clip.fps) and clip.fps > 0 else 10.0
    t = np.arange(total) / fps
    if uniform:
        positions = np.asarray(clip.positions, np.float32)
    else:
        positions = per_key_frame_positions(scene, clip, t).astype(np.float32)
    rot = np.asarray(clip.point_rotations, np.float64)
    pos = np.asarray(clip.point_positions, np.float64)
    if scene.points and not uniform:
        mats = np.stack([per_key_point_matrices(scene, clip, float(x)) for x in t]) if total \
            else np.zeros((0, len(scene.points), 4, 4))
        rot = matrix_to_euler(mats[..., :3, :3]) if total else np.zeros((0, len(scene.points), 3))
        pos = mats[..., :3, 3]
        rot = np.where(np.isfinite(rot), rot, 0.0)
    if clip.point_scales is not None and not np.all(np.asarray(clip.point_scales) == 1.0):
        report.warn("scale-keys-dropped", f"frame clip {clip.name!r}: point scales dropped: "
                    f"{output} has none")
    return FrameClip(name=clip.name, fps=clip.fps, frame_count=total, loop=clip.loop,
                     positions=positions, point_rotations=rot, point_positions=pos)
