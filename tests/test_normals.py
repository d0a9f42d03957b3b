"""Normals (spec §7, §8): against the normals the program stored in its files and
against a direct double-precision transcription of the §8.3 formulas."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from conftest import SAMPLE_FILES, shared_sample

import mm3d2x.normals as normals_module
from mm3d2x.mm3d.read.reader import read_mm3d
from mm3d2x.normals import corner_normals, face_normals, frame_vertex_normals
from mm3d2x.scene import Group, Scene

NORMAL_RECORD = np.dtype([("flags", "<u2"), ("triangle", "<u4"), ("normals", "<f4", (3, 3))])


def stored_triangle_normals(path) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The triangle-normals section (table code 0x8026) as the file holds it."""
    data = path.read_bytes()
    entries = [struct.unpack_from("<HI", data, 12 + 6 * i) for i in range(data[11])]
    offset = next(o for t, o in entries if t == 0x8026)
    _, count, size = struct.unpack_from("<HII", data, offset)
    assert size == 42
    rec = np.frombuffer(data, NORMAL_RECORD, count, offset + 10)
    assert (rec["triangle"] == np.arange(count)).all()
    return rec["normals"]


# -- the program's own numbers --------------------------------------------------------


@pytest.mark.parametrize("folder, tolerance", [
    ("mm3d_model_equal_test", 1e-7),   # written by a 2008 build: 2.2e-8 apart
    ("mm3d_model_hidden_test", 0.0),   # ungrouped, 45°: identical
])
def test_stored_normals_of_the_programs_test_files(folder: str, tolerance: float) -> None:
    path = shared_sample(folder)
    stored = stored_triangle_normals(path)
    ours = corner_normals(read_mm3d(path)).vn
    assert ours.shape == stored.shape
    assert np.abs(ours - stored).max() <= tolerance
    if tolerance == 0.0:
        assert (ours.astype(np.float32).view(np.uint32) == stored.view(np.uint32)).all()


@pytest.mark.parametrize("folder", sorted(k for k in SAMPLE_FILES if not k.startswith("mm3d_")))
def test_normals_of_program_saves_are_bit_identical(folder: str) -> None:
    """1.3.13 GUI saves: every corner identical in f32, except the corners at a vertex
    of a zero-area face, where the program's NaN spreads and we follow §13 #45."""
    path = shared_sample(folder)
    stored = stored_triangle_normals(path)
    scene = read_mm3d(path)
    result = corner_normals(scene)
    nan_faces = ~np.isfinite(stored).all(axis=(1, 2))
    touched = np.isin(scene.triangles, scene.triangles[nan_faces])
    same = (result.vn.astype(np.float32).view(np.uint32) == stored.view(np.uint32)).all(axis=2)
    assert same[~touched].all()
    assert np.isfinite(result.vn).all() and np.isfinite(result.final).all()
    assert np.allclose(np.linalg.norm(result.vn, axis=2), 1.0, atol=1e-6)
    assert (result.degenerate == nan_faces).all()


# -- §8.3 transcribed ------------------------------------------------------------------


def reference_corner_normals(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """§8.3 in plain double precision, one corner at a time."""
    p, tris = scene.positions, scene.triangles
    flat = np.cross(p[tris[:, 1]] - p[tris[:, 0]], p[tris[:, 2]] - p[tris[:, 0]])
    flat /= np.linalg.norm(flat, axis=1, keepdims=True)
    group_of = np.full(len(tris), -1)
    for gi, g in enumerate(scene.groups):
        group_of[g.triangles] = gi
    vn = np.zeros((len(tris), 3, 3))
    final = np.zeros_like(vn)
    for t in range(len(tris)):
        g = scene.groups[group_of[t]] if group_of[t] >= 0 else None
        limit = np.radians(max(g.smooth_angle, 0.5) if g else 45.0)
        for c in range(3):
            total = np.zeros(3)
            for u, _corner in zip(*np.nonzero(tris == tris[t, c]), strict=True):
                d = float(flat[t] @ flat[u])
                if (np.arccos(d) if d < 0.99999 else 0.0) <= limit:
                    total += flat[u]
            n = np.linalg.norm(total)
            vn[t, c] = flat[t] if (g and n < 1e-4) else total / n
            if g is None:
                final[t, c] = vn[t, c]
            elif g.smoothness == 0:
                final[t, c] = flat[t]
            else:
                mix = flat[t] + (vn[t, c] - flat[t]) * g.smoothness / 255
                final[t, c] = mix / np.linalg.norm(mix)
    return vn, final


def folded_strip(angles_deg: list[float]) -> Scene:
    """Quads (two triangles each) along +x, each tilted from the last by the given
    dihedral angles, so shared vertices see faces at known angles."""
    top, bottom = [np.array([0.0, 0.0, 0.0])], [np.array([0.0, 1.0, 0.0])]
    heading = 0.0
    for a in [0.0] + angles_deg:
        heading += np.radians(a)
        step = np.array([np.cos(heading), 0.0, np.sin(heading)])
        top.append(top[-1] + step)
        bottom.append(bottom[-1] + step)
    pos = np.array([v for pair in zip(top, bottom, strict=True) for v in pair])
    tris = []
    for q in range(len(top) - 1):
        a, b, c, d = 2 * q, 2 * q + 1, 2 * q + 2, 2 * q + 3
        tris += [[a, b, c], [c, b, d]]
    return Scene(positions=pos.astype(np.float32).astype(np.float64), triangles=np.array(tris))


def test_groups_with_partial_and_zero_smoothness_follow_the_formulas() -> None:
    scene = folded_strip([20, 70, 10, 50, 30])
    t = scene.triangle_count
    scene.groups = [
        Group("soft", np.arange(0, 4), smoothness=128, smooth_angle=60),
        Group("flat", np.arange(4, 8), smoothness=0, smooth_angle=89),
        Group("mid", np.arange(8, 10), smoothness=1, smooth_angle=0),
    ]  # triangles 10, 11 stay ungrouped (45°)
    assert t == 12
    vn, final = reference_corner_normals(scene)
    result = corner_normals(scene)
    assert np.abs(result.vn - vn).max() <= 1e-6
    assert np.abs(result.final - final).max() <= 1e-6
    flat = np.broadcast_to(result.flat[:, None], (t, 3, 3))
    assert (result.final[4:8] == flat[4:8]).all()          # smoothness 0 → flat
    assert not np.allclose(result.final[0:4], result.vn[0:4])  # 128 → between the two
    assert (result.final[10:] == result.vn[10:]).all()     # ungrouped → vn


def test_angle_limit_is_the_shaded_faces_and_crosses_groups() -> None:
    scene = folded_strip([60])  # quad 0 and quad 1 meet at 60° on vertices 2, 3
    scene.groups = [Group("wide", np.array([0, 1]), smooth_angle=89),
                    Group("narrow", np.array([2, 3]), smooth_angle=45)]
    result = corner_normals(scene)
    flat = result.flat
    # Triangle 1 = (2, 1, 3): its corner at vertex 3 averages its face with quad 1's.
    corner = int(np.flatnonzero(scene.triangles[1] == 3)[0])
    expected = flat[1] + flat[2] + flat[3]  # triangle 1, and triangles 2, 3 use vertex 3
    assert np.allclose(result.vn[1, corner], expected / np.linalg.norm(expected), atol=1e-6)
    # The narrow group's corners at the same vertex keep their own (coplanar) faces only.
    corner2 = int(np.flatnonzero(scene.triangles[2] == 3)[0])
    assert np.allclose(result.vn[2, corner2], flat[2], atol=1e-6)


def test_minimum_group_angle_and_ungrouped_limit() -> None:
    scene = folded_strip([40, 50])
    scene.groups = [Group("zero", np.array([0, 1]), smooth_angle=0)]
    vn, _ = reference_corner_normals(scene)
    result = corner_normals(scene)
    assert np.abs(result.vn - vn).max() <= 1e-6
    # Group angle 0 acts as 0.5°: only the coplanar partner triangle is averaged.
    assert np.allclose(result.vn[0:2], np.broadcast_to(result.flat[0:2, None], (2, 3, 3)), atol=1e-6)
    # Ungrouped quad 1 (40° to quad 0, 50° to quad 2) smooths across 40° only.
    assert not np.allclose(result.vn[2:4], np.broadcast_to(result.flat[2:4, None], (2, 3, 3)))


def test_zero_area_faces_get_finite_normals_and_leave_neighbours_alone() -> None:
    scene = folded_strip([30, 30])
    clean = corner_normals(scene)
    v = scene.vertex_count
    degenerate_pos = np.vstack([scene.positions, scene.positions[2] + [0.5, 0.0, 0.0]])
    scene_bad = Scene(positions=degenerate_pos, triangles=np.vstack([
        scene.triangles, [[2, 2, 3], [2, 3, 2], [v, v, v]]]))
    scene_bad.groups = [Group("g", np.array([0, 6]))]
    bad = corner_normals(scene_bad)
    assert bad.degenerate.tolist() == [False] * 6 + [True] * 3
    for arr in (bad.vn, bad.final, bad.flat):
        assert np.isfinite(arr).all()
        assert np.allclose(np.linalg.norm(arr, axis=-1), 1.0, atol=1e-6)
    scene.groups = [Group("g", np.array([0]))]
    assert np.array_equal(bad.vn[:6], corner_normals(scene).vn)
    assert np.array_equal(bad.flat[8], [0.0, 0.0, 1.0])  # isolated: +Z
    # A zero-area face at shared vertices takes the mean of its neighbours' normals.
    around = clean.flat[np.isin(scene.triangles, [2, 3]).any(axis=1)]
    assert bad.flat[6] @ around.mean(axis=0) > 0.9


def test_chunked_pairs_give_the_same_sums(monkeypatch: pytest.MonkeyPatch) -> None:
    """A fan of 1200 faces around one vertex (1.4 million corner pairs at the hub)."""
    n = 1200
    ring = np.stack([np.cos(np.linspace(0, 2 * np.pi, n, endpoint=False)),
                     np.sin(np.linspace(0, 2 * np.pi, n, endpoint=False)),
                     np.zeros(n)], axis=1)
    pos = np.vstack([[0.0, 0.0, 0.1], ring]).astype(np.float32).astype(np.float64)
    tris = np.stack([np.zeros(n, int), 1 + np.arange(n), 1 + (np.arange(n) + 1) % n], axis=1)
    scene = Scene(positions=pos, triangles=tris)
    whole = corner_normals(scene).vn
    monkeypatch.setattr(normals_module, "_PAIR_BUDGET", 20_000)
    assert np.array_equal(corner_normals(scene).vn, whole)
    assert np.allclose(whole[:, 0], [0, 0, 1], atol=1e-5)  # the hub: all faces within 45°, symmetric


def _program_accepts(dot: np.ndarray, limit: float) -> np.ndarray:
    """The program's pair test written out: the f32 angle acos(dot), 0 from 0.99999 up,
    at most the limit."""
    dot = np.asarray(dot, np.float32)
    angle = np.zeros(dot.shape, np.float32)
    below = dot < np.float32(0.99999)
    with np.errstate(invalid="ignore"):
        angle[below] = np.abs(np.arccos(dot[below].astype(np.float64))).astype(np.float32)
    return angle.astype(np.float64) <= limit


def test_smallest_accepted_dot_decides_every_pair_as_the_angle_does() -> None:
    """Smoothing compares dot products with a per-limit threshold instead of taking
    acos of every pair: for every group angle and the ungrouped limit, the threshold
    accepts exactly the dots the angle test accepts (the 4,000 f32 values on either
    side of it, and random dots over [−1.01, 1.01])."""
    scene = Scene(positions=np.zeros((3, 3)), triangles=np.zeros((182, 3), int))
    scene.groups = [Group(f"g{a}", np.array([a]), smooth_angle=a) for a in range(181)]
    limits = normals_module._angle_limits(scene, scene.triangle_groups())
    firsts = normals_module._min_dots(limits)
    assert np.isfinite(firsts).all()
    steps = [firsts]
    for direction in (-np.inf, np.inf):
        value = firsts
        for _ in range(4000):
            value = np.nextafter(value, np.float32(direction))
            steps.append(value)
    around = np.stack(steps, axis=1)  # (limits, 8001)
    spread = np.random.default_rng(5).uniform(-1.01, 1.01, 20_000).astype(np.float32)
    for limit, first, near in zip(limits.tolist(), firsts.tolist(), around, strict=True):
        for dots in (near, spread):
            assert np.array_equal(dots >= np.float32(first), _program_accepts(dots, limit)), limit


# -- face and frame normals -----------------------------------------------------------


def test_face_normals_are_unit_cross_products() -> None:
    rng = np.random.default_rng(1)
    pos = rng.normal(size=(30, 3))
    tris = np.array([rng.permutation(30)[:3] for _ in range(40)])
    expected = np.cross(pos[tris[:, 1]] - pos[tris[:, 0]], pos[tris[:, 2]] - pos[tris[:, 0]])
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    assert np.abs(face_normals(pos, tris) - expected).max() <= 1e-5


def test_frame_vertex_normals_are_normalised_sums_of_flat_normals() -> None:
    rng = np.random.default_rng(2)
    frames = rng.normal(size=(5, 12, 3))
    tris = np.array([rng.permutation(11)[:3] for _ in range(20)])  # vertex 11 unused
    out = frame_vertex_normals(frames, tris)
    assert out.shape == (5, 12, 3)
    for f in range(5):
        p = frames[f]
        flat = np.cross(p[tris[:, 1]] - p[tris[:, 0]], p[tris[:, 2]] - p[tris[:, 0]])
        flat /= np.linalg.norm(flat, axis=1, keepdims=True)
        total = np.zeros((12, 3))
        np.add.at(total, tris.ravel(), np.repeat(flat, 3, axis=0))
        used = np.unique(tris)
        assert np.abs(out[f, used] - total[used] / np.linalg.norm(total[used], axis=1,
                                                                  keepdims=True)).max() <= 1e-5
        assert (out[f, 11] == 0).all()
    assert np.array_equal(frame_vertex_normals(frames[3], tris), out[3])
