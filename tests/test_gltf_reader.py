"""glTF reader on files other tools wrote: rest geometry against trimesh and against an
independent evaluation of the glTF data, posed vertices of clips against that
evaluation, morph clips, hand-made samplers (STEP, CUBICSPLINE), reports, bad input."""

from __future__ import annotations

import base64
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import foreign
from test_gltf_roundtrip import GltfData, posed_primitives

import mm3d2x
from mm3d2x import anim
from mm3d2x.report import MM3DError
from mm3d2x.scene import Scene

FOREIGN = ["BrainStem.glb", "CesiumMan.glb", "Fox.glb", "Horse.glb", "RiggedFigure.glb",
           "RiggedSimple.glb", "SimpleSkin.gltf"]


@pytest.fixture(scope="module")
def read_foreign() -> dict[str, tuple[Scene, mm3d2x.Report]]:
    return {name: mm3d2x.read(foreign(name)) for name in FOREIGN}


def _rows(corners: np.ndarray) -> np.ndarray:
    r = corners.reshape(-1, 9)
    return r[np.lexsort(r.T[::-1])]


@pytest.mark.parametrize("name", FOREIGN)
def test_rest_geometry_matches_trimesh(name: str, read_foreign: dict) -> None:
    import trimesh

    scene, report = read_foreign[name]
    loaded = trimesh.load(foreign(name), force="scene", process=False)
    mesh = loaded.to_mesh()
    theirs = np.asarray(mesh.vertices)[np.asarray(mesh.faces)]
    ours = scene.positions[scene.triangles]
    assert ours.shape == theirs.shape
    size = float(np.ptp(theirs.reshape(-1, 3), axis=0).max())
    if name == "RiggedSimple.glb":
        # Its inverse bind matrices bind the mesh in a space rotated against the mesh
        # node's transform: renderers draw the skin's result, trimesh the node
        # transform (it ignores skins). We follow the renderers and say so.
        assert report.has("skin-bind-space")
        assert np.abs(_rows(ours) - _rows(theirs)).max() > 0.01 * size
        return
    np.testing.assert_allclose(_rows(ours), _rows(theirs), atol=1e-6 * size)


def _canonical(tris: np.ndarray) -> set[tuple[int, int, int]]:
    """Triangles as vertex triples rotated to start at their smallest index (winding kept)."""
    k = np.argmin(tris, axis=1)
    rows = np.arange(tris.shape[0])
    rot = np.stack([tris[rows, k], tris[rows, (k + 1) % 3], tris[rows, (k + 2) % 3]], axis=1)
    return set(map(tuple, rot.tolist()))


@pytest.mark.parametrize("name", FOREIGN)
def test_rest_geometry_matches_rendered_rest_pose(name: str, read_foreign: dict) -> None:
    """Every vertex where the glTF skin (or node transform) draws it at rest, and every
    triangle joining the same vertices with the same winding."""
    scene, _ = read_foreign[name]
    data = GltfData(foreign(name))
    size = float(np.ptp(scene.positions, axis=0).max())
    mapping = _vertex_map(scene, data, size)
    ours = _canonical(scene.triangles)
    total = matched = 0
    for m in mapping:
        assert m.found.mean() > 0.99
        m.assert_close(scene.positions, m.rest, 2e-6 * size, "rest")
        prim = data.g.meshes[data.g.nodes[m.node].mesh].primitives[m.prim]
        idx = (data.accessor(prim.indices)[:, 0].astype(int) if prim.indices is not None
               else np.arange(m.rest.shape[0])).reshape(-1, 3)
        mapped = m.vid[idx]
        full = np.all(mapped >= 0, axis=1)
        total += idx.shape[0]
        matched += int(full.sum())
        assert _canonical(mapped[full]) <= ours
    assert total == scene.triangle_count
    assert matched >= 0.2 * total  # triangles whose corners are all unambiguous


class _Match:
    """glTF vertices of one primitive matched to scene vertices by rest position (on a
    fine grid): ``candidates`` (n, m) scene vertices sharing that position (-1 pads),
    ``vid`` the scene vertex when exactly one does, else -1."""

    def __init__(self, node: int, prim: int, candidates: np.ndarray, rest: np.ndarray) -> None:
        self.node, self.prim, self.candidates, self.rest = node, prim, candidates, rest
        single = (candidates >= 0).sum(axis=1) == 1
        self.vid = np.where(single, candidates[:, 0], -1)
        self.found = candidates[:, 0] >= 0

    def assert_close(self, scene_positions: np.ndarray, expected: np.ndarray,
                     atol: float, msg: str = "") -> None:
        """Each glTF vertex equals (one of) its scene vertices' positions."""
        ok = self.found
        cand = self.candidates[ok]
        pos = scene_positions[np.maximum(cand, 0)]
        err = np.linalg.norm(pos - expected[ok][:, None, :], axis=2)
        err[cand < 0] = np.inf
        worst = float(err.min(axis=1).max()) if err.size else 0.0
        assert worst <= atol, f"{msg}: off by {worst} (tolerance {atol})"


def _vertex_map(scene: Scene, data: GltfData, size: float) -> list[_Match]:
    grid = 1e-5 * size
    keys = np.round(scene.positions / grid).astype(np.int64)
    struct_t = [("", np.int64)] * 3
    order = np.lexsort(keys.T[::-1])
    sorted_keys = np.ascontiguousarray(keys[order]).view(struct_t).reshape(-1)
    out = []
    # The base shape: like trimesh, the reader ignores default morph weights (reported).
    for ni, pi, posed, _attrs in posed_primitives(data, None, 0.0, default_weights=False):
        base = np.round(posed / grid).astype(np.int64)
        cand = np.full((posed.shape[0], 1), -1, np.int64)
        # Neighbouring cells too: values within rounding noise of a cell boundary.
        for d in [(0, 0, 0)] + [(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1)
                                for c in (-1, 0, 1) if (a, b, c) != (0, 0, 0)]:
            todo = np.flatnonzero(cand[:, 0] < 0)
            if not todo.size:
                break
            k = np.ascontiguousarray(base[todo] + np.array(d)).view(struct_t).reshape(-1)
            lo = np.searchsorted(sorted_keys, k, side="left")
            hi = np.searchsorted(sorted_keys, k, side="right")
            width = int((hi - lo).max(initial=1))
            if width > cand.shape[1]:
                cand = np.pad(cand, ((0, 0), (0, width - cand.shape[1])), constant_values=-1)
            slots = lo[:, None] + np.arange(cand.shape[1])[None, :]
            cand[todo] = np.where(slots < hi[:, None], order[np.minimum(slots, len(order) - 1)],
                                  -1)
        out.append(_Match(ni, pi, cand, posed))
    return out


@pytest.mark.parametrize("name", ["CesiumMan.glb", "Fox.glb", "RiggedFigure.glb",
                                  "RiggedSimple.glb", "SimpleSkin.gltf", "BrainStem.glb"])
def test_posed_vertices_match_independent_evaluation(name: str, read_foreign: dict) -> None:
    scene, _ = read_foreign[name]
    data = GltfData(foreign(name))
    size = float(np.ptp(scene.positions, axis=0).max())
    mapping = _vertex_map(scene, data, size)
    assert all(m.found.mean() > 0.99 for m in mapping)
    assert len(scene.skeletal_clips) == len(data.g.animations)
    for ai, clip in enumerate(scene.skeletal_clips):
        fps = anim.clip_fps(clip)
        assert fps == 30.0
        frames = sorted({0, clip.frame_count // 3, clip.frame_count // 2, clip.frame_count - 1})
        for f in frames:
            t = f / fps
            ours = anim.vertex_positions(scene, clip, t)
            posed = {(ni, pi): p for ni, pi, p, _a in posed_primitives(data, ai, t)}
            for m in mapping:
                m.assert_close(ours, posed[(m.node, m.prim)], 1e-5 * size, f"{clip.name} t={t}")


def test_fox_has_its_three_named_clips(read_foreign: dict) -> None:
    scene, _ = read_foreign["Fox.glb"]
    assert [c.name for c in scene.skeletal_clips] == ["Survey", "Walk", "Run"]
    data = GltfData(foreign("Fox.glb"))
    for clip, a in zip(scene.skeletal_clips, data.g.animations, strict=True):
        end = max(float(data.accessor(s.input).max()) for s in a.samplers)
        # The one resampling grid (mm3d2x.anim.inverse): frames at k/30 s up to the
        # first at or past the clip's end, which holds the end pose.
        assert (clip.frame_count - 2) / 30 < end - 1e-6 and end <= (clip.frame_count - 1) / 30 + 1e-6


def test_morph_animation_becomes_a_frame_clip(read_foreign: dict) -> None:
    scene, report = read_foreign["Horse.glb"]
    assert report.has("attributes-dropped")  # COLOR_0
    assert report.has("morph-weights-ignored")  # its rest weights are not all zero
    data = GltfData(foreign("Horse.glb"))
    assert len(scene.frame_clips) == 1 and not scene.skeletal_clips
    clip = scene.frame_clips[0]
    size = float(np.ptp(scene.positions, axis=0).max())
    mapping = _vertex_map(scene, data, size)
    for f in (0, 7, clip.frame_count // 2, clip.frame_count - 1):
        t = f / anim.clip_fps(clip)
        ours = anim.vertex_positions(scene, clip, t)
        posed = {(ni, pi): p for ni, pi, p, _a in posed_primitives(data, 0, t)}
        for m in mapping:
            assert m.found.mean() > 0.99
            m.assert_close(ours, posed[(m.node, m.prim)], 1e-5 * size, f"frame {f}")


def test_reports_what_is_dropped(read_foreign: dict) -> None:
    scene, report = read_foreign["CesiumMan.glb"]
    assert not report.has("texture-missing") and not report.has("texture-unreadable")
    assert scene.textures and scene.textures[0].path.endswith(".jpg")
    data = GltfData(foreign("CesiumMan.glb"))  # pygltflib's reading, independent of ours
    (image,) = data.g.images
    assert scene.textures[0].data == data.view(image.bufferView)
    assert all(e.severity != "error" for e in report)


def test_bytes_input_equals_path_input() -> None:
    path = foreign("RiggedFigure.glb")
    a, _ = mm3d2x.read(path)
    b, _ = mm3d2x.read(path.read_bytes(), format=".glb")
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.triangles, b.triangles)
    assert [j.name for j in a.joints] == [j.name for j in b.joints]


def test_convert_glb_to_mm3d_on_the_command_line(tmp_path: Path) -> None:
    out = tmp_path / "fox.mm3d"
    proc = subprocess.run([sys.executable, "-m", "mm3d2x", str(foreign("Fox.glb")), str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    back, _ = mm3d2x.read(out)
    src, _ = mm3d2x.read(foreign("Fox.glb"))
    assert back.triangle_count == src.triangle_count
    assert [c.name for c in back.skeletal_clips] == ["Survey", "Walk", "Run"]
    size = float(np.ptp(src.positions, axis=0).max())
    np.testing.assert_allclose(back.positions, src.positions, atol=1e-6 * size)
    for clip_a, clip_b in zip(src.skeletal_clips, back.skeletal_clips, strict=True):
        assert clip_b.frame_count == clip_a.frame_count
        t = (clip_a.frame_count // 2) / 30
        # MM3D stores influence weights in whole percent: poses agree to that precision.
        np.testing.assert_allclose(anim.vertex_positions(back, clip_b, t),
                                   anim.vertex_positions(src, clip_a, t), atol=3e-3 * size)


# -- hand-made glTF: interpolation modes, animated scale, several skins ------------------

def _handmade(interpolation: str, *, animated_scale: bool = False) -> dict[str, Any]:
    """Two joints along +Y, a strip of 4 triangles weighted to them, one animation of
    the tip joint (rotation with the given interpolation, translation STEP)."""
    pos = np.array([[-0.5, 0, 0], [0.5, 0, 0], [-0.5, 1, 0], [0.5, 1, 0], [-0.5, 2, 0],
                    [0.5, 2, 0]], np.float32)
    idx = np.array([0, 1, 3, 0, 3, 2, 2, 3, 5, 2, 5, 4], np.uint16)
    joints = np.array([[0, 1, 0, 0]] * 6, np.uint8)
    weights = np.array([[1, 0, 0, 0], [1, 0, 0, 0], [0.5, 0.5, 0, 0], [0.5, 0.5, 0, 0],
                        [0, 1, 0, 0], [0, 1, 0, 0]], np.float32)
    ibm = np.array([np.eye(4), np.linalg.inv(np.array([[1, 0, 0, 0], [0, 1, 0, 1],
                                                       [0, 0, 1, 0], [0, 0, 0, 1.0]]))],
                   np.float32).transpose(0, 2, 1)
    times = np.array([0.0, 0.5, 1.0], np.float32)
    angles = np.array([0.0, 0.8, 1.5])
    quats = np.stack([np.zeros(3), np.zeros(3), np.sin(angles / 2), np.cos(angles / 2)],
                     axis=1).astype(np.float32)
    if interpolation == "CUBICSPLINE":
        tangents = np.array([[0, 0, 0.2, 0], [0, 0, 0.1, -0.05], [0, 0, 0, 0]], np.float32)
        rot_out = np.stack([tangents, quats, tangents], axis=1).reshape(-1, 4)
    else:
        rot_out = quats
    trans = np.array([[0, 1, 0], [0.2, 1, 0], [0, 1.3, 0]], np.float32)
    scale = np.array([[1, 1, 1], [1.5, 1, 1], [1, 1, 1]], np.float32)
    chunks, views, accessors = [], [], []

    def add(arr: np.ndarray, comp: int, type_: str, minmax: bool = False) -> int:
        offset = sum(len(c) for c in chunks)
        data = arr.tobytes()
        data += b"\0" * ((-len(data)) % 4)
        chunks.append(data)
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": arr.nbytes})
        acc = {"bufferView": len(views) - 1, "componentType": comp, "count": int(arr.shape[0]),
               "type": type_}
        if minmax:
            acc["min"] = arr.min(axis=0).tolist() if arr.ndim > 1 else [float(arr.min())]
            acc["max"] = arr.max(axis=0).tolist() if arr.ndim > 1 else [float(arr.max())]
        accessors.append(acc)
        return len(accessors) - 1

    a_pos = add(pos, 5126, "VEC3", True)
    a_idx = add(idx, 5123, "SCALAR")
    a_j = add(joints, 5121, "VEC4")
    a_w = add(weights, 5126, "VEC4")
    a_ibm = add(ibm.reshape(2, 16), 5126, "MAT4")
    a_t = add(times, 5126, "SCALAR", True)
    a_r = add(rot_out, 5126, "VEC4")
    a_tr = add(trans, 5126, "VEC3")
    a_s = add(scale, 5126, "VEC3")
    blob = b"".join(chunks)
    channels = [{"sampler": 0, "target": {"node": 2, "path": "rotation"}},
                {"sampler": 1, "target": {"node": 2, "path": "translation"}}]
    samplers = [{"input": a_t, "output": a_r, "interpolation": interpolation},
                {"input": a_t, "output": a_tr, "interpolation": "STEP"}]
    if animated_scale:
        channels.append({"sampler": 2, "target": {"node": 2, "path": "scale"}})
        samplers.append({"input": a_t, "output": a_s, "interpolation": "LINEAR"})
    return {
        "asset": {"version": "2.0", "generator": "hand"},
        "scene": 0, "scenes": [{"nodes": [0, 1]}],
        "nodes": [{"mesh": 0, "skin": 0, "name": "strip"},
                  {"name": "base", "children": [2]},
                  {"name": "tip", "translation": [0, 1, 0]}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": a_pos, "JOINTS_0": a_j,
                                                   "WEIGHTS_0": a_w}, "indices": a_idx}]}],
        "skins": [{"joints": [1, 2], "inverseBindMatrices": a_ibm}],
        "animations": [{"name": "bend", "channels": channels, "samplers": samplers}],
        "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64,"
                     + base64.b64encode(blob).decode()}],
        "bufferViews": views, "accessors": accessors,
    }


@pytest.mark.parametrize("interpolation", ["LINEAR", "STEP", "CUBICSPLINE"])
def test_interpolation_modes_are_resampled(interpolation: str, tmp_path: Path) -> None:
    path = tmp_path / "strip.gltf"
    path.write_text(json.dumps(_handmade(interpolation)))
    scene, report = mm3d2x.read(path, fps=24)
    clip = scene.skeletal_clips[0]
    assert (clip.name, clip.fps, clip.frame_count) == ("bend", 24.0, 25)
    data = GltfData(path)
    for f in range(clip.frame_count):
        t = f / 24
        ours = anim.vertex_positions(scene, clip, t)
        (_n, _p, theirs, _a), = posed_primitives(data, 0, t)
        np.testing.assert_allclose(ours, theirs, atol=1e-6, err_msg=f"frame {f}")
    assert not report.has("animated-scale-dropped")


def test_animated_scale_is_reported(tmp_path: Path) -> None:
    path = tmp_path / "strip.gltf"
    path.write_text(json.dumps(_handmade("LINEAR", animated_scale=True)))
    _scene, report = mm3d2x.read(path)
    assert report.has("animated-scale-dropped")


# -- bad input -------------------------------------------------------------------------------

@pytest.mark.parametrize("mutate,section", [
    (lambda d: d[:30], "header"),
    (lambda d: b"glTF" + d[4:8] + b"\xff\xff\x00\x00" + d[12:], "header"),
    (lambda d: b"glTF\x02\x00\x00\x00\x24\x00\x00\x00\x10\x00\x00\x00JSON{not json at all",
     "json"),
    (lambda d: b"not a gltf file at all", "json"),
])
def test_bad_input_raises_format_errors(mutate: Any, section: str, tmp_path: Path) -> None:
    data = foreign("RiggedSimple.glb").read_bytes()
    bad = tmp_path / "bad.glb"
    bad.write_bytes(mutate(data))
    with pytest.raises(MM3DError) as info:
        mm3d2x.read(bad)
    assert str(bad) in str(info.value)
    assert info.value.section == section


def test_accessor_past_its_buffer_is_reported(tmp_path: Path) -> None:
    doc = _handmade("LINEAR")
    doc["accessors"][0]["count"] = 1000
    path = tmp_path / "x.gltf"
    path.write_text(json.dumps(doc))
    with pytest.raises(MM3DError) as info:
        mm3d2x.read(path)
    assert info.value.section == "accessors[0]" and str(path) in str(info.value)
    doc = _handmade("LINEAR")
    doc["meshes"][0]["primitives"][0]["indices"] = 99
    path.write_text(json.dumps(doc))
    with pytest.raises(MM3DError):
        mm3d2x.read(path)


def test_compressed_geometry_is_refused(tmp_path: Path) -> None:
    doc = _handmade("LINEAR")
    doc["extensionsUsed"] = doc["extensionsRequired"] = ["EXT_mesh_gpu_instancing"]
    path = tmp_path / "instanced.gltf"
    path.write_text(json.dumps(doc))
    with pytest.raises(MM3DError) as info:
        mm3d2x.read(path)
    assert info.value.section == "extensionsRequired"
    doc["extensionsUsed"] = ["KHR_texture_transform"]
    doc["extensionsRequired"] = []
    path.write_text(json.dumps(doc))
    _scene, report = mm3d2x.read(path)
    assert report.has("extensions-ignored")


def test_rigidly_animated_meshes_become_joints(tmp_path: Path) -> None:
    """An unskinned mesh under an animated node (and a static copy of it): the
    animated node becomes a joint the mesh is bound to, so the clip still moves it."""
    doc = _handmade("CUBICSPLINE")
    prim = doc["meshes"][0]["primitives"][0]
    del prim["attributes"]["JOINTS_0"], prim["attributes"]["WEIGHTS_0"]
    del doc["skins"]
    doc["nodes"] = [{"mesh": 0, "name": "rigid", "translation": [0, 0.5, 0]},
                    {"name": "base", "children": [2]},
                    {"name": "tip", "translation": [0, 1, 0], "children": [0]},
                    {"mesh": 0, "name": "static", "translation": [5, 0, 0],
                     "scale": [2, 2, 2]}]
    doc["scenes"] = [{"nodes": [1, 3]}]
    path = tmp_path / "rigid.gltf"
    path.write_text(json.dumps(doc))
    scene, report = mm3d2x.read(path, fps=24)
    assert not report.has("node-animation-dropped")
    assert [j.name for j in scene.joints] == ["tip"]
    clip = scene.skeletal_clips[0]
    data = GltfData(path)
    size = float(np.ptp(scene.positions, axis=0).max())
    mapping = _vertex_map(scene, data, size)
    assert all(m.found.all() for m in mapping)
    for f in range(clip.frame_count):
        t = f / 24
        ours = anim.vertex_positions(scene, clip, t)
        posed = {(ni, pi): p for ni, pi, p, _a in posed_primitives(data, 0, t)}
        for m in mapping:
            m.assert_close(ours, posed[(m.node, m.prim)], 1e-6 * size, f"frame {f}")
    moved = anim.vertex_positions(scene, clip, 0.75)
    assert np.abs(moved - scene.positions).max() > 0.1  # the rigid copy does move


# -- the document through pygltflib, files only through the confinement ----------------

def _gltf_with_bin(tmp_path: Path) -> Path:
    """A .gltf + .bin pair as the writer makes them."""
    out = tmp_path / "cally.gltf"
    mm3d2x.convert(Path(__file__).parents[1] / "samples" / "cally" / "cally.mm3d", out)
    return out


def test_pygltflib_never_opens_a_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import pygltflib

    def refuse(*_args: Any, **_kwargs: Any) -> None:
        raise AssertionError("pygltflib was asked to open or probe a file")

    gltf = _gltf_with_bin(tmp_path)
    expected, _ = mm3d2x.read(gltf)
    for method in ("load", "load_json", "load_binary", "load_file_uri", "identify_uri",
                   "get_data_from_buffer_uri", "load_from_bytes"):
        monkeypatch.setattr(pygltflib.GLTF2, method, refuse)
    scene, _ = mm3d2x.read(gltf)  # the .bin beside it read through the confinement
    source, _ = mm3d2x.read(Path(__file__).parents[1] / "samples" / "cally" / "cally.mm3d")
    assert len(scene.triangles) == len(source.triangles) > 0
    np.testing.assert_array_equal(scene.positions, expected.positions)


def test_octet_stream_data_uri_reads_as_its_file(tmp_path: Path) -> None:
    gltf = _gltf_with_bin(tmp_path)
    external, _ = mm3d2x.read(gltf)
    tree = json.loads(gltf.read_text())
    bin_file = tmp_path / tree["buffers"][0]["uri"]
    tree["buffers"][0]["uri"] = ("data:application/octet-stream;base64,"
                                 + base64.b64encode(bin_file.read_bytes()).decode("ascii"))
    embedded = tmp_path / "embedded.gltf"
    embedded.write_text(json.dumps(tree))
    bin_file.unlink()  # nothing left on disk to fall back on
    scene, _ = mm3d2x.read(embedded)
    assert len(scene.positions) > 0
    np.testing.assert_array_equal(scene.positions, external.positions)
    np.testing.assert_array_equal(scene.triangles, external.triangles)


@pytest.mark.parametrize("text", [
    '{"asset": {"version": "2.0"}, "buffers": null}',
    '{"asset": {"version": "2.0"}, "buffers": [5]}',
    '{"asset": {"version": "2.0"}, "meshes": [{"primitives": 5}]}',
    '{"asset": {"version": "2.0"}, "buffers": [{"uri": "data:,ab", "byteLength": "x"}]}',
])
def test_document_shapes_pygltflib_cannot_take_are_clean_errors(text: str,
                                                                  tmp_path: Path) -> None:
    path = tmp_path / "bad.gltf"
    path.write_text(text)
    with pytest.raises(mm3d2x.report.FormatError):
        mm3d2x.read(path)
