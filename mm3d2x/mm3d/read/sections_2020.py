"""Decoders of the other MM3D2020-only sections (spec mm3d2020 §4, §7): scale factors,
triangle and object colours, utilities and their UV animations."""

from __future__ import annotations

import struct

import numpy as np

from ...scene import Joint, Point, UvAnimation, UvTrack
from .. import layout as L
from .records import Elements, read_records
from .stream import ReadContext
from .table import Entry

_UV_HEAD = struct.Struct("<HHffff")
_UTILITY_UV_ANIMATION = 1
_PART_GROUPS = 4
#: UV key component kind → (channel, float count).
_UV_COMPONENTS = {2: ("rotation", 1), 4: ("scale", 2), 1: ("translation", 2)}


def apply_scale_factors(ctx: ReadContext, entry: Entry, joints: list[Joint],
                        points: list[Point]) -> None:
    """Rest scales of joints and points (entries absent: scale 1)."""
    recs = read_records(ctx, entry, L.SCALE_FACTOR_DTYPE)
    dropped = 0
    for i in range(len(recs)):
        kind, index = int(recs.array["object"][i]), int(recs.array["index"][i])
        scale = recs.array["scale"][i].astype(np.float64)
        target: list = joints if kind == L.OBJECT_JOINT else (
            points if kind == L.OBJECT_POINT_2020 else [])
        if index < len(target):
            target[index].scale = scale
        else:
            dropped += 1
    if dropped:
        ctx.warn("scale-factor-object-missing", f"{dropped} scale factors name objects "
                 "that do not exist; ignored", entry.offset)


def read_triangle_colors(ctx: ReadContext, entry: Entry, triangle_count: int) -> np.ndarray:
    """(T, 3, 4) corner colours; triangles without a record stay white."""
    out = np.ones((triangle_count, 3, 4), np.float64)
    recs = read_records(ctx, entry, L.TRIANGLE_COLOR_DTYPE).array
    tri = recs["triangle"].astype(np.int64)
    ok = tri < triangle_count
    if not ok.all():
        ctx.warn("triangle-color-missing", f"{int((~ok).sum())} colour records name "
                 "triangles that do not exist; ignored", entry.offset)
    out[tri[ok]] = recs["rgba"][ok]
    return out


def read_object_colors(ctx: ReadContext, entry: Entry) -> list[tuple[int, int, np.ndarray]]:
    recs = read_records(ctx, entry, L.OBJECT_COLOR_DTYPE).array
    return [(int(r["object"]), int(r["index"]), r["rgba"].astype(np.float64)) for r in recs]


def read_utilities(ctx: ReadContext, entry: Entry, group_count: int
                   ) -> list[tuple[str, int, np.ndarray]]:
    """(name, type, associated groups) of every utility."""
    out = []
    for el in Elements(ctx, entry):
        span = el.span
        span.u16("utility flags")
        name = span.asciiz("utility name")
        kind = span.u16("utility type")
        assoc = span.u32("utility association")
        groups: list[int] = []
        while assoc:
            part = span.u32("association part")
            if part == 0:
                break
            n = span.u16("association count")
            indices = span.array("<u2", n, "associated index").astype(np.int64)
            if part == _PART_GROUPS:
                groups.extend(int(g) for g in indices)
        el.done()
        g = np.array(sorted(set(groups)), dtype=np.int64)
        if (g >= group_count).any():
            ctx.warn("utility-group-missing", f"utility {name!r} names groups that do not "
                     "exist; ignored", el.start)
            g = g[g < group_count]
        out.append((name, kind, g))
    return out


def read_uv_animations(ctx: ReadContext, entry: Entry,
                       utilities: list[tuple[str, int, np.ndarray]]) -> list[UvAnimation]:
    out = []
    for el in Elements(ctx, entry):
        span = el.span
        flags, utility, fps, length, _, _ = span.unpack(_UV_HEAD, "UV animation fields")
        count_at = span.pos
        count = span.u32("UV key count")
        if count > span.remaining // 8:
            raise ctx.truncated(f"UV animation {el.index} claims {count} keys, more than "
                                f"its {span.remaining} remaining bytes hold", count_at)
        channels: dict[str, tuple[list[float], list[list[float]], list[int]]] = {
            "rotation": ([], [], []), "scale": ([], [], []), "translation": ([], [], [])}
        for _ in range(count):
            frame = span.f32("UV key frame")
            head_at = span.pos
            c, z1, z2, z3 = span.unpack(struct.Struct("<BBBB"), "UV key header")
            if z1 or z2 or z3:
                raise ctx.corrupt("UV key header is not [count, 0, 0, 0]", head_at)
            for _ in range(c):
                comp_at = span.pos
                mode, zero, kind, words = span.unpack(struct.Struct("<BBBB"),
                                                      "UV key component")
                known = _UV_COMPONENTS.get(kind)
                if zero or mode not in (L.MODE_STEP, L.MODE_LINEAR) or known is None \
                        or words != known[1]:
                    raise ctx.corrupt(f"UV key component [{mode}, {zero}, {kind}, {words}] "
                                      "is not valid", comp_at)
                vals = span.array("<f4", words, "UV key value").astype(np.float64)
                times, values, modes = channels[known[0]]
                times.append(float(frame))
                values.append(list(vals))
                modes.append(mode)
        el.done()
        if utility < len(utilities) and utilities[utility][1] == _UTILITY_UV_ANIMATION:
            name, _, groups = utilities[utility]
        else:
            ctx.warn("uv-animation-utility-missing", f"UV animation {el.index} names "
                     f"utility {utility}, which is not a UV animation; kept for no group",
                     el.start)
            name, groups = f"uv_animation_{el.index}", np.zeros(0, np.int64)
        anim = UvAnimation(name=name, groups=groups, fps=float(fps), length=float(length),
                           loop=bool(flags & L.ANIM_WRAP_BIT))
        for channel, (times, values, modes) in channels.items():
            width = 1 if channel == "rotation" else 2
            order = np.argsort(np.array(times), kind="stable")
            setattr(anim, channel, UvTrack(
                times=np.array(times, np.float64)[order],
                values=np.array(values, np.float64).reshape(-1, width)[order],
                interpolation=np.array(modes, np.int8)[order]))
        out.append(anim)
    return out

