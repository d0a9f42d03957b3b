"""MM3D writer: round trips, byte comparison with files the reference program saved,
the §11.1 layout, and validation of unwritable scenes."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from conftest import SAMPLE_FILES, SHARED_SAMPLES, shared_sample
from hypothesis import HealthCheck, given, settings
from strategies import assert_scenes_equal, scenes

from mm3d2x.mm3d import layout as L
from mm3d2x.mm3d.read.reader import read_mm3d
from mm3d2x.mm3d.write.writer import UnwritableSceneError, encode_mm3d, write_mm3d
from mm3d2x.report import MM3DError, Report
from mm3d2x.scene import (
    CanvasBackground,
    FrameClip,
    Group,
    Influences,
    Joint,
    JointKeys,
    KeyTrack,
    Material,
    MaterialShading,
    Point,
    Projection,
    RawSection,
    Scene,
    SkeletalClip,
    Texture,
)

#: 1.7 files saved by the program itself (GUI "Save As" of Maverick 1.3.13).
PROGRAM_SAVED = sorted(k for k in SAMPLE_FILES if not k.startswith("mm3d_model_"))
EQUAL_TEST = SHARED_SAMPLES / "mm3d_model_equal_test"

# -- an independent reader of the container ---------------------------------------------


def table(data: bytes) -> list[tuple[int, int, int]]:
    """(type word, offset, end) of every table entry, end = next entry's offset."""
    n = data[11]
    entries = [struct.unpack_from("<HI", data, 12 + 6 * i) for i in range(n)]
    ends = [o for _, o in entries[1:]] + [len(data)]
    return [(t, o, e) for (t, o), e in zip(entries, ends, strict=True)]


def payloads(data: bytes) -> dict[int, bytes]:
    return {t: data[o:e] for t, o, e in table(data)}


def type_a_elements(payload: bytes) -> list[bytes]:
    """The elements (without their size fields) of a Type A section."""
    _, count = struct.unpack_from("<HI", payload)
    pos, out = 6, []
    for _ in range(count):
        (size,) = struct.unpack_from("<I", payload, pos)
        out.append(payload[pos + 4 : pos + 4 + size])
        pos += 4 + size
    assert pos == len(payload), "Type A elements do not fill their section"
    return out


def records(payload: bytes, dtype: np.dtype) -> np.ndarray:
    flags, count, size = struct.unpack_from("<HII", payload)
    assert (flags, size) == (0, dtype.itemsize)
    assert len(payload) == 10 + count * size
    return np.frombuffer(payload, dtype, count, 10)


# -- round trips ----------------------------------------------------------------------


def test_samples_round_trip_to_an_equal_scene(sample_path: Path) -> None:
    original = read_mm3d(sample_path)
    again = read_mm3d(encode_mm3d(original), base_dir=sample_path.parent)
    assert_scenes_equal(original, again, ignore=("source", "name"))


@pytest.mark.slow
@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenes())
def test_random_scenes_round_trip_exactly(scene: Scene) -> None:
    report = Report()
    again = read_mm3d(encode_mm3d(scene, report))
    assert not report.errors
    assert_scenes_equal(scene, again)


@pytest.mark.slow
@settings(max_examples=25, deadline=None)
@given(scenes(with_skeleton=True, with_frame_clips=True, with_points=True,
              with_materials=True))
def test_full_random_scenes_round_trip_and_encode_deterministically(scene: Scene) -> None:
    data = encode_mm3d(scene)
    assert encode_mm3d(scene) == data
    assert_scenes_equal(scene, read_mm3d(data))


# -- bytes of the program's own files --------------------------------------------------


def _tied_primary_vertices(scene: Scene) -> np.ndarray:
    """Vertices whose highest influence weight is shared by two joints: the program
    decided between them from unrounded weights the file does not hold."""
    infl = scene.vertex_influences
    w = np.where(infl.joints >= 0, infl.weights, -np.inf)
    return np.flatnonzero((w == w.max(axis=1, keepdims=True)).sum(axis=1) > 1)


def _masked_difference(code: int, theirs: bytes, ours: bytes, scene: Scene) -> np.ndarray:
    """Offsets where the payloads differ outside the fields a byte comparison must
    tolerate. Masked: (1) triangle-normal corners the program wrote as zeros, and
    corners at a vertex of a zero-area face (the program's NaN leaks into them, we
    follow spec §13 #45); (2) the point type field; (3) projection name bytes after
    the NUL; (4) joint-vertex records of vertices with tied top weights."""
    a = np.frombuffer(theirs, np.uint8).copy()
    b = np.frombuffer(ours, np.uint8).copy()
    assert a.size == b.size, f"section 0x{code:04X}: {a.size} vs {b.size} bytes"
    mask = np.zeros(a.size, bool)
    if code == L.TRIANGLE_NORMALS | L.UNIFORM_BIT:
        stored = records(theirs, L.TRIANGLE_NORMAL_DTYPE)["normals"]
        nan_faces = ~np.isfinite(stored).all(axis=(1, 2))
        touched = np.isin(scene.triangles, scene.triangles[nan_faces])
        zero = (stored == 0).all(axis=2)
        for t, c in np.argwhere(touched | zero):
            start = 10 + 42 * t + 6 + 12 * c
            mask[start : start + 12] = True
        assert touched.sum() <= 0.1 * touched.size
    elif code == L.POINTS | L.UNIFORM_BIT:
        for p in range(len(scene.points)):
            mask[10 + 74 * p + 42 : 10 + 74 * p + 46] = True
    elif code == L.TEXTURE_PROJECTIONS | L.UNIFORM_BIT:
        names = records(theirs, L.PROJECTION_DTYPE)["name"]
        for p, raw in enumerate(names):
            cut = bytes(raw).find(b"\0")
            if cut >= 0:
                mask[10 + 98 * p + 2 + cut + 1 : 10 + 98 * p + 42] = True
    elif code == L.JOINT_VERTICES | L.UNIFORM_BIT:
        jv = records(theirs, L.JOINT_VERTEX_DTYPE)
        for r in np.flatnonzero(np.isin(jv["vertex"], _tied_primary_vertices(scene))):
            mask[10 + 8 * r + 4 : 10 + 8 * r + 8] = True
    return np.flatnonzero((a != b) & ~mask)


@pytest.mark.parametrize("folder", PROGRAM_SAVED)
def test_program_saved_files_are_reproduced_byte_for_byte(folder: str) -> None:
    path = shared_sample(folder)
    theirs = path.read_bytes()
    scene = read_mm3d(path)
    ours = encode_mm3d(scene)
    assert ours[:12] == theirs[:12]
    assert [t for t, _, _ in table(ours)] == [t for t, _, _ in table(theirs)]
    assert len(ours) == len(theirs)
    mine = payloads(ours)
    for code, payload in payloads(theirs).items():
        diff = _masked_difference(code, payload, mine[code], scene)
        assert diff.size == 0, f"{folder}: section 0x{code:04X} differs at {diff[:10]}"


def test_point_type_field_is_the_scenes_point_type() -> None:
    scene = read_mm3d(shared_sample("md3_teleporter"))
    scene.editor.point_types = np.array([-7], dtype=np.int64)
    rec = records(payloads(encode_mm3d(scene))[L.POINTS | L.UNIFORM_BIT], L.POINT_DTYPE)
    assert rec["type"].tolist() == [-7] and rec["joint"].tolist() == [-1]


@pytest.mark.parametrize("resave", ["resave-gui", "resave-batch"])
def test_equal_test_matches_the_programs_resave(resave: str) -> None:
    """Our 1.7 output of the 2008 file against the same file re-saved by 1.3.13.

    Expected differences: the 1.3.13 background-name bug (each path's last character
    replaced by a NUL; we write the whole name), projection-name bytes after the NUL
    (uninitialised in the program) and, in the batch resave, all-zero triangle
    normals (headless runs never compute them). Everything else is identical.
    """
    shared_sample("mm3d_model_equal_test")
    theirs = (EQUAL_TEST / f"model_equal_test.{resave}.mm3d").read_bytes()
    scene = read_mm3d(EQUAL_TEST / "model_equal_test.mm3d")
    ours = encode_mm3d(scene)
    assert ours[:12] == theirs[:12]
    assert [t for t, _, _ in table(ours)] == [t for t, _, _ in table(theirs)]
    mine = payloads(ours)
    for code, payload in payloads(theirs).items():
        if code == L.CANVAS_BACKGROUNDS:
            ours_el, theirs_el = type_a_elements(mine[code]), type_a_elements(payload)
            assert [e[-2:-1] for e in ours_el] == [b"a", b"a"]  # ".tga" kept whole
            assert [e[:-2] + b"\0\0" for e in ours_el] == theirs_el
            continue
        diff = _masked_difference(code, payload, mine[code], scene)
        assert diff.size == 0, f"{resave}: section 0x{code:04X} differs at {diff[:10]}"
    normals = records(payload_of(theirs, L.TRIANGLE_NORMALS), L.TRIANGLE_NORMAL_DTYPE)
    assert (normals["normals"] == 0).all() == (resave == "resave-batch")


def payload_of(data: bytes, code: int) -> bytes:
    return next(data[o:e] for t, o, e in table(data) if t & L.CODE_MASK == code)


def test_equal_test_differs_from_the_2008_original_only_where_the_old_writer_did() -> None:
    """Against the 2008 original: version byte 1.5 → 1.7, no external-texture section
    (the old writer stored the material count and no entries), frame-animation
    element sizes without the old writer's extra 4 bytes per frame, and triangle
    normals within float rounding of the old build's."""
    path = shared_sample("mm3d_model_equal_test")
    theirs = path.read_bytes()
    ours = encode_mm3d(read_mm3d(path))
    assert theirs[8:10] == b"\x01\x05" and ours[8:10] == b"\x01\x07"
    old_codes = [t for t, _, _ in table(theirs)]
    assert [t for t, _, _ in table(ours)] == [t for t in old_codes if t != L.EXTERNAL_TEXTURES]
    assert payload_of(theirs, L.EXTERNAL_TEXTURES) == struct.pack("<HI", 0, 3)
    mine = payloads(ours)
    for code, payload in payloads(theirs).items():
        if code in (L.EXTERNAL_TEXTURES, L.END_OF_FILE):
            continue
        if code == L.FRAME_ANIMS:
            old, new = type_a_elements_loose(payload), type_a_elements(mine[code])
            frames = [struct.unpack_from("<I", e, e.index(b"\0", 2) + 5)[0] for e in new]
            assert frames == [20, 8]
            assert [size for size, _ in old] == [len(e) + 4 * f for e, f in zip(new, frames, strict=True)]
            assert [body for _, body in old] == new
            continue
        if code == L.TRIANGLE_NORMALS | L.UNIFORM_BIT:
            a = records(payload, L.TRIANGLE_NORMAL_DTYPE)["normals"]
            b = records(mine[code], L.TRIANGLE_NORMAL_DTYPE)["normals"]
            assert np.abs(a - b).max() <= 1e-7
            continue
        assert payload == mine[code], f"section 0x{code:04X} differs"


def type_a_elements_loose(payload: bytes) -> list[tuple[int, bytes]]:
    """(declared size, bytes) of frame-animation elements whose declared sizes are too
    large by 4 per frame: the element really ends after its vertex data."""
    _, count = struct.unpack_from("<HI", payload)
    pos, out = 6, []
    vertices = 24
    for _ in range(count):
        (size,) = struct.unpack_from("<I", payload, pos)
        name_end = payload.index(b"\0", pos + 6)
        (frames,) = struct.unpack_from("<I", payload, name_end + 5)
        real = name_end + 9 + 12 * vertices * frames - (pos + 4)
        out.append((size, payload[pos + 4 : pos + 4 + real]))
        pos += 4 + real
    return out


# -- layout of hand-built scenes (§11.1) ------------------------------------------------


def test_empty_scene_is_texture_coordinates_and_end_of_file() -> None:
    data = encode_mm3d(Scene())
    assert data == (b"MISFIT3D\x01\x07\x00\x02" + struct.pack("<HIHI", 0x8121, 24, 0x3FFF, 34)
                    + struct.pack("<HII", 0, 0, 30))


def _full_scene() -> Scene:
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=np.float64)
    scene = Scene(positions=pos, triangles=np.array([[0, 1, 2], [0, 2, 3], [0, 3, 1]]),
                  uvs=np.zeros((3, 3, 2)))
    scene.metadata = [("key", "value"), ("key", "")]
    scene.materials = [
        Material("a", shading=MaterialShading.TEXTURED, texture=1, clamp_s=True),
        Material("b", shading=MaterialShading.COLOR),
        Material("c", shading=MaterialShading.TEXTURED, texture=0, clamp_t=True),
        Material("d", shading=MaterialShading.TEXTURED, texture=1),
    ]
    scene.textures = [Texture(".\\one.png"), Texture("two/two.png")]
    scene.groups = [Group("g", np.array([2, 0, 2]), material=2, smoothness=7, smooth_angle=33),
                    Group("h", np.array([1]))]
    scene.joints = [Joint("root"), Joint("child", parent=0, translation=np.array([0, 1.0, 0]))]
    scene.points = [Point("tag", position=np.array([1.0, 2, 3]))]
    infl = Influences.empty(4)
    infl.joints[:, :2] = [[0, 1], [1, 0], [1, -1], [-1, -1]]
    infl.weights[:, :2] = [[0.3, 0.7], [0.5, 0.5], [0.125, 0], [0, 0]]
    scene.vertex_influences = infl
    scene.point_influences = Influences.empty(1)
    scene.point_influences.joints[0, 0] = 1
    scene.point_influences.weights[0, 0] = 1.0
    scene.skeletal_clips = [SkeletalClip("walk", fps=24, frame_count=3, loop=True, keys={
        1: JointKeys(rotation=KeyTrack(np.array([0, 2]), np.ones((2, 3))),
                     translation=KeyTrack(np.array([2]), np.full((1, 3), 2.0))),
        0: JointKeys(rotation=KeyTrack(np.array([2]), np.full((1, 3), 3.0)))})]
    scene.frame_clips = [FrameClip("wave", frame_count=2,
                                   positions=np.arange(24, dtype=np.float32).reshape(2, 4, 3))]
    scene.editor.projections = [Projection("p0", 1), Projection("p1", 0)]
    scene.editor.triangle_projections = np.array([1, -1, 1])
    scene.editor.canvas_backgrounds = [CanvasBackground(4, 2.0, np.zeros(3), "top.png"),
                                       CanvasBackground(1, 3.0, np.ones(3), "dir/back.png")]
    scene.editor.unknown_sections = [RawSection(0x2345, b"abc")]
    return scene


def test_sections_follow_the_programs_order_and_conditions() -> None:
    data = encode_mm3d(_full_scene())
    assert [t for t, _, _ in table(data)] == [
        0x1001, 0x8001, 0x8021, 0x8026, 0x0101, 0x0161, 0x0142, 0x8121, 0x016C, 0x0191,
        0x8041, 0x8046, 0x8061, 0x8106, 0x8146, 0x8168, 0x0301, 0x0321, 0x0326,
        0x2345 | 0x4000, 0x3FFF]
    offsets = [o for _, o, _ in table(data)]
    assert offsets[0] == 12 + 6 * 21 and offsets == sorted(offsets)
    assert table(data)[-1][1] == len(data)
    assert payload_of(data, 0x2345) == b"abc"


def test_type_a_element_sizes_and_contents() -> None:
    scene = _full_scene()
    p = payloads(encode_mm3d(scene))
    assert type_a_elements(p[L.META]) == [b"key\0value\0", b"key\0\0"]
    groups = type_a_elements(p[L.GROUPS])
    assert [len(g) for g in groups] == [11 + 2 + 4 * 2, 11 + 2 + 4]
    assert groups[0] == struct.pack("<H", 0) + b"g\0" + struct.pack("<III", 2, 0, 2) + struct.pack("<BI", 7, 2)
    assert groups[1][-5:] == struct.pack("<BI", 255, 0xFFFFFFFF)
    mats = type_a_elements(p[L.MATERIALS])
    assert [len(m) for m in mats] == [74 + 2] * 4
    # Distinct paths in material order: two/two.png (a, d) first, then one.png (c).
    assert [struct.unpack_from("<HI", m) for m in mats] == [
        (0 | 0x10, 0), (13, 0), (0 | 0x20, 1), (0, 0)]
    assert type_a_elements(p[L.EXTERNAL_TEXTURES]) == [b"\0\0two\\two.png\0", b"\0\0.\\one.png\0"]
    proj = type_a_elements(p[L.PROJECTION_TRIANGLES])
    assert proj == [struct.pack("<II", 0, 0), struct.pack("<IIII", 1, 2, 0, 2)]
    bgs = type_a_elements(p[L.CANVAS_BACKGROUNDS])
    assert [b[2] for b in bgs] == [1, 4]
    assert bgs[0] == struct.pack("<HBffff", 0, 1, 3, 1, 1, 1) + b"dir\\back.png\0"
    (walk,) = type_a_elements(p[L.SKELETAL_ANIMS])
    head = struct.pack("<H", 1) + b"walk\0" + struct.pack("<fI", 24, 3)
    key = lambda j, k, v: struct.pack("<IBfff", j, k, v, v, v)  # noqa: E731
    assert walk == head + struct.pack("<I", 1) + key(1, 0, 1) + struct.pack("<I", 0) \
        + struct.pack("<I", 3) + key(0, 0, 3) + key(1, 1, 2) + key(1, 0, 1)
    assert len(walk) == 10 + 5 + 4 * 3 + 17 * 4
    (wave,) = type_a_elements(p[L.FRAME_ANIMS])
    assert wave == struct.pack("<H", 0) + b"wave\0" + struct.pack("<fI", 10, 2) \
        + np.arange(24, dtype="<f4").tobytes()
    (points,) = type_a_elements(p[L.FRAME_ANIM_POINTS])
    # No per-frame point data in the scene: the rest pose is written for every frame.
    assert points == struct.pack("<HII", 0, 0, 2) + np.tile(
        np.array([0, 0, 0, 1, 2, 3], "<f4"), 2).tobytes()


def test_fixed_records_influences_and_primary_joints() -> None:
    p = payloads(encode_mm3d(_full_scene()))
    infl = records(p[L.WEIGHTED_INFLUENCES | L.UNIFORM_BIT], L.INFLUENCE_DTYPE)
    assert infl[["object", "index", "joint", "weight"]].tolist() == [
        (0, 0, 0, 30), (0, 0, 1, 70), (0, 1, 1, 50), (0, 1, 0, 50), (0, 2, 1, 13),
        (2, 0, 1, 100)]
    jv = records(p[L.JOINT_VERTICES | L.UNIFORM_BIT], L.JOINT_VERTEX_DTYPE)
    assert jv.tolist() == [(0, 1), (1, 1), (2, 1)]  # a tie goes to the higher joint
    pt = records(p[L.POINTS | L.UNIFORM_BIT], L.POINT_DTYPE)
    assert pt["joint"].tolist() == [1] and pt["name"].tolist() == [b"tag"]
    sa = records(p[L.SMOOTHNESS_ANGLES | L.UNIFORM_BIT], L.SMOOTH_ANGLE_DTYPE)
    assert sa.tolist() == [(0, 33), (1, 89)]
    tc = records(p[L.TEXTURE_COORDINATES | L.UNIFORM_BIT], L.TEXCOORD_DTYPE)
    assert tc["triangle"].tolist() == [0, 1, 2]
    tn = records(p[L.TRIANGLE_NORMALS | L.UNIFORM_BIT], L.TRIANGLE_NORMAL_DTYPE)
    assert tn["triangle"].tolist() == [0, 1, 2]
    assert np.allclose(np.linalg.norm(tn["normals"], axis=2), 1, atol=1e-6)


def test_weight_bytes_round_half_away_from_zero() -> None:
    scene = _full_scene()
    scene.vertex_influences.weights[:3, 0] = [0.005, -0.125, 1.27]
    scene.vertex_influences.kinds[0, 1] = 2  # a remainder: absolute percents, not ratios
    infl = records(payloads(encode_mm3d(scene))[L.WEIGHTED_INFLUENCES | L.UNIFORM_BIT],
                   L.INFLUENCE_DTYPE)
    assert infl["weight"][[0, 2, 4]].tolist() == [1, -13, 127]


def test_frame_data_is_written_for_exactly_the_current_vertices() -> None:
    scene = _full_scene()
    scene.frame_clips[0].positions = np.ones((2, 3, 3), np.float32)
    report = Report()
    (wave,) = type_a_elements(payloads(encode_mm3d(scene, report))[L.FRAME_ANIMS])
    data = np.frombuffer(wave[15:], "<f4").reshape(2, 4, 3)
    assert (data[:, :3] == 1).all() and (data[:, 3] == 0).all()
    assert report.has("frame-data-resized")


def test_long_fixed_names_are_cut_at_a_character_boundary() -> None:
    scene = _full_scene()
    scene.joints[0].name = "é" * 25  # 50 bytes
    report = Report()
    rec = records(payloads(encode_mm3d(scene, report))[L.JOINTS | L.UNIFORM_BIT], L.JOINT_DTYPE)
    assert rec["name"][0] == ("é" * 19).encode()  # 38 bytes: a 39th would split a character
    assert report.has("name-clipped")


def test_texture_paths_are_restored_relative_to_the_output(tmp_path: Path) -> None:
    (tmp_path / "images").mkdir()
    (tmp_path / "out").mkdir()
    image = tmp_path / "images" / "skin.png"
    image.write_bytes(b"png")
    scene = _full_scene()
    scene.textures = [Texture(".\\skin.png", resolved=image), Texture("gone.png")]
    write_mm3d(scene, tmp_path / "out" / "m.mm3d")
    again = read_mm3d(tmp_path / "out" / "m.mm3d")
    assert [t.path for t in again.textures] == ["gone.png", ".\\..\\images\\skin.png"]
    assert again.textures[1].resolved.samefile(image)


# -- unwritable scenes ------------------------------------------------------------------


def _broken(change) -> Scene:  # type: ignore[no-untyped-def]
    scene = _full_scene()
    change(scene)
    return scene


@pytest.mark.parametrize("change, words", [
    (lambda s: s.triangles.__setitem__((1, 2), 9), ["triangles", "9"]),
    (lambda s: setattr(s.groups[0], "material", 4), ["groups", "material"]),
    (lambda s: setattr(s.groups[1], "triangles", np.array([3])), ["groups", "3"]),
    (lambda s: setattr(s.materials[0], "texture", 5), ["materials", "texture"]),
    (lambda s: setattr(s.joints[1], "parent", 2), ["joints", "parent"]),
    (lambda s: setattr(s.groups[0], "name", "a\0b"), ["groups", "NUL"]),
    (lambda s: setattr(s.materials[1], "name", "\ud800"), ["materials", "UTF-8"]),
    (lambda s: setattr(s.groups[0], "name", "x" * 1024), ["groups", "1024"]),
    (lambda s: s.vertex_influences.joints.__setitem__((3, 0), 2), ["influences", "joint"]),
    (lambda s: s.vertex_influences.weights.__setitem__((0, 0), -1.3), ["influences", "weight"]),
    (lambda s: s.skeletal_clips[0].keys[0].rotation.frames.__setitem__(0, 3), ["skeletal", "frame"]),
    (lambda s: setattr(s.skeletal_clips[0], "keys", {5: JointKeys()}), ["skeletal", "joint 5"]),
    (lambda s: s.editor.triangle_projections.__setitem__(0, 2), ["projection", "2"]),
    (lambda s: setattr(s.editor, "vertex_flags", np.zeros(3, np.int64)), ["vertices", "flags"]),
    (lambda s: setattr(s.editor, "unknown_sections", [RawSection(0x0101, b"")]), ["unknown", "known"]),
    (lambda s: setattr(s.editor, "unknown_sections", [RawSection(0x2000, b"")] * 240), ["header", "255"]),
    (lambda s: setattr(s.editor, "canvas_backgrounds", [CanvasBackground(6, 1, np.zeros(3), "x")]), ["canvas", "view"]),
])
def test_unwritable_scenes_raise_naming_the_problem(change, words, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    scene = _broken(change)
    with pytest.raises(UnwritableSceneError) as info:
        encode_mm3d(scene)
    assert isinstance(info.value, MM3DError)
    for word in words:
        assert word.lower() in str(info.value).lower()
    target = tmp_path / "m.mm3d"
    target.write_bytes(b"old")
    with pytest.raises(UnwritableSceneError) as info:
        write_mm3d(scene, target)
    assert str(target) in str(info.value)
    assert target.read_bytes() == b"old" and sorted(tmp_path.iterdir()) == [target]


def test_write_mm3d_writes_exactly_the_encoded_bytes(tmp_path: Path) -> None:
    scene = _full_scene()
    target = tmp_path / "m.mm3d"
    write_mm3d(scene, target)
    assert target.read_bytes() == encode_mm3d(scene, base_dir=tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.mm3d"]


def test_scene_comparison_sees_every_kind_of_difference() -> None:
    a, b = _full_scene(), _full_scene()
    assert_scenes_equal(a, b)
    b.positions[1, 2] = np.nextafter(b.positions[1, 2], 1)
    b.groups[0].smoothness = 8
    b.editor.point_types = np.array([1])
    b.skeletal_clips[0].keys[1].rotation.values[0, 0] = np.nan
    b.textures[0].resolved = Path("x.png")
    with pytest.raises(AssertionError) as info:
        assert_scenes_equal(a, b)
    text = str(info.value)
    for field in ("positions", "groups[0].smoothness", "editor.point_types",
                  "skeletal_clips[0].keys[1].rotation.values", "textures[0].resolved"):
        assert field in text
    assert_scenes_equal(a, b, atol=1e-9, ignore=("groups", "editor", "skeletal_clips",
                                                  "textures.resolved"))
