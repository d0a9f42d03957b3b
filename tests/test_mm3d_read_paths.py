"""The MM3D reader's shortcuts give what its general paths give: a file read from disk
(sections the decoder never looks at left unread) decodes exactly as its bytes do, the
program's influence layout resolves as the general replay resolves it, and in-order
texture coordinates land as reordered ones do."""

from __future__ import annotations

import os
import pickle
import struct
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED, SHARED_SAMPLES

from mm3d2x.arrays import HUGE_PAGE, empty_in_huge_pages, widened
from mm3d2x.confine import read_regular_buffer
from mm3d2x.mm3d import layout as L
from mm3d2x.mm3d.read.influences import _plain_vertex_records, resolve
from mm3d2x.mm3d.read.reader import read_mm3d
from mm3d2x.mm3d.read.stream import ReadContext
from mm3d2x.mm3d.write.writer import write_mm3d
from mm3d2x.report import Report
from mm3d2x.scene import Group, Influences, Joint, Scene

SAMPLE_MODELS = sorted((SHARED_SAMPLES).glob("*/*.mm3d")) + sorted(
    (SHARED / "samples-mm3d2020").glob("*/*.mm3d"))


def _decoded(source: Path | bytes, base_dir: Path) -> tuple[bytes, list[str]]:
    """The scene (pickled, name and path as for a file) and the report of one read."""
    report = Report(file="model")
    scene = read_mm3d(source, base_dir=base_dir, report=report)
    scene.name, scene.source.path = "model", None
    return pickle.dumps(scene), [str(e) for e in report.entries]


def test_there_are_samples() -> None:
    assert len(SAMPLE_MODELS) >= 14, SAMPLE_MODELS


@pytest.mark.parametrize("path", SAMPLE_MODELS, ids=lambda p: p.parent.name + "/" + p.name)
def test_a_sample_read_from_disk_decodes_as_its_bytes(path: Path) -> None:
    assert _decoded(path, path.parent) == _decoded(path.read_bytes(), path.parent)


def _sections(data: bytes) -> dict[int, tuple[int, int]]:
    count = data[11]
    entries = [struct.unpack_from("<HI", data, L.HEADER_SIZE + L.TABLE_ENTRY_SIZE * i)
               for i in range(count)]
    ends = [offset for _, offset in entries[1:]] + [len(data)]
    return {word & L.CODE_MASK: (offset, end)
            for (word, offset), end in zip(entries, ends, strict=True)}


def _rigged_scene() -> Scene:
    side = 12
    xs, zs = np.meshgrid(np.arange(side, dtype=float), np.arange(side, dtype=float))
    positions = np.stack([xs.ravel(), np.zeros(side * side), zs.ravel()], axis=1)
    idx = np.arange(side * side).reshape(side, side)
    a, b, c = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    tris = np.stack([a, b, c], axis=1)
    scene = Scene(positions=positions, triangles=tris)
    scene.uvs = np.random.default_rng(3).random((len(tris), 3, 2))
    scene.groups = [Group("all", np.arange(len(tris)))]
    scene.joints = [Joint("root"), Joint("tip", parent=0, translation=np.array([5.0, 0, 0]))]
    infl = Influences.empty(len(positions))
    infl.joints[:, 0] = 0
    infl.weights[:, 0] = 1.0
    infl.joints[::2, 1] = 1
    infl.weights[::2, 1] = 0.5
    scene.vertex_influences = infl
    return scene


def test_bodies_the_decoder_skips_are_never_looked_at(tmp_path: Path) -> None:
    """Garbage in the bodies of the triangle normals (never read by the program) and of
    the joint vertices (superseded by weighted influences) changes nothing, whether the
    file is read from disk (those bodies left unread) or given as bytes."""
    path = tmp_path / "rig.mm3d"
    write_mm3d(_rigged_scene(), path)
    clean = path.read_bytes()
    sections = _sections(clean)
    assert {L.TRIANGLE_NORMALS, L.JOINT_VERTICES, L.WEIGHTED_INFLUENCES} <= set(sections)
    damaged = bytearray(clean)
    rng = np.random.default_rng(5)
    for code in (L.TRIANGLE_NORMALS, L.JOINT_VERTICES):
        start, end = sections[code]
        damaged[start + 10 : end] = rng.integers(0, 256, end - start - 10, np.uint8).tobytes()
    assert bytes(damaged) != clean
    (tmp_path / "damaged.mm3d").write_bytes(bytes(damaged))
    expected = _decoded(clean, tmp_path)
    assert _decoded(path, tmp_path) == expected
    assert _decoded(tmp_path / "damaged.mm3d", tmp_path) == expected
    assert _decoded(bytes(damaged), tmp_path) == expected


def test_a_sparse_read_holds_the_file_outside_the_ranges_left_unread(tmp_path: Path) -> None:
    data = np.random.default_rng(1).integers(0, 256, 10_000, np.uint8).tobytes()
    path = tmp_path / "f.bin"
    path.write_bytes(data)
    seen: list[bytes] = []

    def unread(head: memoryview) -> list[tuple[int, int]]:
        seen.append(bytes(head))
        return [(5000, 6000), (50, 120), (5500, 7000), (9990, 20_000), (3, 8)]

    got = bytes(read_regular_buffer(path, head=100, unread=unread))
    assert seen == [data[:100] + bytes(9_900)]  # the head, the rest still zero
    expected = bytearray(data)
    for a, b in ((100, 120), (5000, 7000), (9990, 10_000)):
        expected[a:b] = bytes(b - a)
    assert got == bytes(expected)
    assert bytes(read_regular_buffer(path)) == data


# -- influences: the program's layout against the general replay -------------------------

def _records(vertex: np.ndarray, joint: np.ndarray, kind: np.ndarray,
             weight: np.ndarray) -> np.ndarray:
    rec = np.zeros(vertex.size, L.INFLUENCE_DTYPE)
    rec["object"] = L.OBJECT_VERTEX
    rec["index"], rec["joint"], rec["kind"], rec["weight"] = vertex, joint, kind, weight
    return rec


def _general(rec: np.ndarray, vertex_count: int, joint_count: int) -> Influences:
    ctx = ReadContext(data=b"", file=None, report=Report())
    return resolve(ctx, vertex_count, joint_count, rec["index"].astype(np.int64),
                   rec["joint"].astype(np.int64), rec["kind"].astype(np.int64),
                   rec["weight"].astype(np.float64) / 100.0, "vertex", None)


def _layout(rng: np.random.Generator, vertex_count: int, joint_count: int,
            counts: np.ndarray) -> np.ndarray:
    vertex = np.repeat(np.arange(vertex_count), counts)
    joint = np.concatenate([rng.permutation(joint_count)[:k] for k in counts])
    return _records(vertex, joint, rng.integers(0, 2, vertex.size),
                    rng.integers(-128, 128, vertex.size))


@pytest.mark.parametrize("seed", range(6))
def test_the_programs_influence_layout_resolves_as_the_general_replay(seed: int) -> None:
    rng = np.random.default_rng(seed)
    vertex_count, joint_count = 300, 9
    for counts in (rng.integers(0, 5, vertex_count), np.full(vertex_count, 1 + seed % 4)):
        rec = _layout(rng, vertex_count, joint_count, counts)
        fast = _plain_vertex_records(rec, vertex_count, joint_count)
        assert fast is not None
        slow = _general(rec, vertex_count, joint_count)
        for name in ("joints", "kinds", "weights"):
            got, want = getattr(fast, name), getattr(slow, name)
            assert got.dtype == want.dtype and got.shape == want.shape
            assert got.tobytes() == want.tobytes(), name


def test_other_layouts_are_left_to_the_general_path() -> None:
    rng = np.random.default_rng(9)
    rec = _layout(rng, 50, 6, np.full(50, 2))
    assert _plain_vertex_records(rec, 50, 6) is not None
    cases = {
        "joint repeated": lambda r: r["joint"].__setitem__(1, r["joint"][0]),
        "descending": lambda r: r["index"].__setitem__(slice(None), r["index"][::-1].copy()),
        "remainder": lambda r: r["kind"].__setitem__(3, 2),
        "vertex past the end": lambda r: r["index"].__setitem__(-1, 50),
        "joint past the end": lambda r: r["joint"].__setitem__(0, 6),
        "point record": lambda r: r["object"].__setitem__(0, L.OBJECT_POINT),
    }
    for what, change in cases.items():
        bad = rec.copy()
        change(bad)
        assert _plain_vertex_records(bad, 50, 6) is None, what
    five = _layout(rng, 3, 6, np.array([1, 5, 2]))
    assert _plain_vertex_records(five, 3, 6) is None


# -- texture coordinates -----------------------------------------------------------------

def test_in_order_texture_coordinates_land_as_reordered_ones(tmp_path: Path) -> None:
    path = tmp_path / "uv.mm3d"
    write_mm3d(_rigged_scene(), path)
    data = bytearray(path.read_bytes())
    start, end = _sections(bytes(data))[L.TEXTURE_COORDINATES]
    body = np.frombuffer(bytes(data[start + 10 : end]), np.uint8).reshape(-1, 30)
    data[start + 10 : end] = body[np.random.default_rng(2).permutation(len(body))].tobytes()
    in_order = read_mm3d(path).uvs
    reordered = read_mm3d(bytes(data), base_dir=tmp_path).uvs
    assert in_order.dtype == reordered.dtype == np.float64
    assert in_order.tobytes() == reordered.tobytes()


# -- output arrays in huge pages --------------------------------------------------------

@pytest.mark.parametrize("shape", [0, 7, (1000, 3), (200_000, 3), (3, 101_124, 4)])
def test_arrays_in_huge_pages_are_ordinary_arrays(shape: int | tuple[int, ...]) -> None:
    dims = (shape,) if isinstance(shape, int) else shape
    zeros = empty_in_huge_pages(shape, np.float64, zeroed=True, from_bytes=512 << 10)
    assert zeros.shape == dims and zeros.dtype == np.float64 and zeros.flags.c_contiguous
    assert zeros.flags.writeable and not zeros.any()
    if zeros.nbytes >= 512 << 10:
        assert zeros.__array_interface__["data"][0] % HUGE_PAGE == 0
    values = np.arange(zeros.size, dtype=np.uint32).reshape(dims)
    wide = widened(values, np.int64)
    assert wide.dtype == np.int64 and (wide == values).all()
    assert pickle.dumps(wide) == pickle.dumps(values.astype(np.int64))


def test_a_sparse_read_gives_up_when_the_size_is_not_the_one_stated(tmp_path: Path) -> None:
    """A file that shrank or grew since its size was taken is not read sparsely (the
    caller then reads it whole, with the size checks of a plain read)."""
    from mm3d2x.confine import _read_sparse

    path = tmp_path / "f.bin"
    path.write_bytes(bytes(range(256)) * 40)
    fd = os.open(path, os.O_RDONLY)
    try:
        assert bytes(_read_sparse(fd, 10_240, 16, lambda head: [(100, 200)]) or b"")[:16] \
            == bytes(range(16))
        assert _read_sparse(fd, 10_240 + 1, 16, lambda head: []) is None  # shrank
        assert _read_sparse(fd, 10_240 - 1, 16, lambda head: []) is None  # grew
    finally:
        os.close(fd)
