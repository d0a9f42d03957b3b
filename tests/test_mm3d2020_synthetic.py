"""MM3D2020 2.0 and 2.1 files built here byte by byte (spec mm3d2020 §4–§8) for what the
fork's samples do not exercise: step and linear runs, uneven time tables, copy keys,
scale keys and rest scales, UV animations, unknown sections, 2.0 layouts, and damaged
or hostile input. Expected values are worked out by hand from the spec's rules."""

from __future__ import annotations

import math
import struct
import tracemalloc

import numpy as np
import pytest
from conftest import SHARED
from conftest import read_mm3d_bytes as read
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_mm3d_bad_input import ONE_TRI, TRI_VERTS, build, influence, outcome, type_a, type_b

from mm3d2x import anim
from mm3d2x.report import CorruptDataError, MM3DError, Report, TruncatedError
from mm3d2x.scene import Interpolation, Playback

V21 = {"magic": b"MM3D2020", "version": (2, 1)}
V20 = {"magic": b"MM3D2020", "version": (2, 0)}
NONE, COPY, STEP, LERP = 0, 1, 2, 3
TRANSLATE, ROTATE, SCALE = 1, 2, 4
BASE = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float64)


# -- builders ------------------------------------------------------------------------


def run21(mode: int, positions: list[tuple[float, float, float]] | int) -> bytes:
    n = positions if isinstance(positions, int) else len(positions)
    out = bytes([mode, 0, 0, 3 if mode >= STEP else 0]) + struct.pack("<I", n)
    if mode >= STEP:
        assert not isinstance(positions, int)
        out += b"".join(struct.pack("<3f", *p) for p in positions)
    return out


def key21(mode: int, kind: int, obj: int, frame: int, value: tuple[float, ...]) -> bytes:
    return bytes([mode, 0, kind, 4]) + struct.pack("<HH3f", obj, frame, *value)


def anim21(name: bytes, kind: int, times: list[float], length: float, *, fps: float = 10.0,
           wrap: bool = False, frames: list[bytes] | None = None,
           joints: list[bytes] | None = None, points: list[bytes] | None = None) -> bytes:
    flags = kind | (8 if wrap else 0)
    mask = (1 if frames is not None else 0) | (2 if joints is not None else 0) | (
        4 if points is not None else 0)
    out = struct.pack("<H", flags) + name + b"\0" + struct.pack("<fI", fps, len(times))
    out += struct.pack(f"<{len(times)}f", *times) + struct.pack("<fI", length, mask)
    for f in frames or []:
        out += f
    for keys in (joints, points):
        if keys is not None:
            out += struct.pack("<I", len(keys)) + b"".join(keys)
    return out


def animations(*elements: bytes) -> tuple[int, bytes]:
    return type_a(0x0342, list(elements))


def joint21(name: bytes, parent: int, t: tuple[float, float, float] = (0, 0, 0),
            r: tuple[float, float, float] = (0, 0, 0)) -> bytes:
    return struct.pack("<H40si6f", 0, name, parent, *r, *t)


def joint20(name: bytes, parent: int, t: tuple[float, float, float] = (0, 0, 0),
            s: tuple[float, float, float] = (1, 1, 1)) -> bytes:
    return struct.pack("<H40si9f", 0, name, parent, 0, 0, 0, *t, *s)


def all_to(joint: int, vertices: int = 3) -> tuple[int, bytes]:
    return type_b(0x0146, [influence(0, v, joint, 0, 100) for v in range(vertices)])


def at(scene, clip, frame_time: float, fps: float = 10.0) -> np.ndarray:  # type: ignore[no-untyped-def]
    return anim.vertex_positions(scene, clip, frame_time / fps)


# -- vertex runs: step, linear, copy, none, uneven times ------------------------------

P0 = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)]
P2 = [(2.0, 0.0, 0.0), (3.0, 0.0, 0.0), (0.0, 3.0, 0.0)]
S1 = (5.0, 5.0, 5.0)
A1 = (1.0, 2.0, 0.0)  # vertex 1 at frame 0 (it moves off its base)


def _runs_file(wrap: bool) -> bytes:
    frames = [
        run21(LERP, [P0[0], A1, P0[2]]),
        run21(NONE, 1) + run21(COPY, 1) + run21(STEP, [S1]),
        run21(LERP, P2),
    ]
    return build(TRI_VERTS, ONE_TRI,
                 animations(anim21(b"runs", 2, [0.0, 2.0, 5.0], 8.0, wrap=wrap,
                                   frames=frames)), **V21)


def test_vertex_runs_between_uneven_frames() -> None:
    scene, report = read(_runs_file(wrap=False))
    (clip,) = scene.frame_clips
    assert clip.playback is Playback.PER_KEY and clip.length == 8.0
    assert np.array_equal(clip.frame_times, [0.0, 2.0, 5.0])
    # Modes as stored, the copy run resolved to a step key.
    assert clip.key_modes.tolist() == [[LERP, LERP, LERP], [NONE, STEP, STEP],
                                       [LERP, LERP, LERP]]
    p0, a1, s1, p2 = (np.array(x, dtype=np.float64) for x in (P0, A1, S1, P2))
    # Vertex 0 has no key at frame 1 (t = 2): blended 0 → 5 at u = 2/5.
    assert np.allclose(clip.positions[1, 0], p0[0] + 0.4 * (p2[0] - p0[0]))
    # t = 1: vertex 1 holds (its next key is a copy = step), vertex 2 holds.
    v = at(scene, clip, 1.0)
    assert np.allclose(v, [p0[0] + 0.2 * (p2[0] - p0[0]), a1, p0[2]])
    # t = 3.5: vertex 1 from the copy (value a1) to frame 2, linear, u = 1.5 / 3.
    v = at(scene, clip, 3.5)
    assert np.allclose(v[1], a1 + 0.5 * (p2[1] - a1))
    assert np.allclose(v[2], s1 + 0.5 * (p2[2] - s1))
    # t = 2: exactly the step key.
    assert np.allclose(at(scene, clip, 2.0)[2], s1)
    # After the last key, no wrap: held.
    assert np.allclose(at(scene, clip, 6.5), p2)
    assert not [e for e in report if e.severity != "info"]


def test_vertex_runs_wrap_after_the_last_key() -> None:
    scene, _ = read(_runs_file(wrap=True))
    (clip,) = scene.frame_clips
    p0, p2 = np.array(P0), np.array(P2)
    # Last key (t = 5) → first key (t = 0), the first key's mode (linear), over
    # 0 + 8 − 5 = 3 frames: t = 6.5 is half way. Vertex 1's first key is A1.
    expected = p2 + 0.5 * (np.array([P0[0], A1, P0[2]]) - p2)
    assert np.allclose(at(scene, clip, 6.5), expected)
    # t = 8 wraps to 0.
    assert np.allclose(at(scene, clip, 8.0), [P0[0], A1, P0[2]])
    assert np.allclose(at(scene, clip, 0.0)[0], p0[0])


@pytest.mark.parametrize("wrap", [False, True])
def test_before_the_first_key(wrap: bool) -> None:
    k = [(0.0, 0.0, 2.0)] * 3
    data = build(TRI_VERTS, ONE_TRI, animations(anim21(
        b"late", 2, [2.0, 4.0], 6.0, wrap=wrap, frames=[run21(LERP, k), run21(LERP, k)])),
        **V21)
    scene, _ = read(data)
    (clip,) = scene.frame_clips
    got = at(scene, clip, 1.0)
    # No wrap: ramped from the base mesh at t = 0 (u = 1/2); wrap: the first key holds.
    expected = BASE + 0.5 * (np.array(k) - BASE) if not wrap else np.array(k)
    assert np.allclose(got, expected)


def test_step_first_key_without_wrap_shows_the_base() -> None:
    k = [(0.0, 0.0, 2.0)] * 3
    data = build(TRI_VERTS, ONE_TRI, animations(anim21(
        b"step", 2, [2.0], 4.0, frames=[run21(STEP, k)])), **V21)
    scene, _ = read(data)
    clip = scene.frame_clips[0]
    assert np.allclose(at(scene, clip, 1.9), BASE)
    assert np.allclose(at(scene, clip, 2.0), k)


# -- joints: step, linear, scale keys, rest scale, slerp --------------------------------

TWO_JOINTS_21 = type_b(0x0041, [joint21(b"root", -1), joint21(b"child", 0, (1, 0, 0))])


def _skeletal_file(extra: tuple[tuple[int, bytes], ...] = ()) -> bytes:
    keys = [
        key21(LERP, TRANSLATE, 0, 0, (0, 0, 0)),
        key21(LERP, TRANSLATE, 0, 1, (2, 0, 0)),
        key21(STEP, ROTATE, 0, 1, (0, 0, math.pi / 2)),
        key21(LERP, SCALE, 1, 1, (2, 2, 2)),
    ]
    return build(TRI_VERTS, ONE_TRI, TWO_JOINTS_21, all_to(1), *extra,
                 animations(anim21(b"move", 1, [0.0, 4.0], 6.0, joints=keys)), **V21)


def _rz(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_scale_keys_step_rotation_and_linear_translation() -> None:
    scene, _ = read(_skeletal_file())
    (clip,) = scene.skeletal_clips
    keys = clip.keys[0]
    assert keys.rotation.interpolation.tolist() == [Interpolation.STEP]
    assert clip.keys[1].scale.values.tolist() == [[2.0, 2.0, 2.0]]
    child_rest = np.array([1.0, 0, 0])
    # t = 2: root moved (1, 0, 0) (linear, u = 1/2); rotation before its step key: rest;
    # child scale ramped from 1 to 2 (first key linear, no wrap): 1.5.
    expected = 1.5 * (BASE - child_rest) + np.array([2.0, 0, 0])
    assert np.allclose(at(scene, clip, 2.0), expected)
    # t = 4: root at (2, 0, 0) turned 90° about z (π/2 as stored in float32); child
    # scaled 2.
    angle = float(np.float32(math.pi / 2))
    expected = np.array([2.0, 0, 0]) + (_rz(angle) @ (
        child_rest + 2.0 * (BASE - child_rest)).T).T
    assert np.allclose(at(scene, clip, 4.0), expected, rtol=0, atol=1e-12)


def test_rotation_keys_slerp() -> None:
    keys = [key21(LERP, ROTATE, 0, 0, (0, 0, 0)), key21(LERP, ROTATE, 0, 1, (0, 0, 2.0))]
    data = build(TRI_VERTS, ONE_TRI, TWO_JOINTS_21, all_to(0),
                 animations(anim21(b"turn", 1, [0.0, 4.0], 4.0, joints=keys)), **V21)
    scene, _ = read(data)
    clip = scene.skeletal_clips[0]
    # A quarter of the way: slerp turns exactly a quarter of 2 rad (NLERP would not).
    assert np.allclose(at(scene, clip, 1.0), (_rz(0.5) @ BASE.T).T, atol=1e-12)


def test_rest_scale_from_scale_factors() -> None:
    factors = type_b(0x0180, [struct.pack("<HH3f", 1, 1, 2.0, 1.0, 1.0)])
    scene, _ = read(_skeletal_file((factors,)))
    assert np.array_equal(scene.joints[1].scale, [2.0, 1.0, 1.0])
    assert np.array_equal(scene.joints[0].scale, [1.0, 1.0, 1.0])
    # Rest pose: skinning by world · inverse(rest world) leaves the mesh where it is.
    clip = scene.skeletal_clips[0]
    # t = 2: the key scale 1.5 acts inside the rest frame (rest · key): x by 2 · 1.5
    # then undone by the inverse rest (1/2): 1.5 overall, as without rest scale.
    expected = 1.5 * (BASE - [1.0, 0, 0]) + np.array([2.0, 0, 0])
    assert np.allclose(at(scene, clip, 2.0), expected)


def test_copy_key_takes_the_last_real_key_and_wraps() -> None:
    keys = [key21(COPY, TRANSLATE, 0, 0, (9e-21, 0, 0)),
            key21(LERP, TRANSLATE, 0, 1, (3, 0, 0)),
            key21(COPY, TRANSLATE, 0, 2, (0, 0, 0))]
    for wrap, first in ((False, 0.0), (True, 3.0)):
        data = build(TRI_VERTS, ONE_TRI, TWO_JOINTS_21, all_to(0), animations(
            anim21(b"c", 1, [0.0, 2.0, 4.0], 6.0, wrap=wrap, joints=keys)), **V21)
        scene, _ = read(data)
        track = scene.skeletal_clips[0].keys[0].translation
        # Copies become step keys; the first has no earlier real key: the rest value
        # (0) without wrap, the last real key (3) with wrap — not the stored 9e-21.
        assert track.modes().tolist() == [STEP, LERP, STEP]
        assert track.values[:, 0].tolist() == [first, 3.0, 3.0]


def test_complex_clip_morphs_then_skins() -> None:
    frames = [run21(LERP, [(0, 0, 1), (1, 0, 1), (0, 1, 1)])]
    keys = [key21(LERP, TRANSLATE, 0, 0, (0, 5, 0))]
    data = build(TRI_VERTS, ONE_TRI, TWO_JOINTS_21, all_to(0), animations(
        anim21(b"both", 3, [0.0], 1.0, frames=frames, joints=keys)), **V21)
    scene, _ = read(data)
    (clip,) = scene.skeletal_clips
    assert not scene.frame_clips and clip.morph is not None
    assert [(c.kind, c.name) for _, c in scene.clips()] == [("skeletal", "both")]
    assert np.allclose(at(scene, clip, 0.0), BASE + [0, 5, 1])


# -- points --------------------------------------------------------------------------


def test_point_keys_are_absolute_and_sampled_per_frame() -> None:
    pt = type_b(0x0061, [struct.pack("<H40sii6f", 0, b"tag", 0, -1, 0, 0, 0, 1, 2, 3)])
    keys = [key21(LERP, TRANSLATE, 0, 1, (5, 2, 3))]
    data = build(TRI_VERTS, ONE_TRI, pt, animations(
        anim21(b"p", 2, [0.0, 2.0], 2.0, points=keys)), **V21)
    scene, _ = read(data)
    clip = scene.frame_clips[0]
    # Frame 0 (t = 0): before the first key, no wrap, linear: ramp from the base at 0.
    assert np.allclose(clip.point_positions[:, 0], [[1, 2, 3], [5, 2, 3]])
    assert np.allclose(anim.point_transforms(scene, clip, 0.1)[0, :3, 3], [3, 2, 3])


# -- UV animations -------------------------------------------------------------------


def _uv_file(loop: bool) -> bytes:
    group = type_a(0x0101, [struct.pack("<H", 0) + b"g\0" + struct.pack("<II", 1, 0)
                            + struct.pack("<BI", 255, 0xFFFFFFFF)])
    utility = type_a(0x0352, [struct.pack("<H", 0) + b"scroll\0" + struct.pack(
        "<HI", 1, 4) + struct.pack("<IHH", 4, 1, 0) + struct.pack("<I", 0)])
    keys = (struct.pack("<f", 0.0) + bytes([1, 0, 0, 0]) + bytes([LERP, 0, 1, 2])
            + struct.pack("<2f", 0, 0)
            + struct.pack("<f", 4.0) + bytes([2, 0, 0, 0]) + bytes([LERP, 0, 1, 2])
            + struct.pack("<2f", 1.0, 0.5) + bytes([LERP, 0, 2, 1]) + struct.pack("<f", 1.0))
    uv = type_a(0x0354, [struct.pack("<HHffff", 8 if loop else 0, 0, 10.0, 8.0, 1, 1)
                         + struct.pack("<I", 2) + keys])
    return build(TRI_VERTS, ONE_TRI, group, utility, uv, **V21)


def test_uv_animation_matrix() -> None:
    scene, report = read(_uv_file(loop=False))
    (uv,) = scene.uv_animations
    assert (uv.name, uv.groups.tolist(), uv.fps, uv.length, uv.loop) == (
        "scroll", [0], 10.0, 8.0, False)
    # t = 0.2 s → frame 2: translation half way (0.5, 0.25); rotation ramps from 0 to
    # its only key (1 rad at frame 4): 0.5 rad; scale 1.
    m = anim.uv_matrices(uv, np.array([0.2]))[0]
    c, s = math.cos(0.5), math.sin(0.5)
    assert np.allclose(m, [[c, -s, 0.5], [s, c, 0.25]])
    # The clock wraps by the length (8 frames) whatever the loop flag: 1.0 s → frame 2.
    assert np.allclose(anim.uv_matrices(uv, np.array([1.0]))[0], m)
    moved = anim.animated_uvs(scene.uvs, scene.groups[0].triangles, uv, 0.2)
    corner = scene.uvs[0, 1]
    assert np.allclose(moved[0, 1], m[:, :2] @ corner + m[:, 2])
    assert not [e for e in report if e.severity != "info"]


# -- 2.0 layouts ---------------------------------------------------------------------


def skeletal20(name: bytes, times: list[float], length: float,
               frames: list[list[tuple[int, int, int, tuple[float, ...]]]],
               wrap: bool = False) -> bytes:
    out = struct.pack("<H", 1 if wrap else 0) + name + b"\0" + struct.pack(
        "<fI", 10.0, len(times)) + struct.pack(f"<{len(times)}f", *times) + struct.pack(
        "<f", length)
    for keys in frames:
        out += struct.pack("<I", len(keys))
        for mode, kind, joint, value in keys:
            out += struct.pack("<IB3f", joint | (1 << 16) | (mode << 24), kind, *value)
    return out


def frames20(name: bytes, times: list[float], length: float, runs: list[bytes]) -> bytes:
    return (struct.pack("<H", 0) + name + b"\0" + struct.pack("<fI", 10.0, len(times))
            + struct.pack(f"<{len(times)}f", *times) + struct.pack("<f", length)
            + b"".join(runs))


def run20(mode: int, positions: list[tuple[float, float, float]] | int) -> bytes:
    n = positions if isinstance(positions, int) else len(positions)
    out = struct.pack("<II", mode, n)
    if mode >= STEP:
        assert not isinstance(positions, int)
        out += b"".join(struct.pack("<3f", *p) for p in positions)
    return out


def test_version_2_0_layouts() -> None:
    joints = type_b(0x0041, [joint20(b"root", -1, s=(1, 1, 1)),
                             joint20(b"child", 0, (1, 0, 0), (3, 3, 3))], size=22)
    el = skeletal20(b"s", [0.0, 4.0], 4.0, [
        [(LERP, 1, 0, (0, 0, 0))],
        [(LERP, 1, 0, (2, 0, 0)), (STEP, 2, 1, (2, 2, 2)), (0, 1, 1, (9, 9, 9))],
    ])
    # The 2.0 writer declared 4 bytes per frame too few in skeletal elements.
    skel = type_a(0x0301, [el], sizes=[len(el) - 8])
    fr = type_a(0x0321, [frames20(b"f", [0.0, 3.0], 6.0, [
        run20(LERP, P0), run20(STEP, P2)])])
    scene, report = read(build(TRI_VERTS, ONE_TRI, joints, all_to(1), skel, fr, **V20))
    assert scene.source.version == "2.0"
    assert np.array_equal(scene.joints[1].scale, [3.0, 3.0, 3.0])
    clip = scene.skeletal_clips[0]
    assert clip.playback is Playback.PER_KEY and clip.frame_times.tolist() == [0.0, 4.0]
    # The mode-0 key is dropped; kind 2 is scale in 2.0.
    assert clip.keys[1].scale.modes().tolist() == [STEP]
    assert not len(clip.keys[1].translation)
    # t = 2: root moved 1 (linear); child scale still 1 before its step key.
    assert np.allclose(at(scene, clip, 2.0), BASE + [1.0, 0, 0])
    fclip = scene.frame_clips[0]
    assert np.allclose(at(scene, fclip, 1.5), P0)  # step: held until t = 3
    assert np.allclose(at(scene, fclip, 3.0), P2)
    assert any(e.code == "element-size-by-version" for e in report)


def test_2_0_prototype_flags_are_refused() -> None:
    proto = type_b(0x0041, [struct.pack("<H40si9f", 0x0010, b"j", -1, *[0] * 6, 1, 1, 1)])
    with pytest.raises(CorruptDataError, match="development version"):
        read(build(TRI_VERTS, proto, **V20))


# -- unknown and out-of-version sections ----------------------------------------------


def test_unknown_sections_are_kept_opaque() -> None:
    blob = struct.pack("<HI", 0, 2) + b"future bytes"
    data = build(TRI_VERTS, ONE_TRI, (0x0777, blob), **V21)
    scene, report = read(data)
    assert [(r.type_word, r.data) for r in scene.editor.unknown_sections] == [(0x0777, blob)]
    assert any(e.code == "section-unknown" for e in report)


def test_2_1_sections_in_other_versions_are_unknown() -> None:
    el = anim21(b"x", 2, [0.0], 1.0)
    for kw in (V20, {}):
        scene, _ = read(build(TRI_VERTS, ONE_TRI, animations(el), **kw))
        assert not scene.frame_clips
        assert [r.type_word for r in scene.editor.unknown_sections] == [0x0342]


def test_unknown_animation_type_is_skipped() -> None:
    scene, report = read(build(TRI_VERTS, ONE_TRI, animations(
        anim21(b"odd", 5, [0.0], 1.0), anim21(b"ok", 2, [0.0], 1.0)), **V21))
    assert [c.name for _, c in scene.clips()] == ["ok"]
    assert any(e.code == "animation-type-unknown" for e in report)


# -- damaged and hostile input ---------------------------------------------------------


def _rich_file() -> bytes:
    frames = [run21(LERP, P0), run21(COPY, 1) + run21(STEP, [S1, S1])]
    keys = [key21(LERP, TRANSLATE, 0, 0, (1, 0, 0)), key21(LERP, ROTATE, 1, 1, (0, 1, 0))]
    return build(TRI_VERTS, ONE_TRI, TWO_JOINTS_21, all_to(1), animations(
        anim21(b"a", 3, [0.0, 1.0], 2.0, frames=frames, joints=keys, points=[])),
        type_b(0x0180, [struct.pack("<HH3f", 1, 0, 2, 2, 2)]), **V21)


def test_every_truncation_is_a_clean_error() -> None:
    data = _rich_file()
    read(data)  # the whole file is fine
    start = data.index(b"a\0") - 2
    for cut in range(start, len(data)):
        damaged = bytearray(data[:cut])
        damaged[12 + 6 * (damaged[11] - 1) + 2 : 12 + 6 * damaged[11]] = struct.pack(
            "<I", cut)  # keep the end-of-file entry consistent
        with pytest.raises(MM3DError):
            read(bytes(damaged))


@pytest.mark.parametrize("what", ["frames", "keys", "run", "descriptor", "key-descriptor"])
def test_hostile_counts(what: str) -> None:
    el = anim21(b"h", 3, [0.0], 1.0, frames=[run21(LERP, P0)],
                joints=[key21(LERP, TRANSLATE, 0, 0, (1, 0, 0))])
    head = 2 + 2 + 4  # flags, name "h\0", fps
    buf = bytearray(el)
    if what == "frames":
        buf[head : head + 4] = struct.pack("<I", 0xFFFFFFFF)
    elif what == "keys":
        at_ = len(buf) - 20 - 4
        buf[at_ : at_ + 4] = struct.pack("<I", 0x7FFFFFFF)
    elif what == "run":
        at_ = head + 4 + 4 + 8 + 4
        buf[at_ : at_ + 4] = struct.pack("<I", 0xFFFFFFFF)
    elif what == "descriptor":
        buf[head + 4 + 4 + 8] = 7
    else:
        buf[len(buf) - 20 + 1] = 1
    with pytest.raises((TruncatedError, CorruptDataError)):
        read(build(TRI_VERTS, ONE_TRI, TWO_JOINTS_21, animations(bytes(buf)), **V21))


def test_dense_frames_are_bounded_before_allocation() -> None:
    # 200 000 vertices × 100 000 frames of empty runs: 8 bytes a frame in the file,
    # 20 billion vertex positions if expanded. Refused before the memory is taken.
    count = 200_000
    verts = type_b(0x0001, [struct.pack("<H3f", 0, 0, 0, 0)] * count)
    frames = 100_000
    el = (struct.pack("<H", 2) + b"big\0" + struct.pack("<fI", 10.0, frames)
          + np.arange(frames, dtype="<f4").tobytes() + struct.pack("<fI", frames, 1)
          + run21(NONE, count) * frames)
    tracemalloc.start()
    try:
        with pytest.raises(CorruptDataError, match="more memory"):
            read(build(verts, animations(el), **V21))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 200 * 1024 * 1024


# -- written back as MM3D 1.7 -------------------------------------------------------------


def _write_back(data: bytes, tmp_path):  # type: ignore[no-untyped-def]
    from mm3d2x.mm3d.write.writer import write_mm3d

    scene, _ = read(data)
    report = Report()
    write_mm3d(scene, tmp_path / "out.mm3d", report)
    back, _ = read((tmp_path / "out.mm3d").read_bytes())
    return scene, back, {e.code for e in report}


def test_1_7_output_holds_steps_and_reports_what_it_drops(tmp_path) -> None:  # type: ignore[no-untyped-def]
    scene, back, codes = _write_back(_skeletal_file(), tmp_path)
    assert {"scale-keys-dropped", "slerp-as-nlerp"} <= codes
    clip = back.skeletal_clips[0]
    assert (clip.frame_count, clip.playback) == (6, Playback.NLERP_LOOP)
    # Key times 0 and 4 of the time table are the whole frames 0 and 4; a step key
    # with no key before it needs no hold (both show the rest pose before it).
    assert clip.keys[0].rotation.frames.tolist() == [4]
    assert clip.keys[0].translation.frames.tolist() == [0, 4]
    assert 1 not in clip.keys  # it had scale keys only
    keys = [key21(LERP, ROTATE, 0, 0, (0, 0, 0.5)), key21(STEP, ROTATE, 0, 1, (0, 0, 1.5))]
    data = build(TRI_VERTS, ONE_TRI, TWO_JOINTS_21, all_to(0),
                 animations(anim21(b"s", 1, [0.0, 4.0], 6.0, joints=keys)), **V21)
    scene, back, codes = _write_back(data, tmp_path)
    assert "step-keys-held" in codes
    track = back.skeletal_clips[0].keys[0].rotation
    # The step key at frame 4 gets a hold of the earlier key at frame 3.
    assert track.frames.tolist() == [0, 3, 4]
    assert np.allclose(track.values[:, 2], [0.5, 0.5, 1.5])
    for f in range(6):  # every whole frame shows what the source shows
        assert np.allclose(at(back, back.skeletal_clips[0], f),
                           at(scene, scene.skeletal_clips[0], f), atol=1e-6)


def test_1_7_output_resamples_fractional_times(tmp_path) -> None:  # type: ignore[no-untyped-def]
    k = [(0.0, 0.0, 2.0)] * 3
    data = build(TRI_VERTS, ONE_TRI, animations(anim21(
        b"late", 2, [1.5, 3.0], 4.0, frames=[run21(LERP, k), run21(LERP, P2)])), **V21)
    scene, back, codes = _write_back(data, tmp_path)
    assert "frame-times-resampled" in codes
    clip = back.frame_clips[0]
    assert clip.frame_count == 4
    # Whole frames as the source shows them: t = 1 ramps from the base (u = 1/1.5).
    assert np.allclose(clip.positions[1], BASE + (np.array(k) - BASE) / 1.5, atol=1e-6)
    assert np.allclose(clip.positions[3], P2)


def test_1_7_output_splits_complex_clips_and_drops_uv_animations(tmp_path) -> None:  # type: ignore[no-untyped-def]
    frames = [run21(LERP, [(0, 0, 1), (1, 0, 1), (0, 1, 1)])]
    keys = [key21(LERP, TRANSLATE, 0, 0, (0, 5, 0))]
    data = build(TRI_VERTS, ONE_TRI, TWO_JOINTS_21, all_to(0), animations(
        anim21(b"both", 3, [0.0], 1.0, frames=frames, joints=keys)), **V21)
    _, back, codes = _write_back(data, tmp_path)
    assert "clip-split" in codes
    assert [(c.kind, c.name) for _, c in back.clips()] == [("skeletal", "both"),
                                                            ("frame", "both")]
    _, back, codes = _write_back(_uv_file(loop=True), tmp_path)
    assert "uv-animation-dropped" in codes and not back.uv_animations


# -- fuzzing the fork's own file -----------------------------------------------------------

_EQUAL_2020 = SHARED / "samples-mm3d2020" / "mm3d_model_equal_test" / \
    "model_equal_test.mm3d2020.mm3d"


def test_every_truncation_of_a_fork_file_is_clean() -> None:
    data = _EQUAL_2020.read_bytes()
    for cut in range(0, len(data), 7):
        outcome(data[:cut])  # a deliberate error (or a readable file), never a crash


@pytest.mark.slow
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.integers(5092, 15749), st.integers(0, 255)), min_size=1,
                max_size=8))
def test_corrupted_animations_fail_cleanly(edits: list[tuple[int, int]]) -> None:
    # Bytes of the Animations section (offset 5092 to the end) overwritten at random.
    data = bytearray(_EQUAL_2020.read_bytes())
    for at_, value in edits:
        data[at_] = value
    outcome(bytes(data))
