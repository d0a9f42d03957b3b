"""Decoders of MM3D2020 animations (spec mm3d2020 §5, §6, §8): the unified Animations
section of 2.1 and the 2.0 forms of the skeletal, frame and frame-point sections.

Keys keep their frame index into the clip's time table and their interpolation mode;
copy keys and copy runs are resolved here into step keys holding the value of the last
earlier real key (wrapping round when the clip wraps; the rest value when none), so the
scene only knows step and linear keys.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from ...anim.keyed import DenseTracks, evaluate_dense
from ...anim.rotations import matrix_to_euler, quat_to_matrix
from ...scene import (
    FrameClip,
    Interpolation,
    JointKeys,
    KeyTrack,
    Playback,
    Point,
    SkeletalClip,
)
from .. import layout as L
from .anims import read_animation_head
from .records import Element, Elements
from .stream import ReadContext, Span
from .table import Entry

_FPS_FRAMES = struct.Struct("<fI")
_RUN_2021 = struct.Struct("<BBBBI")
_RUN_2020 = struct.Struct("<II")
#: Bytes of dense per-frame data (vertex and point frames) allowed beyond 64 × the file.
_DENSE_BUDGET = 512 * 1024 * 1024
_CHANNELS = ("rotation", "translation", "scale")
#: (frame, vertex) pairs evaluated at once when filling frames without keys.
_FILL_BLOCK = 262_144
_STEP = int(Interpolation.STEP)


@dataclass
class RawKeys:
    """Object keys as read: object index, channel (0 rotation, 1 translation, 2 scale),
    frame index, stored mode (1 copy, 2 step, 3 linear) and value."""

    obj: np.ndarray
    channel: np.ndarray
    frame: np.ndarray
    mode: np.ndarray
    value: np.ndarray

    @classmethod
    def empty(cls) -> RawKeys:
        z = np.zeros(0, np.int64)
        return cls(z, z, z, z, np.zeros((0, 3)))

    @classmethod
    def concat(cls, parts: list[RawKeys]) -> RawKeys:
        if not parts:
            return cls.empty()
        return cls(*(np.concatenate([getattr(p, f) for p in parts])
                     for f in ("obj", "channel", "frame", "mode", "value")))

    def select(self, mask: np.ndarray) -> RawKeys:
        return RawKeys(self.obj[mask], self.channel[mask], self.frame[mask], self.mode[mask],
                       self.value[mask])


class DenseBudget:
    """Bounds the memory of dense frames a file may ask for (copy runs cost no bytes)."""

    def __init__(self, ctx: ReadContext) -> None:
        self.ctx = ctx
        self.left = _DENSE_BUDGET + 64 * len(ctx.data)

    def take(self, nbytes: int, what: str, offset: int) -> None:
        self.left -= nbytes
        if self.left < 0:
            raise self.ctx.corrupt(f"{what} would take more memory than this file can "
                                   "describe", offset)


# -- shared: timing, keys -------------------------------------------------------------


def _timing(ctx: ReadContext, span: Span, frame_count: int, name: str
            ) -> tuple[np.ndarray, float]:
    """The time table (frames) and the length, checked: ascending, finite."""
    times_at = span.pos
    times = span.array("<f4", frame_count, "frame time").astype(np.float64)
    length = float(span.f32("animation length"))
    if times.size and (not np.isfinite(times).all() or (np.diff(times) < 0).any()
                       or times[0] < 0):
        ctx.warn("frame-times-invalid", f"animation {name!r}: frame times are not finite, "
                 "ascending and non-negative; made so", times_at)
        times = np.nan_to_num(times, nan=0.0, posinf=0.0, neginf=0.0)
        times = np.maximum.accumulate(np.maximum(times, 0.0))
    last = float(times[-1]) if times.size else 0.0
    if not np.isfinite(length) or length < last:
        ctx.warn("animation-length-invalid", f"animation {name!r}: length {length!r} is "
                 f"shorter than its last frame time {last:g}; using {last:g}", times_at)
        length = last
    return times, length


def _resolve_copies(frames: np.ndarray, modes: np.ndarray, values: np.ndarray,
                    rest: np.ndarray, wrap: bool) -> tuple[np.ndarray, np.ndarray]:
    """One track sorted by frame: copy keys take the last earlier real key's value
    (wrapping to the end with ``wrap``; else the rest value) and become step keys."""
    copy = modes == L.MODE_COPY
    if not copy.any():
        return modes, values
    real = ~copy
    idx = np.arange(frames.size)
    prev_real = np.maximum.accumulate(np.where(real, idx, -1))
    last_real = int(np.flatnonzero(real)[-1]) if real.any() else -1
    source = np.where(prev_real >= 0, prev_real, last_real if wrap else -1)
    resolved = np.where((source >= 0)[:, None], values[np.clip(source, 0, None)], rest)
    values = np.where(copy[:, None], resolved, values)
    return np.where(copy, _STEP, modes), values


def build_tracks(keys: RawKeys, rest_of: dict[int, np.ndarray], wrap: bool,
                 default_rest: np.ndarray) -> dict[int, JointKeys]:
    """Per object, per channel, keys sorted by frame; the last record of a key wins.

    ``rest_of[channel]``: (objects, 3) rest value of each object's channel (or
    ``default_rest[channel]`` for all)."""
    out: dict[int, JointKeys] = {}
    if keys.obj.size == 0:
        return out
    order = np.lexsort((np.arange(keys.obj.size), keys.frame, keys.channel, keys.obj))
    o, c, f = keys.obj[order], keys.channel[order], keys.frame[order]
    last = np.ones(o.size, dtype=bool)
    last[:-1] = (o[1:] != o[:-1]) | (c[1:] != c[:-1]) | (f[1:] != f[:-1])
    order = order[last]
    o, c, f = o[last], c[last], f[last]
    modes, values = keys.mode[order], keys.value[order]
    change = np.ones(o.size + 1, dtype=bool)
    change[1:-1] = (o[1:] != o[:-1]) | (c[1:] != c[:-1])
    bounds = np.flatnonzero(change).tolist()
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        obj, ch = int(o[a]), int(c[a])
        table = rest_of.get(ch)
        rest = table[obj] if table is not None and obj < len(table) else default_rest[ch]
        m, v = _resolve_copies(f[a:b], modes[a:b], values[a:b], rest, wrap)
        track = KeyTrack(frames=f[a:b].copy(), values=v.astype(np.float64),
                         interpolation=m.astype(np.int8))
        setattr(out.setdefault(obj, JointKeys()), _CHANNELS[ch], track)
    return dict(sorted(out.items()))


def _filter_keys(ctx: ReadContext, keys: RawKeys, object_count: int, frame_count: int,
                 what: str, name: str, offset: int) -> RawKeys:
    ok = (keys.obj < object_count) & (keys.frame < frame_count)
    if not ok.all():
        ctx.warn("keyframe-out-of-range", f"animation {name!r}: {int((~ok).sum())} {what} "
                 f"keys name objects past the {object_count} or frames past the "
                 f"{frame_count}; dropped", offset)
    return keys.select(ok)


_JOINT_REST = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])


def point_rests(points: list[Point]) -> dict[int, np.ndarray]:
    rot = np.array([p.rotation for p in points], dtype=np.float64).reshape(-1, 3)
    pos = np.array([p.position for p in points], dtype=np.float64).reshape(-1, 3)
    scl = np.array([p.scale for p in points], dtype=np.float64).reshape(-1, 3)
    return {0: rot, 1: pos, 2: scl}


def sample_points(point_keys: dict[int, JointKeys], points: list[Point], times: np.ndarray,
                  length: float, wrap: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Absolute point poses at every frame time from their keys (§8, §9)."""
    rests = point_rests(points)
    frames, count = times.size, len(points)
    out = []
    for ch, name in enumerate(_CHANNELS):
        tracks = [getattr(point_keys.get(i, JointKeys()), name) for i in range(count)]
        dense = _dense(tracks, times, rests[ch])
        if ch == 0:
            q = evaluate_dense(dense, times, length, wrap, rotation=True)
            euler = matrix_to_euler(quat_to_matrix(q)) if q.size else np.zeros((frames, count, 3))
            # Keyed frames keep their stored angles exactly.
            euler = np.where((dense.modes != 0)[..., None], dense.values, euler)
            out.append(euler.reshape(frames, count, 3))
        else:
            out.append(evaluate_dense(dense, times, length, wrap).reshape(frames, count, 3))
    return out[0], out[1], out[2]


def _dense(tracks: list[KeyTrack], times: np.ndarray, rest: np.ndarray) -> DenseTracks:
    frames, n = times.size, len(tracks)
    values = np.zeros((frames, n, 3))
    modes = np.zeros((frames, n), np.int8)
    for c, tr in enumerate(tracks):
        if len(tr):
            values[tr.frames, c] = tr.values
            modes[tr.frames, c] = tr.modes()
    return DenseTracks(times, values, modes, np.asarray(rest, np.float64).reshape(n, 3))


# -- vertex frames --------------------------------------------------------------------


@dataclass
class VertexFrames:
    """Vertex runs of every frame: modes (F, V) as stored, positions (F, V, 3)."""

    modes: np.ndarray
    positions: np.ndarray


def _read_runs(ctx: ReadContext, span: Span, frame_count: int, vertex_count: int,
               name: str, budget: DenseBudget, *, v21: bool) -> VertexFrames:
    start = span.pos
    budget.take(frame_count * vertex_count * 40, f"animation {name!r}: {frame_count} "
                f"frames × {vertex_count} vertices", start)
    modes = np.zeros((frame_count, vertex_count), np.int8)
    positions = np.zeros((frame_count, vertex_count, 3), np.float32)
    for f in range(frame_count):
        v = 0
        while v < vertex_count:
            run_at = span.pos
            if v21:
                mode, zero, _, words, n = span.unpack(_RUN_2021, "vertex run")
                if zero != 0 or mode > L.MODE_LINEAR or words not in (0, 3):
                    raise ctx.corrupt(f"animation {name!r} frame {f}: vertex run descriptor "
                                      f"[{mode}, {zero}, _, {words}] is not valid", run_at)
            else:
                mode, n = span.unpack(_RUN_2020, "vertex run")
                if mode > L.MODE_LINEAR:
                    raise ctx.corrupt(f"animation {name!r} frame {f}: vertex run mode "
                                      f"{mode} is not valid", run_at)
            if n > vertex_count - v:
                raise ctx.corrupt(f"animation {name!r} frame {f}: a run of {n} vertices "
                                  f"from vertex {v} passes the {vertex_count} vertices",
                                  run_at)
            modes[f, v : v + n] = mode
            if mode >= L.MODE_STEP:
                positions[f, v : v + n] = span.array("<f4", 3 * n, "vertex coordinate"
                                                     ).reshape(n, 3)
            v += n
    return VertexFrames(modes, positions)


def resolve_vertex_frames(frames: VertexFrames, base: np.ndarray, times: np.ndarray,
                          length: float, wrap: bool) -> tuple[np.ndarray, np.ndarray]:
    """Dense (F, V, 3) float32 positions at every frame time and (F, V) int8 key modes
    (0 none, step, linear): copy runs resolved, frames without a key filled by §8."""
    modes = frames.modes.astype(np.int8)
    values = frames.positions.astype(np.float64)
    count, verts = modes.shape
    copy = modes == L.MODE_COPY
    if copy.any():
        real = modes >= L.MODE_STEP
        idx = np.arange(count)[:, None]
        prev_real = np.maximum.accumulate(np.where(real, idx, -1), axis=0)
        last_real = prev_real[-1] if count else np.zeros(verts, np.int64)
        source = np.where(prev_real >= 0, prev_real,
                          np.broadcast_to(last_real if wrap else -1, prev_real.shape))
        cols = np.arange(verts)[None, :]
        got = values[np.clip(source, 0, None), cols]
        resolved = np.where((source >= 0)[..., None], got, base[None])
        values = np.where(copy[..., None], resolved, values)
        modes = np.where(copy, np.int8(_STEP), modes)
    base = np.asarray(base, np.float64).reshape(verts, 3)
    positions = values.astype(np.float32)
    # Only vertices with a frame that holds no key need filling; columns are
    # independent, so they are filled in blocks that bound the temporaries.
    gaps = np.flatnonzero((modes == 0).any(axis=0))
    block = max(1, _FILL_BLOCK // max(count, 1))
    for lo in range(0, gaps.size, block):
        part = gaps[lo : lo + block]
        dense = DenseTracks(times, values[:, part], modes[:, part], base[part])
        filled = evaluate_dense(dense, times, length, wrap)
        positions[:, part] = np.where((modes[:, part] != 0)[..., None], values[:, part],
                                      filled)
    return positions, modes


# -- 2.1: the unified Animations section ----------------------------------------------


def _read_keys_2021(ctx: ReadContext, span: Span, name: str) -> RawKeys:
    count_at = span.pos
    count = span.u32("keyframe count")
    size = L.KEY_2021_DTYPE.itemsize
    if count > span.remaining // size:
        raise ctx.truncated(f"animation {name!r} claims {count} keyframes, more than its "
                            f"{span.remaining} remaining bytes hold", count_at)
    recs = span.array(L.KEY_2021_DTYPE, count, "keyframe")
    bad = (recs["zero"] != 0) | (recs["mode"] > L.MODE_LINEAR) | (recs["words"] != 4)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ctx.corrupt(f"animation {name!r}: keyframe {i} descriptor "
                          f"[{recs['mode'][i]}, {recs['zero'][i]}, {recs['kind'][i]}, "
                          f"{recs['words'][i]}] is not valid", count_at + 4 + size * i)
    kind = recs["kind"].astype(np.int64)
    channel = np.select([kind == L.KIND_2021_ROTATE, kind == L.KIND_2021_TRANSLATE,
                         kind == L.KIND_2021_SCALE], [0, 1, 2], -1)
    keep = (recs["mode"] != L.MODE_NONE) & (channel >= 0)
    if (channel < 0).any():
        ctx.warn("keyframe-kind-unknown", f"animation {name!r}: "
                 f"{int((channel < 0).sum())} keyframes of unknown kind; dropped", count_at)
    return RawKeys(recs["object"].astype(np.int64)[keep], channel[keep],
                   recs["frame"].astype(np.int64)[keep], recs["mode"].astype(np.int64)[keep],
                   recs["value"].astype(np.float64)[keep])


def read_animations_2021(ctx: ReadContext, entry: Entry, base: np.ndarray, joint_count: int,
                         points: list[Point]) -> tuple[list[SkeletalClip], list[FrameClip]]:
    """Skeletal (type 1), frame (2) and complex (3: frames then skinning) clips."""
    skeletal: list[SkeletalClip] = []
    frame_clips: list[FrameClip] = []
    budget = DenseBudget(ctx)
    vertex_count = int(base.shape[0])
    for el in Elements(ctx, entry):
        span = el.span
        flags, name, fps, frame_count = read_animation_head(ctx, span)
        times, length = _timing(ctx, span, frame_count, name)
        mask = span.u32("animation content mask")
        kind = flags & L.ANIM_TYPE_MASK
        wrap = bool(flags & L.ANIM_WRAP_BIT)
        frames = None
        if mask & L.ANIM_HAS_VERTICES:
            frames = _read_runs(ctx, span, frame_count, vertex_count, name, budget, v21=True)
        joint_keys = point_keys = RawKeys.empty()
        if mask & L.ANIM_HAS_JOINTS:
            joint_keys = _read_keys_2021(ctx, span, name)
        if mask & L.ANIM_HAS_POINTS:
            point_keys = _read_keys_2021(ctx, span, name)
        el.done()
        if kind not in (L.ANIM_TYPE_SKELETAL, L.ANIM_TYPE_FRAME, L.ANIM_TYPE_COMPLEX):
            ctx.warn("animation-type-unknown", f"animation {name!r} has type {kind}; "
                     "skipped", el.start)
            continue
        if kind == L.ANIM_TYPE_SKELETAL and (frames is not None or point_keys.obj.size):
            ctx.warn("animation-content-ignored", f"skeletal animation {name!r} stores "
                     "vertex frames or point keys; ignored, as the program does", el.start)
        if kind == L.ANIM_TYPE_FRAME and joint_keys.obj.size:
            ctx.warn("animation-content-ignored", f"frame animation {name!r} stores joint "
                     "keys; ignored, as the program does", el.start)
        morph = None
        if kind != L.ANIM_TYPE_SKELETAL:
            pk = _filter_keys(ctx, point_keys, len(points), frame_count, "point", name,
                              el.start)
            morph = _frame_clip(name, fps, frame_count, wrap, times, length, frames, base,
                                build_tracks(pk, point_rests(points), wrap, _JOINT_REST),
                                points, budget, ctx, el)
        if kind == L.ANIM_TYPE_FRAME:
            assert morph is not None
            frame_clips.append(morph)
            continue
        jk = _filter_keys(ctx, joint_keys, joint_count, frame_count, "joint", name, el.start)
        clip = SkeletalClip(name=name, fps=float(fps), frame_count=int(frame_count), loop=wrap,
                            keys=build_tracks(jk, {}, wrap, _JOINT_REST), frame_times=times,
                            length=length, playback=Playback.PER_KEY, morph=morph)
        skeletal.append(clip)
    return skeletal, frame_clips


def _frame_clip(name: str, fps: float, frame_count: int, wrap: bool, times: np.ndarray,
                length: float, frames: VertexFrames | None, base: np.ndarray,
                point_keys: dict[int, JointKeys], points: list[Point], budget: DenseBudget,
                ctx: ReadContext, el: Element) -> FrameClip:
    vertex_count = int(base.shape[0])
    if frames is None:
        budget.take(frame_count * vertex_count * 40, f"animation {name!r}: {frame_count} "
                    f"frames × {vertex_count} vertices", el.start)
        positions = np.broadcast_to(base.astype(np.float32),
                                    (frame_count, vertex_count, 3)).copy()
        modes = np.zeros((frame_count, vertex_count), np.int8)
    else:
        positions, modes = resolve_vertex_frames(frames, base, times, length, wrap)
    budget.take(80 * frame_count * len(points), f"animation {name!r}: {frame_count} frames "
                f"× {len(points)} point poses", el.start)
    rot, pos, scl = sample_points(point_keys, points, times, length, wrap)
    return FrameClip(name=name, fps=float(fps), frame_count=int(frame_count), loop=wrap,
                     positions=positions, point_rotations=rot, point_positions=pos,
                     point_scales=scl, frame_times=times, length=length,
                     playback=Playback.PER_KEY, key_modes=modes, point_keys=point_keys)


# -- 2.0: the legacy sections with their extensions ----------------------------------


def _read_keys_2020(ctx: ReadContext, span: Span, frame_count: int, object_type: int,
                    name: str) -> RawKeys:
    """Per frame: u32 count and 17-byte keys (index, type, mode packed in one word)."""
    parts = []
    size = L.KEYFRAME_DTYPE.itemsize
    for f in range(frame_count):
        count_at = span.pos
        k = span.u32("keyframe count")
        if k > span.remaining // size:
            raise ctx.truncated(f"animation {name!r} frame {f} claims {k} keyframes, more "
                                f"than the {span.remaining} remaining bytes hold", count_at)
        if not k:
            continue
        recs = span.array(L.KEYFRAME_DTYPE, k, "keyframe")
        packed = recs["joint"].astype(np.int64)
        kind = recs["kind"].astype(np.int64)
        mode = (packed >> 24) & 0xFF
        otype = (packed >> 16) & 0xFF
        channel = np.where(kind == 0, 0, np.where(kind % 2 == 1, 1, 2))
        keep = (mode >= L.MODE_COPY) & (mode <= L.MODE_LINEAR) & (otype == object_type)
        parts.append(RawKeys((packed & 0xFFFF)[keep], channel[keep],
                             np.full(int(keep.sum()), f, np.int64), mode[keep],
                             recs["value"].astype(np.float64)[keep]))
    return RawKeys.concat(parts)


class _SequentialElements:
    """2.0 skeletal and frame-point elements declare 4 bytes per frame too few: walk
    them by where each one's content ends, not by the declared sizes."""

    def __init__(self, ctx: ReadContext, entry: Entry) -> None:
        self.walker = Elements(ctx, entry)
        self.ctx = ctx

    def __iter__(self):  # type: ignore[no-untyped-def]
        for index in range(self.walker.count):
            yield self.walker.next_element(index)

    def done(self, el: Element, frame_count: int) -> None:
        consumed = el.span.pos - el.start
        if el.declared in (consumed, consumed - 4 * frame_count):
            return
        if el.declared > consumed:
            el.done()  # future extension bytes: skipped with a warning
            return
        self.ctx.warn("element-size-smaller", f"element {el.index} declares {el.declared} "
                      f"bytes but holds {consumed}; read sequentially", el.size_at)


def _check_prototype(ctx: ReadContext, flags: int, name: str, offset: int) -> None:
    if flags & 0x1000:
        raise ctx.corrupt(f"animation {name!r} has flag 0x1000: a development version of "
                          "MM3D2020 2.0 that no released program reads", offset)


def read_skeletal_2020(ctx: ReadContext, entry: Entry, joint_count: int
                       ) -> list[SkeletalClip]:
    clips = []
    walk = _SequentialElements(ctx, entry)
    for el in walk:
        span = el.span
        flags = span.u16("animation flags")
        name = span.asciiz("animation name")
        _check_prototype(ctx, flags, name, el.start)
        fps, frame_count = span.unpack(_FPS_FRAMES, "fps and frame count")
        count_at = span.pos - 4
        if frame_count > span.remaining // 8:
            raise ctx.truncated(f"animation {name!r} claims {frame_count} frames, more "
                                f"than its {span.remaining} remaining bytes hold", count_at)
        times, length = _timing(ctx, span, frame_count, name)
        keys = _read_keys_2020(ctx, span, frame_count, L.OBJECT_JOINT, name)
        walk.done(el, frame_count)
        wrap = bool(flags & L.ANIM_LOOP_BIT)
        keys = _filter_keys(ctx, keys, joint_count, frame_count, "joint", name, el.start)
        clips.append(SkeletalClip(name=name, fps=float(fps), frame_count=int(frame_count),
                                  loop=wrap, keys=build_tracks(keys, {}, wrap, _JOINT_REST),
                                  frame_times=times, length=length,
                                  playback=Playback.PER_KEY))
    return clips


def read_frame_clips_2020(ctx: ReadContext, entry: Entry, base: np.ndarray,
                          points: list[Point]) -> list[FrameClip]:
    clips = []
    budget = DenseBudget(ctx)
    walk = _SequentialElements(ctx, entry)
    vertex_count = int(base.shape[0])
    for el in walk:
        span = el.span
        flags = span.u16("animation flags")
        name = span.asciiz("animation name")
        _check_prototype(ctx, flags, name, el.start)
        fps, frame_count = span.unpack(_FPS_FRAMES, "fps and frame count")
        count_at = span.pos - 4
        if frame_count > span.remaining // 4:
            raise ctx.truncated(f"animation {name!r} claims {frame_count} frames, more "
                                f"than its {span.remaining} remaining bytes hold", count_at)
        times, length = _timing(ctx, span, frame_count, name)
        frames = _read_runs(ctx, span, frame_count, vertex_count, name, budget, v21=False)
        walk.done(el, 0)
        wrap = bool(flags & L.ANIM_LOOP_BIT)
        clips.append(_frame_clip(name, fps, frame_count, wrap, times, length, frames, base,
                                 {}, points, budget, ctx, el))
    return clips


def read_frame_points_2020(ctx: ReadContext, entry: Entry, clips: list[FrameClip],
                           points: list[Point]) -> None:
    """Point keys of 2.0 frame clips (absolute), sampled into the clips' frames."""
    walk = _SequentialElements(ctx, entry)
    for el in walk:
        span = el.span
        span.u16("flags")
        anim = span.u32("frame animation index")
        frame_count = span.u32("frame count")
        count_at = span.pos - 4
        if frame_count > span.remaining // 4:
            raise ctx.truncated(f"entry {el.index} claims {frame_count} frames, more than "
                                f"the {span.remaining} remaining bytes hold", count_at)
        keys = _read_keys_2020(ctx, span, frame_count, L.OBJECT_POINT_2020, f"#{anim}")
        walk.done(el, frame_count)
        if anim >= len(clips):
            ctx.warn("frame-points-animation-missing", f"entry {el.index} is for frame "
                     f"animation {anim} but there are {len(clips)}; ignored", el.start)
            continue
        clip = clips[anim]
        keys = _filter_keys(ctx, keys, len(points), clip.frame_count, "point", clip.name,
                            el.start)
        clip.point_keys = build_tracks(keys, point_rests(points), clip.loop, _JOINT_REST)
        times = np.asarray(clip.frame_times, np.float64)
        length = float(clip.length if clip.length is not None else clip.frame_count)
        clip.point_rotations, clip.point_positions, clip.point_scales = sample_points(
            clip.point_keys, points, times, length, clip.loop)


__all__ = [
    "read_animations_2021",
    "read_frame_clips_2020",
    "read_frame_points_2020",
    "read_skeletal_2020",
]
