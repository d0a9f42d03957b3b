"""mm3d → glTF → scene round trips, and an independent evaluation of the written
glTF animation (numpy on the raw glTF data, glTF interpolation rules, LBS with the
inverse bind matrices) against mm3d2x.anim on the source scene."""

from __future__ import annotations

import urllib.parse
from pathlib import Path
from typing import Any

import numpy as np
import pygltflib
import pytest
from conftest import SAMPLE_FILES, shared_sample

import mm3d2x
from mm3d2x import anim
from mm3d2x.scene import Scene

# -- an independent glTF evaluator (pygltflib for parsing, nothing from mm3d2x) ---------

_DTYPES = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32,
           5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


class GltfData:
    """Raw access to a glTF file's JSON and accessors."""

    def __init__(self, path: Path) -> None:
        self.g = pygltflib.GLTF2().load(str(path))
        if path.suffix.lower() == ".glb":
            self.buffers = [self.g.binary_blob()]
        else:
            self.buffers = []
            for buf in self.g.buffers:
                if buf.uri.startswith("data:"):
                    import base64

                    self.buffers.append(base64.b64decode(buf.uri.split(",", 1)[1]))
                else:
                    self.buffers.append((path.parent / urllib.parse.unquote(buf.uri)).read_bytes())

    def view(self, index: int) -> bytes:
        v = self.g.bufferViews[index]
        data = self.buffers[v.buffer]
        return data[(v.byteOffset or 0):(v.byteOffset or 0) + v.byteLength]

    def accessor(self, index: int) -> np.ndarray:
        a = self.g.accessors[index]
        dt = np.dtype(_DTYPES[a.componentType])
        w = _WIDTH[a.type]
        if a.bufferView is not None:
            stride = self.g.bufferViews[a.bufferView].byteStride or dt.itemsize * w
            raw = self.view(a.bufferView)[(a.byteOffset or 0):]
            rows = [np.frombuffer(raw, dt, count=w, offset=i * stride) for i in range(a.count)] \
                if stride != dt.itemsize * w else [np.frombuffer(raw, dt, count=w * a.count)]
            out = np.concatenate(rows).reshape(a.count, w).astype(np.float64)
        else:
            out = np.zeros((a.count, w))
        if a.sparse is not None:
            it = np.dtype(_DTYPES[a.sparse.indices.componentType])
            idx = np.frombuffer(self.view(a.sparse.indices.bufferView), it, count=a.sparse.count,
                                offset=a.sparse.indices.byteOffset or 0)
            vals = np.frombuffer(self.view(a.sparse.values.bufferView), dt,
                                 count=a.sparse.count * w, offset=a.sparse.values.byteOffset or 0)
            out[idx.astype(np.int64)] = vals.reshape(-1, w)
        if a.normalized:
            out = out / {np.int8: 127.0, np.uint8: 255.0, np.int16: 32767.0,
                         np.uint16: 65535.0}[_DTYPES[a.componentType]]
        return out


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = (q / np.linalg.norm(q)).T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def _slerp(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)  # some files are slightly off unit
    d = float(np.dot(a, b))
    if d < 0:
        b, d = -b, -d
    if d > 0.9995:
        r = a + s * (b - a)
    else:
        th = np.arccos(min(d, 1.0))
        r = (np.sin((1 - s) * th) * a + np.sin(s * th) * b) / np.sin(th)
    return r / np.linalg.norm(r)


def sample_channel(data: GltfData, sampler: Any, path: str, t: float) -> np.ndarray:
    """glTF sampler value at t (clamped), LINEAR / STEP / CUBICSPLINE."""
    times = data.accessor(sampler.input)[:, 0]
    out = data.accessor(sampler.output).reshape(len(times) * (3 if sampler.interpolation
                                                               == "CUBICSPLINE" else 1), -1)
    n = len(times)
    if sampler.interpolation == "CUBICSPLINE":
        out = out.reshape(n, 3, -1)
        vals = out[:, 1]
    else:
        vals = out
    if t <= times[0] or n == 1:
        return vals[0]
    if t >= times[-1]:
        return vals[-1]
    i = int(np.searchsorted(times, t, side="right") - 1)
    td = times[i + 1] - times[i]
    s = (t - times[i]) / td
    if sampler.interpolation == "STEP":
        return vals[i]
    if sampler.interpolation == "CUBICSPLINE":
        s2, s3 = s * s, s * s * s
        v = ((2 * s3 - 3 * s2 + 1) * vals[i] + (s3 - 2 * s2 + s) * td * out[i, 2]
             + (-2 * s3 + 3 * s2) * vals[i + 1] + (s3 - s2) * td * out[i + 1, 0])
        return v / np.linalg.norm(v) if path == "rotation" else v
    if path == "rotation":
        return _slerp(vals[i], vals[i + 1], s)
    return vals[i] + s * (vals[i + 1] - vals[i])


def node_worlds(data: GltfData, animation: int | None, t: float
                ) -> tuple[list[np.ndarray], dict[int, np.ndarray]]:
    """World matrix of every node and morph weights of animated nodes at time t."""
    g = data.g
    trs = []
    for node in g.nodes:
        if node.matrix is not None:
            trs.append(("m", np.array(node.matrix, float).reshape(4, 4).T))
        else:
            trs.append(["trs", np.array(node.translation or [0, 0, 0], float),
                        np.array(node.rotation or [0, 0, 0, 1], float),
                        np.array(node.scale or [1, 1, 1], float)])
    weights: dict[int, np.ndarray] = {}
    if animation is not None:
        anim_ = g.animations[animation]
        for ch in anim_.channels:
            value = sample_channel(data, anim_.samplers[ch.sampler], ch.target.path, t)
            if ch.target.path == "weights":
                weights[ch.target.node] = value
                continue
            slot = {"translation": 1, "rotation": 2, "scale": 3}[ch.target.path]
            trs[ch.target.node][slot] = value
    local = []
    for entry in trs:
        if entry[0] == "m":
            local.append(entry[1])
        else:
            m = np.eye(4)
            m[:3, :3] = _quat_matrix(entry[2][None])[0] * entry[3][None, :]
            m[:3, 3] = entry[1]
            local.append(m)
    parent = {c: i for i, n in enumerate(g.nodes) for c in (n.children or [])}
    world: list[np.ndarray | None] = [None] * len(g.nodes)

    def resolve(i: int) -> np.ndarray:
        if world[i] is None:
            world[i] = local[i] if i not in parent else resolve(parent[i]) @ local[i]
        return world[i]  # type: ignore[return-value]

    return [resolve(i) for i in range(len(g.nodes))], weights


def posed_primitives(data: GltfData, animation: int | None, t: float, *,
                     default_weights: bool = True
                     ) -> list[tuple[int, int, np.ndarray, dict[str, np.ndarray]]]:
    """(node, primitive, posed positions, attributes) of every drawn primitive:
    morph targets, then skinning (world_j · IBM_j), else the node transform.
    ``default_weights=False`` gives the base shape where no animation sets weights."""
    g = data.g
    world, weights = node_worlds(data, animation, t)
    out = []
    for ni, node in enumerate(g.nodes):
        if node.mesh is None:
            continue
        mesh = g.meshes[node.mesh]
        fallback = (getattr(node, "weights", None) or mesh.weights or []) if default_weights \
            else []
        w = weights.get(ni, np.array(fallback, float))
        for pi, prim in enumerate(mesh.primitives):
            attrs = {k: data.accessor(v) for k, v in prim.attributes.__dict__.items()
                     if v is not None}
            pos = attrs["POSITION"].copy()
            for k, target in enumerate(prim.targets or []):
                if k < len(w) and w[k] != 0 and "POSITION" in target:
                    pos += w[k] * data.accessor(target["POSITION"])
            if node.skin is not None:
                skin = g.skins[node.skin]
                ibm = data.accessor(skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
                mats = np.array([world[j] for j in skin.joints]) @ ibm
                jw = attrs["WEIGHTS_0"]
                jj = attrs["JOINTS_0"].astype(int)
                blend = np.einsum("vk,vkab->vab", jw, mats[jj])
                posed = np.einsum("vab,vb->va", blend[:, :3, :3], pos) + blend[:, :3, 3]
            else:
                posed = pos @ world[ni][:3, :3].T + world[ni][:3, 3]
            out.append((ni, pi, posed, attrs))
    return out


def vertex_ids(attrs: dict[str, np.ndarray]) -> np.ndarray:
    pair = attrs["_MM3D_VERTEX"].astype(np.int64)
    return pair[:, 0] + pair[:, 1] * 65536


# -- helpers ---------------------------------------------------------------------------

def _clip_times(clip: Any) -> np.ndarray:
    fps = anim.clip_fps(clip)
    return np.arange(clip.frame_count) / fps


def _match_clip(src: Scene, back: Scene, clip: Any) -> Any:
    """The read-back clip of a written one: same kind, same position among the clips
    that were written (names may repeat)."""
    def written(scene: Scene, c: Any) -> bool:
        return c.frame_count > 0 and not (c.kind == "skeletal" and not scene.joints)

    ours = [c for _cid, c in src.clips() if c.kind == clip.kind and written(src, c)]
    theirs = [c for _cid, c in back.clips() if c.kind == clip.kind]
    assert len(theirs) == len(ours), f"{clip.kind} clips: {len(theirs)} != {len(ours)}"
    other = theirs[next(i for i, c in enumerate(ours) if c is clip)]
    assert other.name == clip.name
    return other


def _corner_signature(scene: Scene) -> np.ndarray:
    """Rest triangles as rows of (corner positions, UVs), float32 as stored."""
    p = scene.positions[scene.triangles].reshape(-1, 9)
    uv = scene.uvs.reshape(-1, 6)
    return np.concatenate([p, uv], axis=1).astype(np.float32).astype(np.float64)


def _assert_same_triangles(back: Scene, src: Scene, atol: float) -> None:
    """Every source triangle has its own read-back triangle within ``atol`` (order and
    vertex indexing may change on the way; a sort would be sensitive to float noise)."""
    a, b = _corner_signature(back), _corner_signature(src)
    assert a.shape == b.shape
    free = np.ones(len(a), dtype=bool)
    for row in b:
        err = np.where(free, np.abs(a - row).max(axis=1), np.inf)
        best = int(np.argmin(err)) if len(err) else -1
        assert best >= 0 and err[best] <= atol, f"no read-back triangle matches {row}"
        free[best] = False


def _posed_corners(scene: Scene, clip: Any, t: float) -> np.ndarray:
    v = anim.vertex_positions(scene, clip, t)
    return v[scene.triangles]


def _assert_round_trip(src: Scene, back: Scene, tol_rel: float = 1e-5) -> None:
    diag = anim.rest_bbox_diagonal(src)
    used = np.unique(src.triangles)
    # Geometry and UVs: the same set of triangles.
    _assert_same_triangles(back, src, atol=1e-6 * diag + 1e-7)
    assert back.vertex_count == used.size  # welded back to the scene's vertices
    for g, grp in enumerate(back.groups):
        assert grp.name == src.groups[g].name
        assert grp.material == (src.groups[g].material if src.groups[g].material is not None
                                and src.groups[g].material < len(src.materials) else None)
        assert grp.smoothness == src.groups[g].smoothness
        assert grp.smooth_angle == src.groups[g].smooth_angle
    assert len(back.groups) == len(src.groups)
    # Names, materials, metadata.
    assert [j.name for j in back.joints] == [j.name for j in src.joints]
    assert [p.name for p in back.points] == [p.name for p in src.points]
    assert back.metadata == list(src.metadata)
    assert back.name == src.name
    assert len(back.materials) == len(src.materials)
    for a, b in zip(src.materials, back.materials, strict=True):
        assert b.name == a.name
        for key in ("ambient", "diffuse", "specular", "emissive"):
            np.testing.assert_allclose(getattr(b, key), getattr(a, key), atol=1e-6)
        assert b.shininess == pytest.approx(a.shininess, abs=1e-5)
        assert int(b.shading) == int(a.shading)
        assert (b.clamp_s, b.clamp_t) == (a.clamp_s, a.clamp_t)
        if a.texture is not None and b.texture is not None:
            assert back.textures[b.texture].path == src.textures[a.texture].path
    # Joint rest transforms, as matrices.
    if src.joints:
        np.testing.assert_allclose(anim.rest_local_matrices(back),
                                   anim.rest_local_matrices(src), atol=1e-5 * diag + 1e-6)
        assert [j.parent for j in back.joints] == list(anim.joint_parents(src))
    # Weights, normalised, per vertex (back vertex k is source vertex used[k]).
    if src.joints and len(src.vertex_influences) == src.vertex_count:
        sj, sw = anim.effective_weights(src.vertex_influences)
        bj, bw = anim.effective_weights(back.vertex_influences)
        dense_s = np.zeros((src.vertex_count, len(src.joints) + 1))
        np.add.at(dense_s, (np.repeat(np.arange(src.vertex_count), 4), sj.reshape(-1)
                            .clip(0)), sw.reshape(-1))
        dense_b = np.zeros((back.vertex_count, len(back.joints) + 1))
        np.add.at(dense_b, (np.repeat(np.arange(back.vertex_count), 4), bj.reshape(-1)
                            .clip(0)), bw.reshape(-1))
        np.testing.assert_allclose(dense_b, dense_s[used], atol=2e-7)
        np.testing.assert_allclose(back.positions, src.positions[used], atol=1e-6 * diag)
    # Every clip at every frame.
    for _cid, clip in src.clips():
        if clip.frame_count <= 0 or (clip.kind == "skeletal" and not src.joints):
            continue  # nothing to write (reported)
        other = _match_clip(src, back, clip)
        assert other.frame_count == clip.frame_count
        assert other.fps == pytest.approx(anim.clip_fps(clip))
        for t in _clip_times(clip):
            a = _posed_corners(src, clip, float(t))
            b = _posed_corners(back, other, float(t))
            np.testing.assert_allclose(np.sort(b.reshape(-1, 9), axis=0),
                                       np.sort(a.reshape(-1, 9), axis=0), atol=tol_rel * diag)
            np.testing.assert_allclose(
                anim.vertex_positions(back, other, float(t)),
                anim.vertex_positions(src, clip, float(t))[used], atol=tol_rel * diag)
        if len(src.points):
            for t in _clip_times(clip):
                np.testing.assert_allclose(anim.point_transforms(back, other, float(t)),
                                           anim.point_transforms(src, clip, float(t)),
                                           atol=tol_rel * diag + 1e-6)


def _independent_check(scene: Scene, path: Path, scale: float = 1.0) -> int:
    """Evaluate every written animation at f/fps and compare with anim on the source.
    Returns the number of (clip, frame) poses compared."""
    data = GltfData(path)
    diag = anim.rest_bbox_diagonal(scene) * scale
    compared = 0
    by_index = {n.extras["index"]: i for i, n in enumerate(data.g.nodes)
                if (n.extras or {}).get("mm3d_role") == "point"}
    point_nodes = [by_index[k] for k in range(len(scene.points))]
    for ai, a in enumerate(data.g.animations):
        extras = a.extras
        clip = dict(scene.clips())[extras["clip_id"]]
        for f in range(clip.frame_count):
            t = f / anim.clip_fps(clip)
            expected = anim.vertex_positions(scene, clip, t) * scale
            # glTF samples times as float32: evaluate exactly at the stored time.
            t32 = float(np.float32(t))
            for _n, _p, posed, attrs in posed_primitives(data, ai, t32):
                np.testing.assert_allclose(posed, expected[vertex_ids(attrs)],
                                           atol=1e-5 * diag, err_msg=f"{clip.name} frame {f}")
            if point_nodes:
                world, _w = node_worlds(data, ai, t32)
                got = np.array([world[n] for n in point_nodes])
                want = anim.point_transforms(scene, clip, t)
                want[:, :3, 3] *= scale
                np.testing.assert_allclose(got, want, atol=1e-5 * diag + 1e-6,
                                           err_msg=f"points, {clip.name} frame {f}")
            compared += 1
    # And the rest pose without any animation.
    for _n, _p, posed, attrs in posed_primitives(data, None, 0.0):
        np.testing.assert_allclose(posed, scene.positions[vertex_ids(attrs)] * scale,
                                   atol=1e-6 * diag)
    return compared


# -- tests on the samples --------------------------------------------------------------

@pytest.fixture(scope="module")
def sample_scenes() -> dict[str, Scene]:
    return {folder: mm3d2x.read(shared_sample(folder))[0] for folder in sorted(SAMPLE_FILES)}


@pytest.mark.parametrize("folder", sorted(SAMPLE_FILES))
def test_sample_round_trip(folder: str, sample_scenes: dict[str, Scene], tmp_path: Path) -> None:
    src = sample_scenes[folder]
    out = tmp_path / f"{folder}.glb"
    mm3d2x.write(src, out)
    back, report = mm3d2x.read(out)
    _assert_round_trip(src, back)


@pytest.mark.parametrize("folder", sorted(SAMPLE_FILES))
def test_sample_animation_independent_evaluation(folder: str, sample_scenes: dict[str, Scene],
                                                 tmp_path: Path) -> None:
    src = sample_scenes[folder]
    out = tmp_path / f"{folder}.glb"
    mm3d2x.write(src, out)
    compared = _independent_check(src, out)
    expected = sum(c.frame_count for _cid, c in src.clips() if c.frame_count > 0)
    assert compared == expected


def test_gltf_round_trip_with_separate_files(sample_scenes: dict[str, Scene],
                                             tmp_path: Path) -> None:
    src = sample_scenes["md3_teleporter"]
    out = tmp_path / "sub dir"
    out.mkdir()
    mm3d2x.write(src, out / "tele porter.gltf")
    back, _ = mm3d2x.read(out / "tele porter.gltf")
    _assert_round_trip(src, back)
    # Textures come back as the files written beside the .gltf.
    assert all(t.resolved is not None and t.resolved.parent == out for t in back.textures)


def test_scale_option_scales_everything_consistently(sample_scenes: dict[str, Scene],
                                                     tmp_path: Path) -> None:
    src = sample_scenes["mm3d_model_equal_test"]
    out = tmp_path / "scaled.glb"
    mm3d2x.write(src, out, scale=2.5)
    assert _independent_check(src, out, scale=2.5) > 0


# -- synthetic scenes --------------------------------------------------------------------

def _hand_scene() -> Scene:
    from test_gltf_writer import rigged_box

    return rigged_box()


def test_hand_built_scene_round_trip(tmp_path: Path) -> None:
    src = _hand_scene()
    for name in ("box.glb", "box.gltf"):
        mm3d2x.write(src, tmp_path / name)
        back, _ = mm3d2x.read(tmp_path / name)
        _assert_round_trip(src, back)
        assert _independent_check(src, tmp_path / name) == sum(
            c.frame_count for _cid, c in src.clips())


@pytest.mark.slow
def test_hypothesis_scenes_round_trip(tmp_path_factory: pytest.TempPathFactory) -> None:
    from hypothesis import HealthCheck, given, settings
    from strategies import scenes

    @settings(max_examples=40, deadline=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture,
                                     HealthCheck.too_slow])
    @given(scenes(with_editor=False))
    def run(scene: Scene) -> None:
        folder = tmp_path_factory.mktemp("hyp")
        mm3d2x.write(scene, folder / "s.glb")
        back, _ = mm3d2x.read(folder / "s.glb")
        if scene.triangle_count:
            _assert_round_trip(scene, back, tol_rel=2e-5)
            _independent_check(scene, folder / "s.glb")

    run()


def test_blended_point_round_trip(tmp_path: Path) -> None:
    src = _hand_scene()
    src.point_influences.joints[1, :2] = [0, 2]
    src.point_influences.weights[1, :2] = [0.25, 0.75]
    mm3d2x.write(src, tmp_path / "p.glb")
    back, _ = mm3d2x.read(tmp_path / "p.glb")
    _assert_round_trip(src, back)
    assert _independent_check(src, tmp_path / "p.glb") > 0
