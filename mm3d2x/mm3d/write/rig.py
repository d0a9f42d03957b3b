"""Writer sections of the rig and the animations: joints, joint vertices, points,
weighted influences, skeletal and frame animations, frame-animation points, and the
preserved unknown sections (spec §2.13–2.19, §11.1)."""

from __future__ import annotations

import struct

import numpy as np

from ...scene import MAX_INFLUENCES, Influences, Scene
from .. import layout as L
from .base import (
    Ctx,
    Section,
    asciiz,
    byte_view,
    f32,
    fixed_names,
    flags,
    indices,
    type_a,
    type_b,
)
from .weights import storable_weights

_ANIM_TAIL = struct.Struct("<fI")
_FRAME_POINTS_HEAD = struct.Struct("<HII")
_KIND_ROTATION, _KIND_TRANSLATION = 0, 1
_I32 = (-(2**31), 2**31 - 1)


def influence_table(ctx: Ctx, infl: Influences, count: int, what: str, joint_count: int,
                    *, skinned: bool) -> Influences:
    """The influences of ``count`` objects (an empty table means none), validated, with
    the weights whose percent bytes keep each object's ratios (``skinned``: vertices,
    whose weights ≤ 1e-5 do not count)."""
    sec = "weighted influences"
    if len(infl) == 0:
        return Influences.empty(count)
    shape = (count, MAX_INFLUENCES)
    if infl.joints.shape != shape or infl.weights.shape != shape or infl.kinds.shape != shape:
        raise ctx.fail(sec, f"{what} influences must be ({count}, {MAX_INFLUENCES}) arrays")
    joints = indices(ctx, infl.joints, joint_count, f"{what} influence joint", sec,
                     allow_none=True)
    used = joints >= 0
    kinds = np.asarray(infl.kinds, dtype=np.int64)
    if ((kinds < 0) | (kinds > 2))[used].any():
        raise ctx.fail(sec, f"{what} influence kind must be 0 (custom), 1 (automatic) or "
                            "2 (remainder)")
    # A joint listed twice for one object (empty slots made distinct negatives).
    ordered = np.sort(np.where(used, joints, -1 - np.arange(MAX_INFLUENCES)), axis=1)
    twice = (ordered[:, 1:] == ordered[:, :-1]).any(axis=1)
    if twice.any():
        row = int(np.flatnonzero(twice)[0])
        raise ctx.fail(sec, f"{what} {row} lists a joint twice: {joints[row].tolist()}")
    weights = storable_weights(joints, kinds, infl.weights, skinned=skinned)
    return Influences(joints=joints, kinds=kinds, weights=weights)


def primary_influence(infl: Influences) -> np.ndarray:
    """(N,) joint of the highest weight per object (ties → higher joint), -1 for none —
    the program's rule (its search starts from weight −1, joint −1)."""
    joints, weights = infl.joints, infl.weights
    valid = (joints >= 0) & (weights >= -1.0)
    w = np.where(valid, weights, -np.inf)
    best_w = w.max(axis=1, initial=-np.inf)
    best = np.where(valid & (w == best_w[:, None]), joints, -1).max(axis=1, initial=-1)
    return best.astype(np.int64)


def weight_bytes(ctx: Ctx, weights: np.ndarray, what: str) -> np.ndarray:
    """Percent bytes ``round(w·100)``, halves away from zero (C ``lround``)."""
    scaled = np.asarray(weights, dtype=np.float64) * 100.0
    rounded = np.sign(scaled) * np.floor(np.abs(scaled) + 0.5)
    if (~np.isfinite(rounded)).any() or (rounded < -128).any() or (rounded > 127).any():
        raise ctx.fail("weighted influences", f"{what} influence weight outside -1.28..1.27 "
                                              "cannot be stored in a signed percent byte")
    return rounded.astype(np.int8)


def joints(ctx: Ctx, scene: Scene) -> list[Section]:
    j = len(scene.joints)
    if j == 0:
        return []
    sec = "joints"
    rec = np.zeros(j, L.JOINT_DTYPE)
    rec["flags"] = flags(ctx, scene.editor.joint_flags, j, "joint", sec)
    rec["name"] = fixed_names(ctx, [x.name for x in scene.joints], "joint", sec)
    rec["parent"] = indices(ctx, np.array([x.parent for x in scene.joints], np.int64), j,
                            "joint parent", sec, allow_none=True)
    rec["rotation"] = f32(ctx, np.array([np.ravel(x.rotation) for x in scene.joints]),
                          "joint rotation", sec)
    rec["translation"] = f32(ctx, np.array([np.ravel(x.translation) for x in scene.joints]),
                             "joint translation", sec)
    return [type_b(L.JOINTS, rec)]


def joint_vertices(ctx: Ctx, scene: Scene, vertex_infl: Influences) -> list[Section]:
    """Deprecated section, still written for old readers: each vertex's primary joint."""
    if not scene.joints:
        return []
    primary = primary_influence(vertex_infl)
    which = np.flatnonzero(primary >= 0)
    rec = np.zeros(which.size, L.JOINT_VERTEX_DTYPE)
    rec["vertex"] = which
    rec["joint"] = primary[which]
    return [type_b(L.JOINT_VERTICES, rec)]


def points(ctx: Ctx, scene: Scene, point_infl: Influences) -> list[Section]:
    p = len(scene.points)
    if p == 0:
        return []
    sec = "points"
    rec = np.zeros(p, L.POINT_DTYPE)
    rec["flags"] = flags(ctx, scene.editor.point_flags, p, "point", sec)
    rec["name"] = fixed_names(ctx, [x.name for x in scene.points], "point", sec)
    types = np.asarray(scene.editor.point_types)
    if types.size:
        if types.shape != (p,):
            raise ctx.fail(sec, f"{types.shape[0]} point types for {p} points")
        if (types < _I32[0]).any() or (types > _I32[1]).any():
            raise ctx.fail(sec, "point type does not fit in 32 bits")
        rec["type"] = types
    rec["joint"] = primary_influence(point_infl)
    rec["rotation"] = f32(ctx, np.array([np.ravel(x.rotation) for x in scene.points]),
                          "point rotation", sec)
    rec["position"] = f32(ctx, np.array([np.ravel(x.position) for x in scene.points]),
                          "point position", sec)
    return [type_b(L.POINTS, rec)]


def weighted_influences(ctx: Ctx, scene: Scene, vertex_infl: Influences,
                        point_infl: Influences) -> list[Section]:
    """Every vertex's list in stored order, then every point's (count may be 0)."""
    if not scene.joints:
        if (vertex_infl.joints >= 0).any() or (point_infl.joints >= 0).any():
            raise ctx.fail("weighted influences", "influences name joints but the scene "
                                                  "has none")
        return []
    parts = []
    for obj, infl, what in ((L.OBJECT_VERTEX, vertex_infl, "vertex"),
                            (L.OBJECT_POINT, point_infl, "point")):
        rows, slots = np.nonzero(infl.joints >= 0)  # row-major: object order, slot order
        rec = np.zeros(rows.size, L.INFLUENCE_DTYPE)
        rec["object"] = obj
        rec["index"] = rows
        rec["joint"] = infl.joints[rows, slots]
        rec["kind"] = infl.kinds[rows, slots]
        rec["weight"] = weight_bytes(ctx, infl.weights[rows, slots], what)
        parts.append(rec)
    return [type_b(L.WEIGHTED_INFLUENCES, np.concatenate(parts))]


def _clip_head(ctx: Ctx, clip, what: str, sec: str) -> tuple[int, bytes, bytes]:
    frames = int(clip.frame_count)
    if not 0 <= frames <= 0xFFFFFFFF:
        raise ctx.fail(sec, f"{what} frame count {frames} does not fit in 32 bits")
    head = struct.pack("<H", L.ANIM_LOOP_BIT if clip.loop else 0) + asciiz(
        ctx, clip.name, f"{what} name", sec)
    fps = f32(ctx, np.array([clip.fps]), f"{what} fps", sec)[0]
    return frames, head, _ANIM_TAIL.pack(float(fps), frames)


def _clip_keys(ctx: Ctx, scene: Scene, clip, what: str, sec: str
               ) -> tuple[np.ndarray, np.ndarray]:
    """All keys of a clip as records sorted by frame, joint, translation first, and
    their frames."""
    rows = []
    for joint, keys in sorted(clip.keys.items()):
        if not 0 <= int(joint) < len(scene.joints):
            raise ctx.fail(sec, f"{what} has keys for joint {joint}; there are "
                                f"{len(scene.joints)}")
        for kind, track in ((_KIND_TRANSLATION, keys.translation),
                            (_KIND_ROTATION, keys.rotation)):
            frames = indices(ctx, np.asarray(track.frames).ravel(), clip.frame_count,
                             f"{what} joint {joint} key frame", sec)
            values = np.asarray(track.values, dtype=np.float64).reshape(-1, 3)
            if values.shape[0] != frames.size:
                raise ctx.fail(sec, f"{what} joint {joint}: {frames.size} key frames but "
                                    f"{values.shape[0]} values")
            if np.unique(frames).size != frames.size:
                raise ctx.fail(sec, f"{what} joint {joint} has two keys of one kind in a frame")
            rec = np.zeros(frames.size, L.KEYFRAME_DTYPE)
            rec["joint"] = joint
            rec["kind"] = kind
            rec["value"] = f32(ctx, values, f"{what} key", sec)
            rows.append((frames, np.full(frames.size, joint), np.full(frames.size, kind), rec))
    if not rows:
        return np.zeros(0, L.KEYFRAME_DTYPE), np.zeros(0, np.int64)
    frames = np.concatenate([r[0] for r in rows])
    joint_of = np.concatenate([r[1] for r in rows])
    # Kind 1 (translation) before 0 (rotation) within a joint.
    kind_rank = 1 - np.concatenate([r[2] for r in rows])
    recs = np.concatenate([r[3] for r in rows])
    order = np.lexsort((kind_rank, joint_of, frames))
    return recs[order], frames[order]


def skeletal_animations(ctx: Ctx, scene: Scene) -> list[Section]:
    if not scene.skeletal_clips:
        return []
    sec = "skeletal animations"
    elements = []
    for i, clip in enumerate(scene.skeletal_clips):
        what = f"skeletal animation {i} ({clip.name!r})"
        n, head, tail = _clip_head(ctx, clip, what, sec)
        recs, frames = _clip_keys(ctx, scene, clip, what, sec)
        # Per frame: u32 key count, then its 17-byte keys; laid out without a loop.
        body = np.zeros(4 * n + recs.itemsize * recs.size, np.uint8)
        counts = np.bincount(frames, minlength=n).astype(np.int64)
        before = np.cumsum(counts) - counts
        count_at = 4 * np.arange(n, dtype=np.int64) + recs.itemsize * before
        body[(count_at[:, None] + np.arange(4)).ravel()] = counts.astype("<u4").view(np.uint8)
        key_at = 4 * (frames + 1) + recs.itemsize * np.arange(recs.size)
        body[(key_at[:, None] + np.arange(recs.itemsize)).ravel()] = np.frombuffer(
            recs.tobytes(), np.uint8)
        elements.append(head + tail + body.tobytes())
    return [type_a(L.SKELETAL_ANIMS, elements)]


def _fit_frames(ctx: Ctx, data: np.ndarray, frames: int, count: int, pad: np.ndarray,
                what: str, sec: str) -> np.ndarray:
    """(frames, count, 3) data: extra objects dropped, missing ones set to ``pad``."""
    arr = np.asarray(data)
    if arr.ndim != 3 or arr.shape[2] != 3 or (arr.shape[0] != frames and arr.size):
        raise ctx.fail(sec, f"{what} data has shape {arr.shape}, not ({frames}, N, 3)")
    have = arr.shape[1] if arr.size else 0
    if have == count:
        return arr
    if have:
        ctx.warn("frame-data-resized", f"{what} has data for {have} objects, the "
                 f"model has {count}; written for {count}", sec)
    out = np.broadcast_to(pad, (frames, count, 3)).copy()
    keep = min(have, count)
    if keep:
        out[:, :keep] = arr[:, :keep]
    return out


def frame_animations(ctx: Ctx, scene: Scene) -> list[Section]:
    """Absolute positions of exactly the current vertices in every frame."""
    if not scene.frame_clips:
        return []
    sec = "frame animations"
    v = scene.vertex_count
    elements = []
    for i, clip in enumerate(scene.frame_clips):
        what = f"frame animation {i} ({clip.name!r})"
        n, head, tail = _clip_head(ctx, clip, what, sec)
        pos = _fit_frames(ctx, clip.positions, n, v, np.zeros(3, np.float32), what, sec)
        data = pos if pos.dtype == np.float32 else f32(ctx, pos, what, sec)
        # Large vertex data goes out as a view: joined once, with the whole file.
        elements.append((head + tail, byte_view(data, "<f4")))
    return [type_a(L.FRAME_ANIMS, elements)]


def frame_animation_points(ctx: Ctx, scene: Scene) -> list[Section]:
    """Point poses per frame; points without data keep their rest pose."""
    if not scene.frame_clips or not scene.points:
        return []
    sec = "frame animation points"
    p = len(scene.points)
    rest_rot = np.array([np.ravel(x.rotation) for x in scene.points], np.float64)
    rest_pos = np.array([np.ravel(x.position) for x in scene.points], np.float64)
    elements = []
    for i, clip in enumerate(scene.frame_clips):
        what = f"frame animation {i} ({clip.name!r}) points"
        n = int(clip.frame_count)
        rec = np.zeros((n, p), L.FRAME_POINT_DTYPE)
        rec["rotation"] = f32(ctx, _fit_frames(ctx, clip.point_rotations, n, p, rest_rot,
                                               what, sec), what, sec)
        rec["position"] = f32(ctx, _fit_frames(ctx, clip.point_positions, n, p, rest_pos,
                                               what, sec), what, sec)
        elements.append(_FRAME_POINTS_HEAD.pack(0, i, n) + rec.tobytes())
    return [type_a(L.FRAME_ANIM_POINTS, elements)]


def unknown_sections(ctx: Ctx, scene: Scene) -> list[Section]:
    """Opaque sections kept from a source file, re-marked as copied through."""
    out = []
    for i, raw in enumerate(scene.editor.unknown_sections):
        word = int(raw.type_word)
        code = word & L.CODE_MASK
        if not 0 <= word <= 0xFFFF:
            raise ctx.fail("unknown sections", f"section {i} type 0x{word:X} exceeds 16 bits")
        if code in L.SECTION_NAMES:
            raise ctx.fail("unknown sections", f"section {i} has the known code 0x{code:04X} "
                                               "and cannot be kept opaque")
        out.append(Section(word | L.DIRTY_BIT, [bytes(raw.data)]))
    return out
