"""Damaged, hostile and odd MM3D input: every case ends in a clean MM3DError subclass
(raised on purpose, not a wrapped crash) or in a scene with warnings — never another
exception. Expected outcomes follow the spec's §13 recommendations and §6.1 rules."""

from __future__ import annotations

import math
import os
import struct
import subprocess
import time
import tracemalloc
from pathlib import Path

import pytest
from conftest import SAMPLE_FILES, mm3d_program, shared_sample
from conftest import read_mm3d_bytes as read
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mm3d2x
from mm3d2x.mm3d.read.reader import read_mm3d
from mm3d2x.report import (
    BadMagicError,
    CorruptDataError,
    FormatError,
    MM3DError,
    Report,
    TruncatedError,
    UnsupportedVersionError,
)
from mm3d2x.scene import InfluenceKind, MaterialShading, Scene

U32_MAX = 0xFFFFFFFF

# -- building files by hand ----------------------------------------------------------


def type_b(code: int, records: list[bytes], *, size: int | None = None,
           count: int | None = None) -> tuple[int, bytes]:
    size = len(records[0]) if size is None and records else (size or 0)
    body = struct.pack("<HII", 0, len(records) if count is None else count, size)
    return 0x8000 | code, body + b"".join(records)


def type_a(code: int, elements: list[bytes], *, count: int | None = None,
           sizes: list[int] | None = None) -> tuple[int, bytes]:
    body = struct.pack("<HI", 0, len(elements) if count is None else count)
    for i, el in enumerate(elements):
        body += struct.pack("<I", len(el) if sizes is None else sizes[i]) + el
    return code, body


def build(*sections: tuple[int, bytes], version: tuple[int, int] = (1, 7),
          eof: bool = True, magic: bytes = b"MISFIT3D") -> bytes:
    entries = list(sections) + ([(0x3FFF, b"")] if eof else [])
    offset = 12 + 6 * len(entries)
    table, body = b"", b""
    for type_word, data in entries:
        table += struct.pack("<HI", type_word, offset + len(body))
        body += data
    return magic + bytes([version[0], version[1], 0, len(entries)]) + table + body


def vertex(x: float, y: float, z: float, flags: int = 0) -> bytes:
    return struct.pack("<H3f", flags, x, y, z)


def triangle(a: int, b: int, c: int) -> bytes:
    return struct.pack("<H3I", 0, a, b, c)


def group(name: bytes, tris: list[int], material: int = U32_MAX, smooth: int = 255) -> bytes:
    return (struct.pack("<H", 0) + name + b"\0" + struct.pack("<I", len(tris))
            + struct.pack(f"<{len(tris)}I", *tris) + struct.pack("<BI", smooth, material))


def material(name: bytes, flags: int = 15, texture: int = 0) -> bytes:
    return struct.pack("<HI", flags, texture) + name + b"\0" + struct.pack("<17f", *[0.5] * 17)


def joint(name: bytes, parent: int, t: tuple[float, float, float] = (0, 0, 0)) -> bytes:
    return struct.pack("<H40si6f", 0, name, parent, 0, 0, 0, *t)


def point(name: bytes, joint_index: int = -1) -> bytes:
    return struct.pack("<H40sii6f", 0, name, 7, joint_index, 0, 0, 0, 1, 2, 3)


def influence(obj: int, index: int, joint_index: int, kind: int, weight: int) -> bytes:
    return struct.pack("<BIIBb", obj, index, joint_index, kind, weight)


def skeletal(name: bytes, frames: list[list[tuple[int, int, tuple[float, ...]]]],
             fps: float = 30.0, flags: int = 0) -> bytes:
    out = struct.pack("<H", flags) + name + b"\0" + struct.pack("<fI", fps, len(frames))
    for keys in frames:
        out += struct.pack("<I", len(keys))
        for j, kind, value in keys:
            out += struct.pack("<IB3f", j, kind, *value)
    return out


def frame_anim(name: bytes, frames: int, coords: list[float], fps: float = 10.0) -> bytes:
    return (struct.pack("<H", 0) + name + b"\0" + struct.pack("<fI", fps, frames)
            + struct.pack(f"<{len(coords)}f", *coords))


TRI_VERTS = type_b(0x0001, [vertex(0, 0, 0), vertex(1, 0, 0), vertex(0, 1, 0)])
ONE_TRI = type_b(0x0021, [triangle(0, 1, 2)])
TWO_JOINTS = type_b(0x0041, [joint(b"root", -1), joint(b"child", 0, (1, 2, 3))])


def outcome(data: bytes) -> str:
    """'ok' or the error class name; fails on anything but a deliberate MM3DError."""
    try:
        read_mm3d(data, report=Report())
    except MM3DError as exc:
        # A chained cause means the last-resort guard caught a crash: a reader bug.
        assert exc.__cause__ is None, f"wrapped crash: {exc!r} from {exc.__cause__!r}"
        assert isinstance(exc, FormatError)
        return type(exc).__name__
    return "ok"


def fails(data: bytes, error: type[MM3DError]) -> MM3DError:
    with pytest.raises(error) as info:
        read_mm3d(data, report=Report())
    assert info.value.__cause__ is None
    return info.value


# -- truncation ----------------------------------------------------------------------


def _entries(data: bytes) -> list[tuple[int, int, int]]:
    n = data[11]
    return [(12 + 6 * i, *struct.unpack_from("<HI", data, 12 + 6 * i)) for i in range(n)]


def _cut_with_table(data: bytes, n: int) -> bytes:
    """The first ``n`` bytes with the table patched to match (offsets clipped to n, EOF
    = n), so that sections cut short must be caught by the section decoders."""
    out = bytearray(data[:n])
    if n < 12 or n < 12 + 6 * data[11]:
        return bytes(out)
    for at, type_word, offset in _entries(data):
        if type_word & 0x3FFF == 0x3FFF or offset > n:
            struct.pack_into("<I", out, at + 2, n if type_word & 0x3FFF == 0x3FFF
                             else min(offset, n))
    return bytes(out)


def test_truncated_at_every_byte() -> None:
    data = shared_sample("mm3d_model_equal_test").read_bytes()
    assert len(data) == 15089
    start = time.perf_counter()
    results = {outcome(data[:n]) for n in range(len(data))}
    assert "ok" not in results  # the EOF entry no longer matches: always refused
    assert results <= {"BadMagicError", "TruncatedError", "CorruptDataError"}
    assert outcome(data) == "ok"
    assert time.perf_counter() - start < 20


@pytest.mark.slow
def test_truncated_with_patched_table() -> None:
    """Cut with a consistent table (every 5th byte and around every section start):
    the section decoders themselves must notice."""
    data = shared_sample("mm3d_model_equal_test").read_bytes()
    cuts = set(range(0, len(data), 5))
    cuts |= {off + d for _, _, off in _entries(data) for d in range(-3, 14)}
    seen: dict[str, int] = {}
    for n in sorted(c for c in cuts if 0 <= c <= len(data)):
        seen.setdefault(outcome(_cut_with_table(data, n)), n)
    assert "TruncatedError" in seen
    assert set(seen) <= {"ok", "BadMagicError", "TruncatedError", "CorruptDataError"}


@pytest.mark.parametrize("folder", sorted(SAMPLE_FILES))
def test_truncated_at_section_boundaries(folder: str) -> None:
    data = shared_sample(folder).read_bytes()
    cuts = {n + d for _, _, off in _entries(data) for n in (off, off + 6, off + 10)
            for d in (-1, 0, 1)}
    for n in sorted(c for c in cuts if 0 <= c < len(data)):
        assert outcome(data[:n]) != "ok"
        outcome(_cut_with_table(data, n))


# -- header and table ----------------------------------------------------------------


def test_wrong_magic_and_short_files() -> None:
    good = build(TRI_VERTS)
    fails(b"NOTMM3D!" + good[8:], BadMagicError)
    fails(b"", BadMagicError)
    fails(b"hello", BadMagicError)
    fails(good[:10], TruncatedError)  # the magic matches but the header is cut


def test_errors_name_file_section_and_offset(tmp_path: Path) -> None:
    code, body = TRI_VERTS
    bad = build((code, body[:2] + struct.pack("<I", 9) + body[6:]))
    path = tmp_path / "broken.mm3d"
    path.write_bytes(bad)
    with pytest.raises(TruncatedError) as info:
        mm3d2x.read(path)
    err = info.value
    assert (err.file, err.section, err.offset) == (str(path), "vertices", 34)
    assert str(err).startswith(f"{path}, section vertices, offset 34: ")


@pytest.mark.parametrize("version", [(1, 7), (2, 2), (3, 0), (0, 1)])
def test_mm3d2020_unknown_version(version: tuple[int, int]) -> None:
    # The MM3D2020 magic exists only as 2.0 and 2.1; its writer rejects the rest.
    err = fails(build(TRI_VERTS, magic=b"MM3D2020", version=version),
                UnsupportedVersionError)
    assert f"MM3D2020 version {version[0]}.{version[1]}" in str(err)
    assert (err.section, err.offset) == ("header", 8)


@pytest.mark.parametrize("major", [0, 2, 255])
def test_major_version(major: int) -> None:
    fails(build(TRI_VERTS, version=(major, 7)), UnsupportedVersionError)


def test_minor_version_newer_warns() -> None:
    scene, report = read(build(TRI_VERTS, version=(1, 9)))
    assert report.has("version-newer") and scene.vertex_count == 3
    _, report = read(build(TRI_VERTS, version=(1, 0)))
    assert report.warnings == []


def test_offset_past_eof() -> None:
    data = bytearray(build(TRI_VERTS, ONE_TRI))
    struct.pack_into("<I", data, 12 + 6 + 2, len(data) + 1)
    struct.pack_into("<I", data, 12 + 12 + 2, len(data) + 1)
    err = fails(bytes(data), TruncatedError)
    assert err.section == "offset table" and err.offset == 18


def test_descending_offsets() -> None:
    data = bytearray(build(TRI_VERTS, ONE_TRI))
    triangles_at = struct.unpack_from("<I", data, 12 + 6 + 2)[0]
    struct.pack_into("<I", data, 12 + 2, triangles_at + 1)  # vertices listed after it
    err = fails(bytes(data), CorruptDataError)
    assert err.offset == 18 and "must not decrease" in str(err)


def test_offset_inside_table() -> None:
    data = bytearray(build(TRI_VERTS))
    struct.pack_into("<I", data, 12 + 2, 12)
    fails(bytes(data), CorruptDataError)


def test_eof_entry_mismatch_and_missing() -> None:
    data = build(TRI_VERTS)
    fails(data + b"\0", CorruptDataError)  # file longer than the table says
    fails(data[:-1], TruncatedError)  # EOF entry now past the end
    scene, report = read(build(TRI_VERTS, eof=False))
    assert scene.vertex_count == 3 and report.has("eof-entry-missing")


def test_overlapping_sections() -> None:
    """Vertices claim more records than fit before the triangles' offset."""
    code, body = TRI_VERTS
    body = body[:2] + struct.pack("<I", 4) + body[6:]
    err = fails(build((code, body), ONE_TRI), TruncatedError)
    assert err.section == "vertices"
    assert "vertices" in str(err) and str(err.offset) in str(err)


def test_duplicate_sections_first_wins() -> None:
    other = type_b(0x0001, [vertex(9, 9, 9)])
    scene, report = read(build(TRI_VERTS, other))
    assert scene.vertex_count == 3 and report.has("section-duplicate")


def test_unknown_section_kept_and_dirty_bit() -> None:
    blob = b"\x01\x02\x03\x04private"
    code, body = TRI_VERTS
    scene, report = read(build((0x2001, blob), (code | 0x4000, body), (0x8026, b"\0" * 10),
                               (0x2002, b"tail")))
    raw = scene.editor.unknown_sections
    assert [(r.type_word, r.data) for r in raw] == [(0x2001, blob), (0x2002, b"tail")]
    assert scene.vertex_count == 3 and report.has("section-dirty")
    # An unknown entry last in the table keeps 0 bytes (no EOF entry after it).
    scene, _ = read(build(TRI_VERTS, (0x2003, b"xyz"), eof=False))
    assert [(r.type_word, r.data) for r in scene.editor.unknown_sections] == [(0x2003, b"")]


def test_uniform_bit_decides_layout() -> None:
    """Vertices stored as Type A (a size before each record) still decode."""
    recs = [vertex(1, 2, 3), vertex(4, 5, 6)]
    scene, _ = read(build(type_a(0x0001, recs)))
    assert scene.positions.tolist() == [[1, 2, 3], [4, 5, 6]]
    grown = [r + b"ext" for r in recs]
    scene, report = read(build(type_a(0x0001, grown)))
    assert scene.positions.tolist() == [[1, 2, 3], [4, 5, 6]]
    assert report.has("element-size-larger")


def test_uniform_bit_on_a_variable_section() -> None:
    """Meta stored as Type B: one size for every element, no size words; each element
    is read by its fields and the rest up to the common size skipped."""
    elements = [b"a\0b\0", b"key\0value\0"]
    size = 12
    body = struct.pack("<HII", 0, 2, size) + b"".join(e.ljust(size, b"\0") for e in elements)
    scene, _ = read(build((0x8000 | 0x1001, body)))
    assert scene.metadata == [("a", "b"), ("key", "value")]
    body = struct.pack("<HII", 0, 2, 4) + b"".join(elements)
    fails(build((0x8000 | 0x1001, body)), CorruptDataError)


def test_point_influences_summing_to_zero_warn() -> None:
    pts = type_b(0x0061, [point(b"p")])
    infl = type_b(0x0146, [influence(2, 0, 0, 0, 50), influence(2, 0, 1, 0, -50)])
    scene, report = read(build(TRI_VERTS, TWO_JOINTS, pts, infl))
    assert scene.point_influences.weights[0, :2].tolist() == [0.5, -0.5]
    assert report.has("point-influence-sum-nonpositive")


def test_element_size_larger_skipped_smaller_refused() -> None:
    recs = [vertex(1, 2, 3) + b"\xAA\xBB", vertex(4, 5, 6) + b"\xCC\xDD"]
    scene, report = read(build(type_b(0x0001, recs)))
    assert scene.positions.tolist() == [[1, 2, 3], [4, 5, 6]]
    assert report.has("element-size-larger")
    fails(build(type_b(0x0001, [vertex(1, 2, 3)[:12]], size=12)), CorruptDataError)
    # Type A element whose size is smaller than its fields.
    meta = b"key\0value\0"
    fails(build(type_a(0x1001, [meta], sizes=[5])), CorruptDataError)
    scene, report = read(build(type_a(0x1001, [meta + b"more", b"k2\0v2\0"])))
    assert scene.metadata == [("key", "value"), ("k2", "v2")]


# -- hostile counts ------------------------------------------------------------------


HOSTILE = {
    "vertices": type_b(0x0001, [vertex(0, 0, 0)], count=U32_MAX),
    "triangles": type_b(0x0021, [triangle(0, 0, 0)], count=U32_MAX),
    "texcoords": type_b(0x0121, [b"\0" * 30], count=U32_MAX),
    "type-a count": type_a(0x0101, [group(b"g", [])], count=U32_MAX),
    "group triangles": (0x0101, struct.pack("<HII", 0, 1, 64) + struct.pack("<H", 0)
                        + b"g\0" + struct.pack("<I", U32_MAX) + b"\0" * 50),
    "skeletal frames": type_a(0x0301, [struct.pack("<H", 0) + b"a\0"
                                       + struct.pack("<fI", 30, U32_MAX) + b"\0" * 40]),
    "keyframes": type_a(0x0301, [struct.pack("<H", 0) + b"a\0" + struct.pack("<fII", 30, 1,
                                                                             U32_MAX)]),
    "frame anim frames": type_a(0x0321, [struct.pack("<H", 0) + b"a\0"
                                         + struct.pack("<fI", 10, U32_MAX) + b"\0" * 36]),
    "frame points": type_a(0x0326, [struct.pack("<HII", 0, 0, U32_MAX)]),
    "string": type_a(0x1001, [b"k" * 5000]),
    "path": type_a(0x0142, [b"\0\0" + b"p" * 5000]),
    "influences": type_b(0x0146, [influence(0, 0, 0, 0, 100)], count=U32_MAX),
    "uniform size": (0x8001, struct.pack("<HII", 0, 2, U32_MAX) + b"\0" * 28),
}


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_hostile_counts_fail_fast(case: str) -> None:
    sections = [TRI_VERTS, TWO_JOINTS] if case in ("frame anim frames", "frame points") \
        else []
    data = build(*sections, HOSTILE[case]) if case not in ("vertices", "triangles") \
        else build(HOSTILE[case])
    if case == "frame points":
        data = build(TRI_VERTS, type_b(0x0061, [point(b"p")]), HOSTILE[case])
    tracemalloc.start()
    start = time.perf_counter()
    try:
        result = outcome(data)
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    assert result in ("TruncatedError", "CorruptDataError")
    assert peak < 3 * 1024 * 1024, peak
    assert time.perf_counter() - start < 1.0


def test_four_billion_vertices_in_a_kilobyte() -> None:
    data = build(type_b(0x0001, [vertex(0, 0, 0)] * 70, count=U32_MAX))
    assert len(data) < 1100
    tracemalloc.start()
    try:
        err = fails(data, TruncatedError)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 1024 * 1024
    assert err.section == "vertices" and "4294967295" in str(err)


def test_many_empty_frames_stay_compact() -> None:
    """100 000 frames without keys (400 KB): decoded in bounded memory and time."""
    frames = 100_000
    body = (struct.pack("<H", 0) + b"a\0" + struct.pack("<fI", 30, frames)
            + b"\0" * (4 * frames))
    data = build(TWO_JOINTS, type_a(0x0301, [body]))
    tracemalloc.start()
    start = time.perf_counter()
    try:
        scene, _ = read(data)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert scene.skeletal_clips[0].frame_count == frames and scene.skeletal_clips[0].keys == {}
    assert peak < 4 * len(data)
    assert time.perf_counter() - start < 2.0


# -- indices -------------------------------------------------------------------------


def test_triangle_vertex_out_of_range() -> None:
    err = fails(build(TRI_VERTS, type_b(0x0021, [triangle(0, 1, 2), triangle(0, 3, 1)])),
                CorruptDataError)
    assert err.section == "triangles" and err.offset == 12 + 18 + (10 + 3 * 14) + 10 + 14


def test_group_triangle_and_material_out_of_range() -> None:
    fails(build(TRI_VERTS, ONE_TRI, type_a(0x0101, [group(b"g", [0, 1])])), CorruptDataError)
    fails(build(TRI_VERTS, ONE_TRI, type_a(0x0101, [group(b"g", [0], material=0)])),
          CorruptDataError)
    scene, report = read(build(TRI_VERTS, ONE_TRI,
                               type_a(0x0101, [group(b"g", [0, 0], material=0)]),
                               type_a(0x0161, [material(b"m")])))
    assert scene.groups[0].triangles.tolist() == [0] and scene.groups[0].material == 0
    assert report.has("group-duplicate-triangle")
    scene, _ = read(build(TRI_VERTS, ONE_TRI, type_a(0x0101, [group(b"g", [0])])))
    assert scene.groups[0].material is None
    assert scene.groups[0].smooth_angle == 89  # no smoothness-angle record


def test_joint_parents() -> None:
    fails(build(type_b(0x0041, [joint(b"a", -1), joint(b"b", 2)])), CorruptDataError)
    # Stored big-endian by an old program: the swapped value is valid, so it is used.
    swapped = struct.unpack("<i", struct.pack(">i", 0))[0]
    assert swapped == 0
    big_endian_one = struct.unpack("<i", struct.pack(">i", 1))[0]
    scene, report = read(build(type_b(0x0041, [joint(b"a", -1), joint(b"b", 0),
                                                joint(b"c", big_endian_one)])))
    assert [j.parent for j in scene.joints] == [-1, 0, 1]
    assert report.has("joint-parent-byteswapped")
    scene, report = read(build(type_b(0x0041, [joint(b"a", 1), joint(b"b", -1)])))
    assert [j.parent for j in scene.joints] == [1, -1] and report.has("joint-parent-forward")
    assert scene.joints[1].name == "b"


def test_joint_name_is_cut_at_39_bytes() -> None:
    scene, _ = read(build(type_b(0x0041, [joint(b"J" * 40, -1)])))
    assert scene.joints[0].name == "J" * 39
    # A two-byte character split by the 39-byte limit is dropped whole.
    name = b"J" * 38 + "é".encode()
    scene, report = read(build(type_b(0x0041, [joint(name, -1)])))
    assert scene.joints[0].name == "J" * 38 and report.warnings == []


def test_joint_vertices_used_only_without_weighted_influences() -> None:
    jv = type_b(0x0046, [struct.pack("<Ii", 0, 1), struct.pack("<Ii", 2, 0),
                         struct.pack("<Ii", 2, 1)])
    scene, _ = read(build(TRI_VERTS, TWO_JOINTS, jv))
    vi = scene.vertex_influences
    assert vi.joints.tolist() == [[1, -1, -1, -1], [-1] * 4, [0, 1, -1, -1]]
    assert vi.weights[2, :2].tolist() == [1.0, 1.0]
    assert (vi.kinds[vi.joints >= 0] == InfluenceKind.CUSTOM).all()
    fails(build(TRI_VERTS, TWO_JOINTS, type_b(0x0046, [struct.pack("<Ii", 3, 0)])),
          CorruptDataError)
    weighted = type_b(0x0146, [influence(0, 1, 0, 0, 50)])
    scene, _ = read(build(TRI_VERTS, TWO_JOINTS, jv, weighted))
    assert scene.vertex_influences.joints.tolist() == [[-1] * 4, [0, -1, -1, -1], [-1] * 4]


def test_point_joint_out_of_range_keeps_point() -> None:
    pts = type_b(0x0061, [point(b"p0", 5), point(b"p1", -1)])
    infl = type_b(0x0146, [influence(2, 1, 1, 0, 100)])
    scene, report = read(build(TRI_VERTS, TWO_JOINTS, pts, infl))
    assert [p.name for p in scene.points] == ["p0", "p1"]
    assert report.has("point-joint-out-of-range")
    assert scene.editor.point_joint_indices.tolist() == [5, -1]
    assert scene.editor.point_types.tolist() == [7, 7]
    assert scene.point_influences.joints.tolist() == [[-1] * 4, [1, -1, -1, -1]]
    assert scene.points[1].position.tolist() == [1, 2, 3]


# -- influence resolution (spec §6.1) ------------------------------------------------


def _weights(records: list[bytes]) -> tuple[Scene, Report]:
    joints = type_b(0x0041, [joint(b"j%d" % i, -1) for i in range(6)])
    return read(build(TRI_VERTS, joints, type_b(0x0146, records)))


def test_remainder_rule_is_order_dependent() -> None:
    rem, custom = 2, 0
    scene, _ = _weights([influence(0, 0, 0, rem, 50), influence(0, 0, 1, custom, 30),
                         influence(0, 1, 1, custom, 30), influence(0, 1, 0, rem, 50),
                         influence(0, 2, 0, rem, 50), influence(0, 2, 1, custom, 100)])
    w = scene.vertex_influences.weights
    assert w[0, :2] == pytest.approx([0.7, 0.3])  # remainder = 1 - 0.3
    assert w[1, :2] == pytest.approx([0.3, 0.7])
    # Others reach 100 %: the remainder keeps its previous result (1.0 from its own add).
    assert w[2, :2] == pytest.approx([1.0, 1.0])
    scene, _ = _weights([influence(0, 0, 1, custom, 100), influence(0, 0, 0, rem, 50)])
    # Others already at 100 % before the remainder arrives: it keeps its stored 50 %.
    assert scene.vertex_influences.weights[0, :2] == pytest.approx([1.0, 0.5])
    scene, _ = _weights([influence(0, 0, 0, rem, 10), influence(0, 0, 1, rem, 10),
                         influence(0, 0, 2, custom, 40)])
    assert scene.vertex_influences.weights[0, :3] == pytest.approx([0.3, 0.3, 0.4])
    # The scan stops once nothing remains: 1 - 1.2 < 0, so the later -0.5 is never seen.
    scene, _ = _weights([influence(0, 0, 0, custom, 120), influence(0, 0, 1, custom, -50),
                         influence(0, 0, 2, rem, 20)])
    assert scene.vertex_influences.weights[0, :3] == pytest.approx([1.2, -0.5, 0.2])


@pytest.mark.external
def test_remainder_rule_matches_the_program(tmp_path: Path) -> None:
    """The same cases through the real program: its IQE export lists each vertex's
    positive weights divided by the sum of all its weights."""
    exe = mm3d_program()
    rem, custom = 2, 0
    cases = [
        [(0, rem, 50), (1, custom, 30)],
        [(1, custom, 30), (0, rem, 50)],
        [(0, rem, 50), (1, custom, 100)],
        [(1, custom, 100), (0, rem, 50)],
        [(0, rem, 10), (1, rem, 10), (2, custom, 40)],
        [(0, custom, 120), (1, custom, -50), (2, rem, 20)],
        [(0, 1, 40), (1, rem, 0), (2, 7, 30), (1, custom, 10), (2, rem, 5)],
    ]
    records = [influence(0, v, j, k, w) for v, case in enumerate(cases) for j, k, w in case]
    n = len(cases)
    # One triangle per vertex, each vertex at its own place so the export can be matched.
    data = build(type_b(0x0001, [vertex(v, v * v, 0) for v in range(n)]),
                 type_b(0x0021, [triangle(v, v, v) for v in range(n)]),
                 type_a(0x0101, [group(b"g", list(range(n)), material=0)]),
                 type_a(0x0161, [material(b"m")]),
                 type_b(0x0041, [joint(b"a", -1), joint(b"b", 0), joint(b"c", 1)]),
                 type_b(0x0146, records))
    model = tmp_path / "rem.mm3d"
    model.write_bytes(data)
    subprocess.run([exe, "--convert", "iqe", str(model)], check=True, timeout=120,
                   capture_output=True, env={**os.environ, "QT_QPA_PLATFORM": "offscreen"})
    blends = []
    for line in (tmp_path / "rem.iqe").read_text().splitlines():
        parts = line.split()
        if parts[:1] == ["vp"]:
            blends.append({"pos": [float(x) for x in parts[1:4]]})
        elif parts[:1] == ["vb"]:
            blends[-1].update({int(j): float(w) for j, w in zip(parts[1::2], parts[2::2],
                                                               strict=True)})
    scene, _ = read(data)
    vi = scene.vertex_influences
    seen = set()
    for blend in blends:
        v = int(round(blend.pop("pos")[1]))  # Y-up x becomes the exported y
        seen.add(v)
        used = vi.joints[v] >= 0
        total = vi.weights[v][used].sum()
        mine = {int(j): w / total for j, w in zip(vi.joints[v][used], vi.weights[v][used],
                                                  strict=True) if w > 0}
        assert mine.keys() == blend.keys(), (v, blend)
        assert all(abs(mine[j] - blend[j]) < 1e-6 for j in mine), (v, mine, blend)
    assert seen == set(range(n))


def test_four_influence_limit_and_overwrite() -> None:
    recs = [influence(0, 0, j, 0, 10 + j) for j in range(5)] + [influence(0, 0, 2, 1, 77)]
    scene, report = _weights(recs + [influence(0, 1, 3, 9, -20)])
    vi = scene.vertex_influences
    assert vi.joints[0].tolist() == [0, 1, 2, 3]
    assert vi.weights[0].tolist() == pytest.approx([0.10, 0.11, 0.77, 0.13])
    assert vi.kinds[0].tolist() == [0, 0, 1, 0]
    assert report.has("influence-limit")
    # Kind 9 → custom; byte 0xEC → -20 %.
    assert vi.joints[1, 0] == 3 and vi.kinds[1, 0] == 0 and vi.weights[1, 0] == -0.2


def test_influence_records_out_of_range_ignored() -> None:
    scene, report = _weights([influence(0, 3, 0, 0, 50), influence(0, 0, 6, 0, 50),
                              influence(1, 0, 0, 0, 50), influence(0, 0, 5, 0, 50)])
    assert scene.vertex_influences.joints[0].tolist() == [5, -1, -1, -1]
    assert report.has("influence-out-of-range") and report.has("influence-object-unknown")


# -- values --------------------------------------------------------------------------


@pytest.mark.filterwarnings("error")
def test_nan_floats_are_accepted() -> None:
    nan = float("nan")
    signalling = struct.pack("<H", 0) + struct.pack("<I", 0x7F800001) + struct.pack("<2f", 1, 2)
    scene, _ = read(build(type_b(0x0001, [vertex(nan, math.inf, 1), signalling])))
    assert math.isnan(scene.positions[0, 0]) and scene.positions[0, 1] == math.inf
    assert math.isnan(scene.positions[1, 0]) and scene.positions[1, 1:].tolist() == [1, 2]


def test_invalid_utf8_names_fall_back_to_cp1252() -> None:
    scene, report = read(build(TRI_VERTS, ONE_TRI,
                               type_a(0x0101, [group(b"caf\xe9", [0]), group(b"\x93q\x94", [])]),
                               type_a(0x1001, [b"k\x81\0v\0"])))
    assert [g.name for g in scene.groups] == ["café", "\u201cq\u201d"]
    assert scene.metadata == [("k\x81", "v")]
    # One warning per section, in processing order (meta is read before groups).
    assert [e.section for e in report if e.code == "text-not-utf8"] == ["meta", "groups"]
    scene, report = read(build(type_a(0x1001, ["ключ".encode() + b"\0\xe2\x9c\x93\0"])))
    assert scene.metadata == [("ключ", "✓")] and not report.has("text-not-utf8")


def test_long_string_without_nul() -> None:
    fails(build(type_a(0x1001, [b"k" * 1024 + b"\0v\0"])), CorruptDataError)
    scene, _ = read(build(type_a(0x1001, [b"k" * 1023 + b"\0v\0"])))
    assert scene.metadata == [("k" * 1023, "v")]
    fails(build(type_a(0x1001, [b"key-without-end"])), TruncatedError)


def test_texcoords_out_of_range_and_repeated() -> None:
    def tc(tri: int, s: float) -> bytes:
        return struct.pack("<HI6f", 0, tri, s, s, s, 0.5, 0.5, 0.5)
    tris = type_b(0x0021, [triangle(0, 1, 2), triangle(2, 1, 0)])
    scene, report = read(build(TRI_VERTS, tris, type_b(0x0121, [tc(0, 0.1), tc(7, 0.2),
                                                                tc(0, 0.3)])))
    assert scene.uvs[0, :, 0].tolist() == pytest.approx([0.3] * 3)
    assert scene.uvs[1].tolist() == [[0, 1], [0, 0], [1, 0]]
    assert report.has("texcoord-triangle-missing")


def test_materials_types_and_texture_indices() -> None:
    textures = type_a(0x0142, [b"\0\0a.png\0"])
    mats = type_a(0x0161, [material(b"tex", 0 | 0x10, 0), material(b"bad", 0 | 0x20, 3),
                           material(b"odd", 5, 0), material(b"col", 13, 9)])
    scene, report = read(build(textures, mats))
    t, bad, odd, col = scene.materials
    assert (t.shading, t.texture, t.clamp_s, t.clamp_t) == (MaterialShading.TEXTURED, 0,
                                                            True, False)
    assert (bad.shading, bad.texture, bad.clamp_t) == (MaterialShading.TEXTURED, None, True)
    assert odd.shading == MaterialShading.BLANK and col.shading == MaterialShading.COLOR
    assert scene.editor.material_texture_indices.tolist() == [0, 3, 0, 9]
    assert report.has("texture-index-out-of-range") and report.has("material-type-unknown")
    assert report.has("texture-missing")
    assert scene.textures[0].path == "a.png" and scene.textures[0].resolved is None


def test_smoothness_angles() -> None:
    grp = type_a(0x0101, [group(b"a", []), group(b"b", [])])
    angles = type_b(0x0106, [struct.pack("<IB", 1, 200), struct.pack("<IB", 5, 10),
                             struct.pack("<IB", 0, 30), struct.pack("<IB", 0, 40)])
    scene, report = read(build(grp, angles))
    assert [g.smooth_angle for g in scene.groups] == [40, 180]
    assert report.has("smooth-angle-clamped") and report.has("smooth-angle-group-missing")


def test_keyframes() -> None:
    clip = skeletal(b"walk", [[(1, 0, (1, 1, 1)), (0, 1, (2, 2, 2)), (5, 0, (9, 9, 9))],
                              [(1, 2, (3, 3, 3))],
                              [(1, 0, (4, 4, 4)), (1, 0, (5, 5, 5))]], fps=-1, flags=1)
    scene, report = read(build(TWO_JOINTS, type_a(0x0301, [clip])))
    (c,) = scene.skeletal_clips
    assert (c.name, c.fps, c.frame_count, c.loop) == ("walk", -1.0, 3, True)
    assert sorted(c.keys) == [0, 1]
    assert c.keys[0].translation.frames.tolist() == [0] and len(c.keys[0].rotation) == 0
    assert c.keys[1].rotation.frames.tolist() == [0, 2]
    assert c.keys[1].rotation.values.tolist() == [[1, 1, 1], [5, 5, 5]]  # last wins
    assert c.keys[1].translation.frames.tolist() == [1]  # kind 2 = translation
    assert report.has("keyframe-joint-out-of-range")


def test_frame_animations() -> None:
    coords = [float(i) for i in range(18)]
    scene, _ = read(build(TRI_VERTS, type_a(0x0321, [frame_anim(b"f", 2, coords)])))
    (clip,) = scene.frame_clips
    assert clip.positions.shape == (2, 3, 3) and clip.positions[1, 2].tolist() == [15, 16, 17]
    # Pre-1.3.7 writers declared 4 bytes per frame too many: read in sequence.
    elements = [frame_anim(b"f", 2, coords), frame_anim(b"g", 1, coords[:9])]
    old = type_a(0x0321, elements, sizes=[len(elements[0]) + 8, len(elements[1]) + 4])
    scene, report = read(build(TRI_VERTS, old))
    assert [c.name for c in scene.frame_clips] == ["f", "g"]
    assert not report.has("element-size-larger")
    # Data past the section: an error, not garbage.
    fails(build(TRI_VERTS, type_a(0x0321, [frame_anim(b"f", 3, coords)])), TruncatedError)
    # Frames without vertices: accepted without positions.
    scene, report = read(build(type_a(0x0321, [frame_anim(b"f", 4, [])])))
    assert scene.frame_clips[0].positions.shape == (4, 0, 3)
    assert report.has("frame-animation-no-vertices")


def test_frame_animation_points() -> None:
    pts = type_b(0x0061, [point(b"tag")])
    anim = type_a(0x0321, [frame_anim(b"f", 3, [0.0] * 27)])
    pose = struct.pack("<6f", 0.1, 0.2, 0.3, 7, 8, 9)
    fap = type_a(0x0326, [struct.pack("<HII", 0, 0, 1) + pose,
                          struct.pack("<HII", 0, 4, 1) + pose])
    scene, report = read(build(TRI_VERTS, pts, anim, fap))
    clip = scene.frame_clips[0]
    assert clip.point_positions[:, 0].tolist() == [[7, 8, 9], [1, 2, 3], [1, 2, 3]]
    assert clip.point_rotations[0, 0] == pytest.approx([0.1, 0.2, 0.3])
    assert report.has("frame-points-animation-missing")


def test_canvas_view_out_of_range_and_replacement() -> None:
    def bg(view: int, path: bytes) -> bytes:
        return struct.pack("<HBffff", 0, view, 30, 0, 0, 0) + path + b"\0"
    scene, report = read(build(type_a(0x0191, [bg(1, b"a"), bg(7, b"b"), bg(1, b"c")])))
    assert [(b.view, b.path) for b in scene.editor.canvas_backgrounds] == [(1, "c")]
    assert report.has("background-view-invalid")


def test_projection_triangles() -> None:
    proj = type_b(0x0168, [struct.pack("<H40si13f", 0, b"P" * 40, 2, *[0] * 9, 0, 0, 1, 1)])
    tris = type_b(0x0021, [triangle(0, 1, 2)] * 3)
    entries = type_a(0x016C, [struct.pack("<iI3I", 0, 3, 0, 2, 9),
                              struct.pack("<iI1I", -5, 1, 2), struct.pack("<iI", 3, 0)])
    scene, report = read(build(TRI_VERTS, tris, proj, entries))
    assert scene.editor.projections[0].name == "P" * 40  # all 40 bytes may be used
    assert scene.editor.triangle_projections.tolist() == [0, -1, -1]
    assert report.has("projection-index-out-of-range")


# -- fuzzing -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def seed() -> bytes:
    return shared_sample("mm3d_model_equal_test").read_bytes()


@pytest.mark.filterwarnings("error")
@settings(max_examples=300, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.integers(0, 15088), st.integers(0, 255)), min_size=1,
                max_size=8),
       st.lists(st.tuples(st.integers(12, 12 + 6 * 19 - 1), st.integers(0, 255)),
                max_size=2))
def test_random_mutations(seed: bytes, data_edits: list[tuple[int, int]],
                          table_edits: list[tuple[int, int]]) -> None:
    data = bytearray(seed)
    for at, value in data_edits + table_edits:
        data[at] = value
    outcome(bytes(data))


@pytest.mark.filterwarnings("error")
@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=64), st.integers(0, 15089))
def test_random_splices(seed: bytes, noise: bytes, at: int) -> None:
    outcome(seed[:at] + noise + seed[at + len(noise):])
    outcome(_cut_with_table(seed, at) + noise)


def test_all_samples_decode_without_warnings_but_the_known_ones() -> None:
    # The samples' MANIFESTs: model_equal_test counts 3 textures and holds none (an
    # old writer's bug); spider's last texture path carries stray characters from the
    # program's MTL reader, so no file beside the model has that name.
    expected = {"mm3d_model_equal_test": ["texture-count-overstated"],
                "obj_spider": ["texture-missing"]}
    for folder in SAMPLE_FILES:
        path = shared_sample(folder)
        report = Report()
        scene = read_mm3d(path, report=report)
        assert [e.code for e in report.warnings] == expected.get(folder, []), folder
        missing = [t.path for t in scene.textures if t.resolved is None]
        assert missing == ([".\\engineflare1.jpg0000"] if folder == "obj_spider" else []), folder
        assert not (path.parent / "engineflare1.jpg0000").exists()
        # From bytes there is no folder to look in: every texture is reported missing.
        _, from_bytes = read(path.read_bytes())
        assert [e.code for e in from_bytes.warnings if e.code != "texture-count-overstated"] \
            == ["texture-missing"] * len(scene.textures), folder
