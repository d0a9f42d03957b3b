"""Clip timing (spec 5.2, 5.5, 7, 13 #39) and which joints clips animate."""

from __future__ import annotations

import math

import numpy as np

from ..report import Report
from ..scene import Clip, FrameClip, Scene

#: Frame rates substituted for unusable stored ones (fps <= 0, NaN, inf).
FALLBACK_SKELETAL_FPS = 30.0
FALLBACK_FRAME_FPS = 10.0
#: First MM3D minor version that stores a per-clip loop bit.
LOOP_BIT_MINOR_VERSION = 7


def clip_fps(clip: Clip, report: Report | None = None) -> float:
    """The clip's fps, or the fallback (30 skeletal, 10 frame) when unusable."""
    fps = float(clip.fps)
    if math.isfinite(fps) and fps > 0.0:
        return fps
    fallback = FALLBACK_FRAME_FPS if isinstance(clip, FrameClip) else FALLBACK_SKELETAL_FPS
    if report is not None:
        report.warn("clip-fps-invalid",
                    f"{clip.kind} clip {clip.name!r} has fps {fps!r}; using {fallback:g}",
                    section="animations")
    return fallback


def clip_duration(clip: Clip, report: Report | None = None) -> float:
    """``T = length / fps`` seconds (the length defaults to the frame count)."""
    length = getattr(clip, "length", None)
    frames = max(int(clip.frame_count), 0) if length is None else max(float(length), 0.0)
    return frames / clip_fps(clip, report)


def _mm3d_minor_version(scene: Scene) -> int | None:
    """Minor version of an MM3D 1.x source (the versions without stored loop bits)."""
    if scene.source.format.lower() != "mm3d":
        return None
    parts = str(scene.source.version).strip().split(".")
    try:
        if len(parts) < 2 or int(parts[0]) != 1:
            return None
        return int(parts[1])
    except ValueError:
        return None


def effective_loop(scene: Scene, clip: Clip, *, legacy_loop: bool = True) -> bool:
    """Whether a clip loops: the stored bit, or True for pre-1.7 files when
    ``legacy_loop`` (the program that wrote them looped by default)."""
    if clip.loop:
        return True
    if not legacy_loop:
        return False
    minor = _mm3d_minor_version(scene)
    return minor is not None and minor < LOOP_BIT_MINOR_VERSION


def report_loop_mode(
    scene: Scene, report: Report, *, legacy_loop: bool = True, keeps_loop_bits: bool = False
) -> None:
    """Say how clips of a file without stored loop settings (before format 1.7) are
    played, once per file. ``keeps_loop_bits``: the output is an MM3D file, which keeps
    the stored bits (0) rather than the effective loop."""
    minor = _mm3d_minor_version(scene)
    if minor is None or minor >= LOOP_BIT_MINOR_VERSION:
        return
    unset = [c for _, c in scene.clips() if not c.loop]
    if not unset:
        return
    version = scene.source.version
    if keeps_loop_bits:
        report.info("legacy-loop-kept-off", f"format {version} stores no loop setting; "
                    f"the MM3D 1.7 output keeps loop off for {len(unset)} clip(s), as "
                    "the program's own re-save does (the program that wrote the source "
                    "looped them)")
    elif legacy_loop:
        report.info("legacy-loop", f"format {version} stores no loop setting: {len(unset)} "
                    "clip(s) loop, as the program that wrote the file played them "
                    "(--no-legacy-loop plays them once, as today's program does)")
    else:
        report.info("legacy-loop-off", f"format {version} stores no loop setting: "
                    f"{len(unset)} clip(s) play once, as today's program does")


def animated_joints(scene: Scene) -> np.ndarray:
    """Sorted indices of every joint any skeletal clip has a key for."""
    count = len(scene.joints)
    found: set[int] = set()
    for clip in scene.skeletal_clips:
        for j, keys in clip.keys.items():
            if 0 <= int(j) < count and (len(keys.rotation) or len(keys.translation)
                                        or len(keys.scale)):
                found.add(int(j))
    return np.array(sorted(found), dtype=np.int64)


def wrap_skeletal_frames(frames: np.ndarray, frame_count: int, loop: bool) -> np.ndarray:
    """Playback time (in frames) → time evaluated (spec 5.5).

    Looping: while t > N, t −= N (so t == N is kept); negative times wrap into [0, N).
    Non-looping: clamped to [0, N] — after the end the last pose holds.
    """
    n = float(frame_count)
    f = np.asarray(frames, dtype=np.float64)
    if not loop:
        return np.clip(f, 0.0, n)
    over = f > n
    wrapped = f - n * (np.ceil(f / n) - 1.0)
    f = np.where(over, wrapped, f)
    return np.where(f < 0.0, np.mod(f, n), f)


def snap_frames(frames: np.ndarray) -> np.ndarray:
    """Times f/fps come back from ``t·fps`` a rounding step off f; snap them so keys
    switch exactly at their frame (within 1e-9 frames, far below the bake's δ and
    far above float64 rounding for any realistic frame number)."""
    f = np.asarray(frames, dtype=np.float64)
    r = np.round(f)
    return np.where(np.abs(f - r) <= 1e-9, r, f)
