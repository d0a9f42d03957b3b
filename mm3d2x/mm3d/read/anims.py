"""Decoders of the animation sections: skeletal clips (sparse keyframes), frame clips
(absolute vertex positions) and the per-frame poses of points in frame clips."""

from __future__ import annotations

import struct
from array import array

import numpy as np

from ...scene import FrameClip, JointKeys, KeyTrack, Point, SkeletalClip
from .. import layout as L
from .records import Elements
from .stream import U32, ReadContext, Span
from .table import Entry

_FPS_FRAMES = struct.Struct("<fI")
#: Memory bound (bytes) for per-frame point poses, beyond those proportional to the file.
_POINT_POSE_BUDGET = 256 * 1024 * 1024


def read_animation_head(ctx: ReadContext, span: Span) -> tuple[int, str, float, int]:
    """Flags, name, fps and frame count that open an animation record; a frame count
    the record's remaining bytes cannot hold (4 bytes a frame at least) is a truncation."""
    flags = span.u16("animation flags")
    name = span.asciiz("animation name")
    fps, frame_count = span.unpack(_FPS_FRAMES, "fps and frame count")
    if frame_count > span.remaining // 4:
        raise ctx.truncated(f"animation {name!r} claims {frame_count} frames, more "
                            f"than its {span.remaining} remaining bytes can hold", span.pos - 4)
    return flags, name, fps, frame_count


def read_skeletal(ctx: ReadContext, entry: Entry, joint_count: int) -> list[SkeletalClip]:
    """Skeletal clips: keys per joint, sorted by frame; the last of repeated keys wins."""
    clips = []
    for el in Elements(ctx, entry):
        span = el.span
        flags, name, fps, frame_count = read_animation_head(ctx, span)
        frame_keys, chunks = _keyframe_blocks(ctx, span, frame_count)
        el.done()
        clip = SkeletalClip(name=name, fps=float(fps), frame_count=frame_count,
                            loop=bool(flags & L.ANIM_LOOP_BIT))
        clip.keys = _joint_keys(ctx, frame_keys, chunks, joint_count, name, el.start)
        clips.append(clip)
    return clips


def _keyframe_blocks(ctx: ReadContext, span: Span, frame_count: int
                     ) -> tuple[array, list[bytes | memoryview]]:
    """Keyframe count of every frame (compact: frames may be many and empty) and the
    bytes of the non-empty frames' records, bounds checked."""
    data = ctx.data
    size = L.KEYFRAME_DTYPE.itemsize
    counts = array("I")
    chunks: list[bytes | memoryview] = []
    pos, end = span.pos, span.end
    for _ in range(frame_count):
        if pos + 4 > end:
            span.pos = pos
            span.need(4, "keyframe count")
        k = U32.unpack_from(data, pos)[0]
        pos += 4
        counts.append(k)
        if k:
            if k * size > end - pos:
                span.pos = pos
                span.need(k * size, f"{k} × keyframe")
            chunks.append(data[pos : pos + k * size])
            pos += k * size
    span.pos = pos
    return counts, chunks


def _joint_keys(ctx: ReadContext, counts: array, chunks: list[bytes | memoryview], joint_count: int,
                name: str, offset: int) -> dict[int, JointKeys]:
    recs = np.frombuffer(b"".join(chunks), dtype=L.KEYFRAME_DTYPE)
    if recs.size == 0:
        return {}
    per_frame = np.frombuffer(counts, dtype=np.uint32)
    frames = np.repeat(np.arange(per_frame.size, dtype=np.int64), per_frame)
    joint = recs["joint"].astype(np.int64)
    translation = (recs["kind"] != 0).astype(np.int64)  # 0 rotation, anything else moves
    values = recs["value"].astype(np.float64)
    valid = joint < joint_count
    if not valid.all():
        ctx.warn("keyframe-joint-out-of-range", f"animation {name!r}: {int((~valid).sum())} "
                 f"keyframes name joints past the {joint_count} joints; dropped", offset)
    idx = np.flatnonzero(valid)
    # Sort by (joint, kind, frame, record order); the last record of each key wins.
    order = idx[np.lexsort((idx, frames[idx], translation[idx], joint[idx]))]
    j, t, f = joint[order], translation[order], frames[order]
    last = np.ones(j.size, dtype=bool)
    last[:-1] = (j[1:] != j[:-1]) | (t[1:] != t[:-1]) | (f[1:] != f[:-1])
    order, j, t, f = order[last], j[last], t[last], f[last]
    change = np.ones(j.size + 1, dtype=bool)
    change[1:-1] = (j[1:] != j[:-1]) | (t[1:] != t[:-1])
    bounds = np.flatnonzero(change)
    starts = bounds[:-1]
    track_values = values[order]
    # Tracks come sorted by joint, rotation before translation.
    tracks: dict[int, list[KeyTrack | None]] = {}
    for a, b, joint, moves in zip(starts.tolist(), bounds[1:].tolist(), j[starts].tolist(),
                                  t[starts].tolist(), strict=True):
        tracks.setdefault(joint, [None, None])[moves] = KeyTrack(frames=f[a:b],
                                                                 values=track_values[a:b])
    return {joint: JointKeys(rotation=KeyTrack() if rotation is None else rotation,
                             translation=KeyTrack() if translation is None else translation)
            for joint, (rotation, translation) in sorted(tracks.items())}


def read_frame_clips(ctx: ReadContext, entry: Entry, vertex_count: int,
                     points: list[Point]) -> list[FrameClip]:
    """Frame clips: (F, V, 3) float32 positions; point poses start at the base pose."""
    clips = []
    budget = _POINT_POSE_BUDGET + 64 * len(ctx.data)
    old_writer = False
    for el in Elements(ctx, entry):
        span = el.span
        flags = span.u16("animation flags")
        name = span.asciiz("animation name")
        fps, frames = span.unpack(_FPS_FRAMES, "fps and frame count")
        count_at = span.pos - 4
        if vertex_count == 0:
            if frames > el.declared:
                raise ctx.corrupt(f"animation {name!r} claims {frames} frames in a "
                                  f"{el.declared}-byte element", count_at)
            if frames:
                ctx.warn("frame-animation-no-vertices", f"animation {name!r} has {frames} "
                         "frames but the model has no vertices; no positions", count_at)
        elif frames > span.remaining // (12 * vertex_count):
            raise ctx.truncated(f"animation {name!r} claims {frames} frames of "
                                f"{vertex_count} vertices, more than the "
                                f"{span.remaining} remaining bytes", count_at)
        flat = span.array("<f4", frames * vertex_count * 3, "vertex coordinate")
        # Writers up to 1.3.6 declared 4 bytes per frame too many: keep reading in sequence.
        if frames and el.declared == span.pos - el.start + 4 * frames and not old_writer:
            old_writer = True
            ctx.info("frame-size-old-writer", "element sizes exceed the data by 4 bytes per "
                     "frame (writers up to 1.3.6); read sequentially", el.size_at)
        el.done(tolerated_excess=4 * frames if frames else None)
        budget -= 48 * frames * len(points)
        if budget < 0:
            raise ctx.corrupt(f"animation {name!r}: {frames} frames × {len(points)} point "
                              "poses exceed what this file can describe", count_at)
        clip = FrameClip(name=name, fps=float(fps), frame_count=frames,
                         loop=bool(flags & L.ANIM_LOOP_BIT),
                         positions=flat.astype(np.float32).reshape(frames, vertex_count, 3))
        base_rot = np.array([p.rotation for p in points], dtype=np.float64).reshape(-1, 3)
        base_pos = np.array([p.position for p in points], dtype=np.float64).reshape(-1, 3)
        clip.point_rotations = np.broadcast_to(base_rot, (frames, len(points), 3)).copy()
        clip.point_positions = np.broadcast_to(base_pos, (frames, len(points), 3)).copy()
        clips.append(clip)
    return clips


def read_frame_points(ctx: ReadContext, entry: Entry, clips: list[FrameClip],
                      point_count: int) -> None:
    """Fill the clips' per-frame point poses; frames a record lacks keep the base pose."""
    for el in Elements(ctx, entry):
        span = el.span
        span.u16("flags")
        anim = span.u32("frame animation index")
        frames = span.u32("frame count")
        count_at = span.pos - 4
        if point_count and frames > span.remaining // (24 * point_count):
            raise ctx.truncated(f"entry {el.index} claims {frames} frames of {point_count} "
                                f"points, more than the {span.remaining} remaining bytes",
                                count_at)
        data = span.array(L.FRAME_POINT_DTYPE, frames * point_count, "point pose")
        el.done()
        if anim >= len(clips):
            ctx.warn("frame-points-animation-missing", f"entry {el.index} is for frame "
                     f"animation {anim} but there are {len(clips)}; ignored", el.start)
            continue
        clip = clips[anim]
        used = min(frames, clip.frame_count)
        if frames != clip.frame_count:
            ctx.warn("frame-points-frame-count", f"entry {el.index} has {frames} frames for "
                     f"animation {clip.name!r} of {clip.frame_count}; extra frames ignored, "
                     "missing ones keep the base pose", count_at)
        poses = data[: used * point_count].reshape(used, point_count)
        clip.point_rotations[:used] = poses["rotation"]
        clip.point_positions[:used] = poses["position"]
