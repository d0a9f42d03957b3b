"""The animation evaluator against data the reference program wrote itself.

(a) ``model_equal_test.mm3d`` stores frame clips that the 2008 program baked from its
    skeletal clips (spec 12.2): our skinned vertices and posed points must match them.
(b) IQE exports hold the program's per-frame local joint poses: skinning the IQE bind
    vertices with them must give our skinned positions.
(c) MD3 exports hold the frame clips (quantised) and the point poses as tags.

The IQE and MD3 files are parsed here, independently of the package.
"""

from __future__ import annotations

import gzip
import itertools
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from conftest import read_text_maybe_gz, sample_export, shared_sample

import mm3d2x
from mm3d2x import anim
from mm3d2x.scene import Scene

# -- loading -----------------------------------------------------------------------------


def load(folder: str) -> Scene:
    path = shared_sample(folder)
    scene, _ = mm3d2x.read(path)
    return scene


def rest_diagonal(scene: Scene) -> float:
    p = scene.positions
    return float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))


# -- independent reference maths (plain formulas, no package code) --------------------------


def quat_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) (x, y, z, w) → (..., 3, 3), normalising first."""
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def euler_matrix(a: np.ndarray) -> np.ndarray:
    """Spec 3: R = Rz·Ry·Rx, built from the three elementary rotations."""
    a = np.asarray(a, dtype=np.float64)
    out = []
    for rx, ry, rz in a.reshape(-1, 3):
        cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
        mx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
        my = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
        mz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
        out.append(mz @ my @ mx)
    return np.array(out).reshape(a.shape[:-1] + (3, 3))


def pq_matrices(pq: np.ndarray) -> np.ndarray:
    """(..., 7) IQE ``pq`` (translation, quaternion) → (..., 4, 4)."""
    m = np.zeros(pq.shape[:-1] + (4, 4))
    m[..., :3, :3] = quat_matrix(pq[..., 3:7])
    m[..., :3, 3] = pq[..., :3]
    m[..., 3, 3] = 1.0
    return m


def chain(parents: list[int], local: np.ndarray) -> np.ndarray:
    """(..., J, 4, 4) world transforms; the exporter lists parents before children."""
    world = local.copy()
    for j, p in enumerate(parents):
        if p >= 0:
            assert p < j, "IQE joints must list parents first"
            world[..., j, :, :] = world[..., p, :, :] @ local[..., j, :, :]
    return world


def signed_permutations() -> list[np.ndarray]:
    mats = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            for row, (col, s) in enumerate(zip(perm, signs, strict=True)):
                m[row, col] = s
            mats.append(m)
    return mats


def nearest(query: np.ndarray, pool: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index of and squared distance to the nearest row of ``pool`` for each query row."""
    idx = np.empty(query.shape[0], dtype=np.int64)
    dist = np.empty(query.shape[0])
    p2 = (pool * pool).sum(axis=1)
    for lo in range(0, query.shape[0], 512):
        q = query[lo:lo + 512]
        d = (q * q).sum(axis=1)[:, None] - 2.0 * q @ pool.T + p2[None, :]
        idx[lo:lo + 512] = d.argmin(axis=1)
        dist[lo:lo + 512] = np.maximum(d.min(axis=1), 0.0)
    return idx, dist


# -- IQE text -------------------------------------------------------------------------------


@dataclass
class IqeAnimation:
    name: str
    framerate: float
    frames: list[np.ndarray] = field(default_factory=list)  # each (J, 7)


@dataclass
class Iqe:
    joint_names: list[str]
    parents: list[int]
    bind: np.ndarray  # (J, 7)
    positions: np.ndarray  # (N, 3)
    blends: np.ndarray  # (N, J) weights
    animations: list[IqeAnimation]


def parse_iqe(text: str) -> Iqe:
    names, parents, bind = [], [], []
    positions, blends = [], []
    animations: list[IqeAnimation] = []
    for raw in text.splitlines():
        parts = raw.split()
        if not parts or parts[0].startswith("#"):
            continue
        word = parts[0]
        if word == "joint":
            quoted = raw.split('"')
            names.append(quoted[1])
            parents.append(int(quoted[2].split()[0]))
        elif word == "pq":
            values = [float(x) for x in parts[1:8]]
            if animations:
                animations[-1].frames[-1].append(values)  # type: ignore[attr-defined]
            else:
                bind.append(values)
        elif word == "vp":
            positions.append([float(x) for x in parts[1:4]])
            blends.append({})
        elif word == "vb":
            pairs = parts[1:]
            blends[-1] = {int(pairs[i]): float(pairs[i + 1]) for i in range(0, len(pairs), 2)}
        elif word == "animation":
            animations.append(IqeAnimation(raw.split('"')[1], 0.0))
        elif word == "framerate":
            animations[-1].framerate = float(parts[1])
        elif word == "frame":
            animations[-1].frames.append([])  # type: ignore[arg-type]
    count = len(names)
    dense = np.zeros((len(blends), count))
    for i, b in enumerate(blends):
        for j, w in b.items():
            dense[i, j] = w
    for a in animations:
        a.frames = [np.array(f, dtype=np.float64) for f in a.frames]
    return Iqe(names, parents, np.array(bind), np.array(positions), dense, animations)


def iqe_skinned(iqe: Iqe, frame: np.ndarray, joint_count: int) -> np.ndarray:
    """IQE bind vertices skinned by one frame of local poses (skeleton joints only)."""
    bind_world = chain(iqe.parents, pq_matrices(iqe.bind))[:joint_count]
    world = chain(iqe.parents, pq_matrices(frame))[:joint_count]
    skin = world @ np.linalg.inv(bind_world)
    w = iqe.blends[:, :joint_count]
    w = w / w.sum(axis=1, keepdims=True)
    p = np.append(iqe.positions, np.ones((iqe.positions.shape[0], 1)), axis=1)
    moved = np.einsum("jab,nb->nja", skin[:, :3, :], p)
    return np.einsum("nj,nja->na", w, moved)


IQE_FOLDERS = ["mm3d_model_equal_test", "ms3d_bird", "cal3d_cally"]


@pytest.fixture(scope="module", params=IQE_FOLDERS)
def iqe_case(request: pytest.FixtureRequest) -> tuple[str, Scene, Iqe]:
    folder = request.param
    scene = load(folder)
    stem = Path(shared_sample(folder)).stem
    iqe = parse_iqe(read_text_maybe_gz(sample_export(folder, stem + ".iqe")))
    return folder, scene, iqe


def iqe_axis_change(scene: Scene, iqe: Iqe) -> np.ndarray:
    """The exporter's axis change, found from the data: the signed permutation that
    carries our rest joints and points onto the IQE bind joints."""
    ours = np.concatenate([anim.rest_world_matrices(scene)[:, :3, 3],
                           anim.rest_point_matrices(scene)[:, :3, 3]])
    theirs = chain(iqe.parents, pq_matrices(iqe.bind))[:, :3, 3]
    assert theirs.shape == ours.shape
    scale = max(rest_diagonal(scene), 1.0)
    errors = [(np.abs(ours @ c.T - theirs).max() / scale, i)
              for i, c in enumerate(signed_permutations())]
    best, i = min(errors)
    assert best < 1e-5, f"no axis permutation maps the rest joints (best {best:.2e})"
    return signed_permutations()[i]


def iqe_vertex_map(scene: Scene, iqe: Iqe, axes: np.ndarray) -> np.ndarray:
    """Our vertex for every IQE vertex: same rest position and same weights."""
    diag = rest_diagonal(scene)
    joints, weights = anim.effective_weights(scene.vertex_influences)
    ours_w = np.zeros((scene.vertex_count, len(scene.joints)))
    for k in range(joints.shape[1]):
        ok = joints[:, k] >= 0
        np.add.at(ours_w, (np.flatnonzero(ok), joints[ok, k]), weights[ok, k])
    iqe_w = iqe.blends[:, : len(scene.joints)]
    iqe_w = iqe_w / iqe_w.sum(axis=1, keepdims=True)
    back = iqe.positions @ axes  # axesᵀ applied to row vectors
    idx, _ = nearest(np.hstack([back / diag, iqe_w]), np.hstack([scene.positions / diag, ours_w]))
    gap = np.linalg.norm(back - scene.positions[idx], axis=1).max() / diag
    assert gap < 1e-6, f"IQE rest vertices differ from ours by {gap:.2e} × diagonal"
    assert np.abs(iqe_w - ours_w[idx]).max() < 1e-5
    return idx


def test_iqe_rest_pose_matches(iqe_case: tuple[str, Scene, Iqe]) -> None:
    _, scene, iqe = iqe_case
    axes = iqe_axis_change(scene, iqe)
    assert np.isclose(np.linalg.det(axes), 1.0)  # a rotation, not a mirror
    idx = iqe_vertex_map(scene, iqe, axes)
    assert idx.shape[0] >= np.unique(scene.triangles).size
    # Every vertex a triangle uses is exported (coincident twins may share a match).
    used = np.unique(scene.triangles)
    _, gap = nearest(scene.positions[used], iqe.positions @ axes)
    assert np.sqrt(gap.max()) < 1e-6 * rest_diagonal(scene)


def test_iqe_poses_match_every_frame(iqe_case: tuple[str, Scene, Iqe]) -> None:
    folder, scene, iqe = iqe_case
    axes = iqe_axis_change(scene, iqe)
    idx = iqe_vertex_map(scene, iqe, axes)
    diag = rest_diagonal(scene)
    joint_count = len(scene.joints)
    assert [a.name for a in iqe.animations] == [c.name for c in scene.skeletal_clips]
    worst = 0.0
    for clip, ref in zip(scene.skeletal_clips, iqe.animations, strict=True):
        assert len(ref.frames) == clip.frame_count
        fps = anim.clip_fps(clip)
        assert ref.framerate == pytest.approx(fps, rel=1e-6)
        times = np.arange(clip.frame_count) / fps
        # Today's program wrote these: pre-1.7 clips do not loop for it.
        world = anim.skeletal_world_matrices(scene, clip, times, legacy_loop=False)
        ours = anim.skin_positions(scene, world)
        for f, frame in enumerate(ref.frames):
            theirs = iqe_skinned(iqe, frame, joint_count) @ axes
            worst = max(worst, float(np.abs(theirs - ours[f, idx]).max()))
    assert worst <= 1e-5 * diag, f"{folder}: {worst:.3e} vs diagonal {diag:.3f}"


# -- model_equal_test: frame clips baked by the 2008 program -----------------------------------


@pytest.fixture(scope="module")
def equal_test() -> Scene:
    return load("mm3d_model_equal_test")


@pytest.mark.parametrize("name", ["updown", "rotate"])
def test_baked_frames_match_skinning(equal_test: Scene, name: str) -> None:
    scene = equal_test
    clip = scene.find_clip("skeletal:" + name)[1]
    baked = scene.find_clip("frame:" + name)[1]
    assert baked.frame_count == clip.frame_count
    times = np.arange(clip.frame_count) / anim.clip_fps(clip)
    world = anim.skeletal_world_matrices(scene, clip, times)  # legacy_loop=True default
    ours = anim.skin_positions(scene, world)
    err = np.abs(ours - baked.positions.astype(np.float64)).max()
    assert err <= 2e-5, f"{name}: {err:.3e}"
    # The public one-pose entry point agrees with the batched path.
    for f in (0, clip.frame_count - 1):
        np.testing.assert_allclose(
            mm3d2x.vertex_positions(scene, name, times[f]), ours[f], atol=1e-12)


def test_rotate_differs_without_legacy_loop(equal_test: Scene) -> None:
    scene = equal_test
    clip = scene.find_clip("skeletal:rotate")[1]
    baked = scene.find_clip("frame:rotate")[1]
    times = np.arange(clip.frame_count) / anim.clip_fps(clip)
    world = anim.skeletal_world_matrices(scene, clip, times, legacy_loop=False)
    err = np.abs(anim.skin_positions(scene, world) - baked.positions).max()
    assert err > 10.0  # its last keys precede the final frames: no wrap, far off


@pytest.mark.parametrize("name", ["updown", "rotate"])
def test_baked_points_match_posed_points(equal_test: Scene, name: str) -> None:
    scene = equal_test
    clip = scene.find_clip("skeletal:" + name)[1]
    baked = scene.find_clip("frame:" + name)[1]
    times = np.arange(clip.frame_count) / anim.clip_fps(clip)
    posed = anim.pose_points(scene, anim.skeletal_world_matrices(scene, clip, times))
    assert posed.shape[:2] == baked.point_positions.shape[:2]
    err = np.abs(posed[..., :3, 3] - baked.point_positions).max()
    assert err <= 2e-5, f"{name}: point position {err:.3e}"
    rot_err = np.abs(posed[..., :3, :3] - euler_matrix(baked.point_rotations)).max()
    assert rot_err <= 1e-5, f"{name}: point rotation {rot_err:.3e}"


# -- MD3 binary -----------------------------------------------------------------------------


@dataclass
class Md3:
    frame_names: list[str]
    surfaces: list[np.ndarray]  # each (F, n, 3) positions in MD3 axes
    tags: dict[str, tuple[np.ndarray, np.ndarray]]  # name → (F, 3) origin, (F, 3, 3) axis rows


def parse_md3(data: bytes) -> Md3:
    ident, version = struct.unpack_from("<4si", data, 0)
    assert ident == b"IDP3" and version == 15
    (n_frames, n_tags, n_surfaces, _skins, ofs_frames, ofs_tags, ofs_surfaces,
     _end) = struct.unpack_from("<8i", data, 76)
    frame_names = [struct.unpack_from("<16s", data, ofs_frames + 56 * i + 40)[0]
                   .split(b"\0")[0].decode() for i in range(n_frames)]
    tags: dict[str, tuple[list, list]] = {}
    for f in range(n_frames):
        for k in range(n_tags):
            rec = struct.unpack_from("<64s12f", data, ofs_tags + 112 * (f * n_tags + k))
            name = rec[0].split(b"\0")[0].decode()
            tags.setdefault(name, ([], []))
            tags[name][0].append(rec[1:4])
            tags[name][1].append(np.array(rec[4:13]).reshape(3, 3))
    surfaces = []
    at = ofs_surfaces
    for _ in range(n_surfaces):
        (s_frames, _shaders, n_verts, _tris, _otr, _osh, _ost, ofs_xyz,
         ofs_end) = struct.unpack_from("<9i", data, at + 72)
        xyz = np.frombuffer(data, dtype="<i2", count=s_frames * n_verts * 4,
                            offset=at + ofs_xyz).reshape(s_frames, n_verts, 4)
        surfaces.append(xyz[..., :3].astype(np.float64) / 64.0)
        at += ofs_end
    return Md3(frame_names, surfaces,
               {n: (np.array(o), np.array(a)) for n, (o, a) in tags.items()})


def load_md3(folder: str) -> Md3:
    stem = Path(shared_sample(folder)).stem
    path = sample_export(folder, stem + ".md3")
    data = path.read_bytes()
    return parse_md3(gzip.decompress(data) if path.suffix == ".gz" else data)


def frame_clip_sequence(scene: Scene) -> tuple[np.ndarray, list[np.ndarray]]:
    """Our vertices and point matrices at every frame time f/fps of every frame clip,
    in clip order (the order the MD3 exporter writes them)."""
    verts, points = [], []
    for clip in scene.frame_clips:
        fps = anim.clip_fps(clip)
        for f in range(clip.frame_count):
            verts.append(mm3d2x.vertex_positions(scene, clip, f / fps))
            points.append(anim.point_transforms(scene, clip, f / fps))
    return np.array(verts), points


MD3_QUANTUM = 1.0 / 64.0


def md3_quantise(x: np.ndarray) -> np.ndarray:
    """The exporter's rounding, read off the data: C truncation of ``x·64 + 0.5``
    (round-half-up for positive values, one quantum high for most negative ones)."""
    return np.trunc(x * 64.0 + 0.5) / 64.0


@pytest.mark.parametrize("folder", ["md2_faerie", "md3_teleporter"])
def test_md3_frames_match_frame_clips(folder: str) -> None:
    scene = load(folder)
    md3 = load_md3(folder)
    ours, _ = frame_clip_sequence(scene)  # (F, V, 3)
    assert ours.shape[0] == len(md3.frame_names)
    theirs = np.concatenate(md3.surfaces, axis=1)  # (F, n, 3), vertices split at seams
    # Axis change x,y,z → z,x,y: MD3 (x, y, z) = ours (z, x, y).
    swap = np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])
    back = theirs @ swap  # swapᵀ on row vectors
    traj_theirs = np.moveaxis(back, 0, 1).reshape(back.shape[1], -1)
    traj_ours = np.moveaxis(ours, 0, 1).reshape(ours.shape[1], -1)
    idx, _ = nearest(traj_theirs, traj_ours)
    raw = np.abs(traj_theirs - traj_ours[idx]).max()
    assert raw <= 1.5 * MD3_QUANTUM + 1e-6, f"{folder}: {raw:.4f} (quantum {MD3_QUANTUM})"
    modelled = np.abs(traj_theirs - md3_quantise(traj_ours[idx]))
    assert modelled.max() <= MD3_QUANTUM + 1e-9  # float ties at a rounding boundary
    assert (modelled == 0.0).mean() >= 0.999
    # Every vertex used by a triangle appears in the MD3 (twins with equal paths may
    # share one MD3 vertex).
    used = np.unique(scene.triangles)
    back_idx, _ = nearest(traj_ours[used], traj_theirs)
    assert np.abs(traj_ours[used] - traj_theirs[back_idx]).max() <= 1.5 * MD3_QUANTUM + 1e-6


def test_md3_tags_match_frame_points() -> None:
    scene = load("md3_teleporter")
    md3 = load_md3("md3_teleporter")
    _, points = frame_clip_sequence(scene)
    swap = np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])
    assert md3.tags, "the teleporter MD3 has a tag"
    for p_index, point in enumerate(scene.points):
        origin, axis_rows = md3.tags[point.name]
        ours = np.array([m[p_index] for m in points])  # (F, 4, 4)
        np.testing.assert_allclose(origin, ours[:, :3, 3] @ swap.T, atol=1e-4)
        # Tag axis k is column k of swap · R: the importer kept the MD3 axes inside the
        # tag frame (an identity tag reads back as R = swapᵀ), the exporter undoes that.
        turned = swap @ ours[:, :3, :3]
        np.testing.assert_allclose(axis_rows, np.swapaxes(turned, -1, -2), atol=1e-6)
