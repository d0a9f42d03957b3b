"""glTF writer: Khronos validator on every sample and on synthetic scenes, trimesh
rest geometry, and the mapping rules of the issue (materials, mesh, skin, clips,
points, names, metadata, files)."""

from __future__ import annotations

import json
import math
import shutil
import struct
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import (
    ROOT,
    SAMPLE_FILES,
    SHARED_SAMPLES,
    gltf_validator_dir,
    read_glb,
    shared_file,
    shared_sample,
)
from PIL import Image

import mm3d2x
from mm3d2x import anim, normals
from mm3d2x.report import OutputError
from mm3d2x.scene import (
    FrameClip,
    Group,
    Influences,
    Joint,
    JointKeys,
    KeyTrack,
    Material,
    MaterialShading,
    Point,
    Scene,
    SkeletalClip,
    SourceInfo,
    Texture,
)

VALIDATE = ROOT / "tests" / "tools" / "gltf_validate.mjs"

#: Validator messages accepted below error/warning level, each with its reason.
ACCEPTED_INFOS = {
    # TEXCOORD_0 of primitives whose material is untextured: the scene's UVs are data
    # (an MM3D file stores them for every triangle) and are kept for round trips.
    # Also unused scene materials, kept so material indices survive a round trip.
    "UNUSED_OBJECT",
    # Source textures are embedded as they are; resizing them would alter the model.
    "IMAGE_NPOT_DIMENSIONS",
}


def validate(*paths: Path) -> list[dict[str, Any]]:
    """Run the Khronos validator on files; one result dict per file."""
    pkg = gltf_validator_dir()
    proc = subprocess.run(["node", str(VALIDATE), str(pkg), *map(str, paths)],
                          capture_output=True, text=True, timeout=120)
    results = [json.loads(line) for line in proc.stdout.splitlines() if line.strip()]
    assert len(results) == len(paths), proc.stderr
    return results


def assert_valid(*paths: Path) -> None:
    for res in validate(*paths):
        assert "fatal" not in res, res
        bad = [m for m in res["messages"]
               if m["severity"] < 2 or m["code"] not in ACCEPTED_INFOS]
        assert res["errors"] == 0 and res["warnings"] == 0 and not bad, (res["file"], bad)


def glb_json(path: Path) -> dict[str, Any]:
    return read_glb(path)[0]


def glb_accessor(path: Path, tree: dict[str, Any], index: int) -> np.ndarray:
    """Dense accessor values of a .glb (independent of the package's reader)."""
    data = path.read_bytes()
    (jlen,) = struct.unpack_from("<I", data, 12)
    blob = data[20 + jlen + 8:]
    acc = tree["accessors"][index]
    dt = {5121: np.uint8, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}[acc["componentType"]]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc["type"]]
    out = np.zeros((acc["count"], width), dt)
    if "bufferView" in acc:
        view = tree["bufferViews"][acc["bufferView"]]
        assert "byteStride" not in view
        out = np.frombuffer(blob, dt, count=acc["count"] * width,
                            offset=view.get("byteOffset", 0) + acc.get("byteOffset", 0)
                            ).reshape(-1, width).copy()
    if "sparse" in acc:
        sp = acc["sparse"]
        iv = tree["bufferViews"][sp["indices"]["bufferView"]]
        it = {5121: np.uint8, 5123: np.uint16, 5125: np.uint32}[sp["indices"]["componentType"]]
        idx = np.frombuffer(blob, it, count=sp["count"], offset=iv.get("byteOffset", 0))
        vv = tree["bufferViews"][sp["values"]["bufferView"]]
        out[idx.astype(int)] = np.frombuffer(blob, dt, count=sp["count"] * width,
                                             offset=vv.get("byteOffset", 0)).reshape(-1, width)
    return out


# -- a hand-built scene exercising what the samples lack ---------------------------------

def _texture(name: str) -> Path:
    return shared_file(SHARED_SAMPLES / name)


def rigged_box() -> Scene:
    """Two groups + ungrouped faces, a textured (alpha) clamped material, an opaque
    textured material with diffuse alpha < 1, names needing sanitising and colliding,
    three joints (two roots), an unweighted vertex, points attached and free, a
    skeletal clip with a late first key, an empty clip and a frame clip."""
    p = np.array([[x, y, z] for x in (0, 1) for y in (0, 2) for z in (0, 1)], float)
    tris = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                     [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    uvs = np.random.default_rng(1).random((12, 3, 2)).astype(np.float32).astype(float)
    s = Scene(name="box model", positions=p, triangles=tris, uvs=uvs)
    s.groups = [Group("g one", np.arange(6), material=0),
                Group("g.two", np.arange(6, 8), material=1, smoothness=0, smooth_angle=180),
                Group("g three", np.arange(8, 10), material=None)]
    s.materials = [
        Material("Red/1", diffuse=np.array([1, 0, 0, 1.0]), shininess=20,
                 emissive=np.array([0.1, 0.2, 0.3, 1.0]), shading=MaterialShading.TEXTURED,
                 texture=0, clamp_s=True),
        Material("Red/1", diffuse=np.array([0.2, 0.4, 0.6, 0.5]), shininess=0,
                 shading=MaterialShading.TEXTURED, texture=1, clamp_t=True),
        Material("unused colour", shading=MaterialShading.COLOR),
    ]
    s.textures = [Texture(".\\TEST_RGBA_UNCOMP.TGA",
                          _texture("mm3d_model_equal_test/test_rgba_uncomp.tga")),
                  Texture(".\\bird_skin.PNG", _texture("ms3d_bird/Bird_Skin.png"))]
    s.joints = [Joint("root", -1, np.array([0, 0, 0.3]), np.array([0.5, 0, 0.5])),
                Joint("tip", 0, np.array([0.1, 0.2, 0]), np.array([0, 1, 0])),
                Joint("tip", -1, np.array([0.0, 0.5, 0]), np.array([1, 1, 1.0]))]
    infl = Influences.empty(8)
    infl.joints[:4, 0] = 0
    infl.weights[:4, 0] = 0.6
    infl.joints[4:7, 0] = 1
    infl.weights[4:7, 0] = 1
    infl.joints[4:7, 1] = 0
    infl.weights[4:7, 1] = 0.3
    infl.joints[6, 2] = 2
    infl.weights[6, 2] = 0.7  # vertex 7 has no influence: stays at rest
    s.vertex_influences = infl
    s.points = [Point("tag/one", np.array([0, 0.5, 0]), np.array([0.5, 2, 0.5])),
                Point("free", np.array([0.3, 0, 0]), np.array([1, 1, 1.0]))]
    s.point_influences = Influences.empty(2)
    s.point_influences.joints[0, 0] = 1
    s.point_influences.weights[0, 0] = 1.0
    keys = JointKeys(rotation=KeyTrack(np.array([0, 5]), np.array([[0, 0, 0], [0, 0, 1.0]])),
                     translation=KeyTrack(np.array([3]), np.array([[0, 0.5, 0]])))
    keys2 = JointKeys(rotation=KeyTrack(np.array([2, 6]), np.array([[0.4, 0, 0], [0, 1.0, 0]])))
    s.skeletal_clips = [SkeletalClip("walk", fps=10, frame_count=8, loop=False, keys={1: keys}),
                        SkeletalClip("empty", frame_count=0),
                        SkeletalClip("spin", fps=24, frame_count=9, loop=True,
                                     keys={0: keys2, 2: keys2})]
    fp = np.stack([p + 0.1 * f for f in range(3)]).astype(np.float32)
    s.frame_clips = [FrameClip("wave", fps=5, frame_count=3, positions=fp,
                               point_rotations=np.zeros((3, 2, 3)),
                               point_positions=np.stack([np.array([[0, f, 0], [1, 1, f]], float)
                                                         for f in range(3)]))]
    s.metadata = [("k", "v"), ("k", "w"), ("ünï", "cödé")]
    s.source = SourceInfo(format="mm3d", version="1.7")
    return s


@pytest.fixture
def box() -> Scene:
    return rigged_box()


def _write(scene: Scene, path: Path, **kw: Any) -> tuple[dict[str, Any], mm3d2x.Report]:
    report = mm3d2x.write(scene, path, **kw)
    tree = glb_json(path) if path.suffix == ".glb" else json.loads(path.read_text("utf-8"))
    return tree, report


# -- validator -----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def written_samples(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, Path]]:
    out = {}
    for folder in sorted(SAMPLE_FILES):
        scene, _ = mm3d2x.read(shared_sample(folder))
        d = tmp_path_factory.mktemp(folder)
        mm3d2x.write(scene, d / f"{folder}.glb")
        mm3d2x.write(scene, d / f"{folder}.gltf")
        out[folder] = (d / f"{folder}.glb", d / f"{folder}.gltf")
    return out


@pytest.mark.external
def test_validator_accepts_every_sample(written_samples: dict[str, tuple[Path, Path]]) -> None:
    paths = [p for pair in written_samples.values() for p in pair]
    assert_valid(*paths)


@pytest.mark.external
def test_validator_accepts_synthetic_scenes(box: Scene, tmp_path: Path) -> None:
    paths = []
    for i, kw in enumerate([{}, {"vertex_anim": "linear", "morph_normals": True},
                            {"scale": 0.01, "normals": "vn"}, {"clips": ["spin"]}]):
        for ext in (".glb", ".gltf"):
            d = tmp_path / f"v{i}"
            d.mkdir(exist_ok=True)
            mm3d2x.write(box, d / f"box{ext}", **kw)
            paths.append(d / f"box{ext}")
    assert_valid(*paths)


@pytest.mark.external
def test_validator_accepts_random_scenes(tmp_path_factory: pytest.TempPathFactory) -> None:
    from hypothesis import HealthCheck, given, settings
    from strategies import scenes

    paths: list[Path] = []

    @settings(max_examples=15, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow])
    @given(scenes(with_editor=False))
    def collect(scene: Scene) -> None:
        d = tmp_path_factory.mktemp("rand")
        mm3d2x.write(scene, d / "s.glb")
        mm3d2x.write(scene, d / "s.gltf")
        paths.extend([d / "s.glb", d / "s.gltf"])

    collect()
    assert_valid(*paths)


# -- trimesh --------------------------------------------------------------------------------

def test_trimesh_rest_geometry_matches(written_samples: dict[str, tuple[Path, Path]]) -> None:
    import trimesh

    for folder, (glb, _gltf) in written_samples.items():
        scene, _ = mm3d2x.read(shared_sample(folder))
        loaded = trimesh.load(glb, force="scene", process=False)
        mesh = loaded.to_mesh()
        ours = scene.positions.astype(np.float32).astype(np.float64)[scene.triangles]
        theirs = np.asarray(mesh.vertices)[np.asarray(mesh.faces)]
        assert theirs.shape == ours.shape, folder
        a = ours.reshape(-1, 9)
        b = theirs.reshape(-1, 9)
        np.testing.assert_allclose(b[np.lexsort(b.T[::-1])], a[np.lexsort(a.T[::-1])],
                                   atol=1e-6, err_msg=folder)


# -- materials --------------------------------------------------------------------------------

def test_material_mapping(box: Scene, tmp_path: Path) -> None:
    tree, report = _write(box, tmp_path / "m.glb")
    mats = tree["materials"]
    assert len(mats) == 4  # 3 scene materials + the default grey
    red, blue, unused, default = mats
    assert red["pbrMetallicRoughness"]["baseColorFactor"] == [1.0, 0.0, 0.0, 1.0]
    assert red["pbrMetallicRoughness"]["metallicFactor"] == 0.0
    assert red["pbrMetallicRoughness"]["roughnessFactor"] == pytest.approx(math.sqrt(2 / 22))
    assert blue["pbrMetallicRoughness"]["roughnessFactor"] == pytest.approx(1.0)
    assert red["emissiveFactor"] == pytest.approx([0.1, 0.2, 0.3])
    # Transparency from the image pixels only: the RGBA TGA has alpha < 255, the PNG
    # is opaque even though the material's diffuse alpha is 0.5.
    assert red["alphaMode"] == "BLEND"
    assert "alphaMode" not in blue
    assert blue["pbrMetallicRoughness"]["baseColorFactor"][3] == 1.0
    assert red["extras"]["diffuse"] == [1.0, 0.0, 0.0, 1.0]
    assert blue["extras"]["diffuse"][3] == 0.5
    assert red["extras"]["shininess"] == 20.0 and red["extras"]["shading"] == 0
    assert red["name"] != blue["name"] and red["extras"]["name"] == blue["extras"]["name"]
    assert "baseColorTexture" not in unused["pbrMetallicRoughness"]
    # Default grey (spec 9.5), not glTF's implicit white metallic default.
    assert default["pbrMetallicRoughness"]["baseColorFactor"] == pytest.approx([0.8, 0.8, 0.8, 1])
    assert default["pbrMetallicRoughness"]["metallicFactor"] == 0.0
    prims = tree["meshes"][0]["primitives"]
    assert all("material" in p for p in prims)
    by_group = {p["extras"]["group"]: p["material"] for p in prims}
    assert by_group == {0: 0, 1: 1, 2: 3, -1: 3}
    # Samplers: clamp bits → CLAMP_TO_EDGE, else REPEAT; LINEAR filters.
    samplers = [tree["samplers"][tree["textures"][m["pbrMetallicRoughness"]["baseColorTexture"]
                                                  ["index"]]["sampler"]] for m in (red, blue)]
    assert (samplers[0]["wrapS"], samplers[0]["wrapT"]) == (33071, 10497)
    assert (samplers[1]["wrapS"], samplers[1]["wrapT"]) == (10497, 33071)
    assert all(s["magFilter"] == 9729 and s["minFilter"] == 9729 for s in samplers)
    # The TGA became PNG; the PNG is embedded byte for byte.
    images = tree["images"]
    assert [i["mimeType"] for i in images] == ["image/png", "image/png"]
    data = (tmp_path / "m.glb").read_bytes()
    png = box.textures[1].resolved.read_bytes()  # type: ignore[union-attr]
    assert png in data


@pytest.mark.external
def test_missing_texture_is_a_warning(box: Scene, tmp_path: Path) -> None:
    box.textures[0] = Texture(".\\gone.tga", None)
    box.materials.append(Material("broken index", shading=MaterialShading.TEXTURED, texture=7))
    box.groups[2].material = 3
    tree, report = _write(box, tmp_path / "m.glb")
    assert report.has("texture-missing") and report.has("material-no-texture")
    assert "baseColorTexture" not in tree["materials"][0]["pbrMetallicRoughness"]
    assert "baseColorTexture" not in tree["materials"][3]["pbrMetallicRoughness"]
    assert_valid(tmp_path / "m.glb")
    bad = tmp_path / "bad.tga"
    bad.write_bytes(b"garbage")
    box.textures[0] = Texture("bad.tga", bad)
    _tree, report = _write(box, tmp_path / "m2.glb")
    assert report.has("texture-unreadable")


# -- mesh --------------------------------------------------------------------------------------

def test_mesh_attributes(box: Scene, tmp_path: Path) -> None:
    path = tmp_path / "m.glb"
    tree, _ = _write(box, path)
    prims = tree["meshes"][0]["primitives"]
    assert [p["extras"]["group"] for p in prims] == [0, 1, 2, -1]  # ungrouped last
    final = normals.corner_normals(box).final
    tri_order = [np.arange(6), np.arange(6, 8), np.arange(8, 10), np.arange(10, 12)]
    for prim, tris in zip(prims, tri_order, strict=True):
        acc = tree["accessors"][prim["indices"]]
        assert acc["componentType"] == 5121  # fewer than 255 vertices: uint8
        idx = glb_accessor(path, tree, prim["indices"]).reshape(-1, 3).astype(int)
        pos = glb_accessor(path, tree, prim["attributes"]["POSITION"])
        pacc = tree["accessors"][prim["attributes"]["POSITION"]]
        assert pacc["min"] == pos.min(axis=0).tolist() and pacc["max"] == pos.max(axis=0).tolist()
        uv = glb_accessor(path, tree, prim["attributes"]["TEXCOORD_0"])
        nrm = glb_accessor(path, tree, prim["attributes"]["NORMAL"])
        np.testing.assert_allclose(pos[idx], box.positions[box.triangles[tris]], atol=1e-7)
        np.testing.assert_allclose(uv[idx][..., 0], box.uvs[tris][..., 0], atol=1e-7)
        np.testing.assert_allclose(uv[idx][..., 1], 1.0 - box.uvs[tris][..., 1], atol=1e-7)
        np.testing.assert_allclose(nrm[idx], final[tris], atol=1e-6)
        # Welded: no two vertices share (position, uv, normal).
        rows = np.concatenate([pos, uv, nrm], axis=1)
        assert np.unique(rows, axis=0).shape[0] == rows.shape[0]
    # normals="vn" selects the unblended normals (they differ for smoothness 0).
    tree2, _ = _write(box, tmp_path / "vn.glb", normals="vn")
    prim = tree2["meshes"][0]["primitives"][1]
    idx = glb_accessor(tmp_path / "vn.glb", tree2, prim["indices"]).reshape(-1, 3).astype(int)
    nrm = glb_accessor(tmp_path / "vn.glb", tree2, prim["attributes"]["NORMAL"])
    vn = normals.corner_normals(box).vn
    np.testing.assert_allclose(nrm[idx], vn[6:8], atol=1e-6)
    assert not np.allclose(vn[6:8], final[6:8], atol=1e-3)


def test_large_meshes_use_wider_indices(tmp_path: Path) -> None:
    n = 400  # 400 triangles with their own vertices → 1200 vertices: uint16
    pos = np.random.default_rng(2).random((n * 3, 3))
    scene = Scene(positions=pos, triangles=np.arange(n * 3).reshape(n, 3),
                  uvs=np.zeros((n, 3, 2)))
    tree, _ = _write(scene, tmp_path / "big.glb")
    prim = tree["meshes"][0]["primitives"][0]
    assert tree["accessors"][prim["indices"]]["componentType"] == 5123


# -- skin --------------------------------------------------------------------------------------

def test_skin(box: Scene, tmp_path: Path) -> None:
    path = tmp_path / "s.glb"
    tree, _ = _write(box, path)
    skin = tree["skins"][0]
    nodes = tree["nodes"]
    joints = skin["joints"]
    assert len(joints) == 4  # 3 joints + the rest root (two roots, unweighted vertex)
    rest_root = joints[3]
    assert nodes[rest_root]["extras"]["mm3d_role"] == "rest_root"
    assert skin["skeleton"] == rest_root
    assert "translation" not in nodes[rest_root] and "rotation" not in nodes[rest_root]
    assert sorted(nodes[rest_root]["children"]) == sorted([joints[0], joints[2]])
    scene_nodes = tree["scenes"][0]["nodes"]
    mesh_node = next(i for i, n in enumerate(nodes) if "mesh" in n)
    assert mesh_node in scene_nodes and rest_root in scene_nodes
    # Names sanitised and made unique, originals in extras.
    assert [nodes[j]["name"] for j in joints[:3]] == ["root", "tip", "tip_1"]
    assert [nodes[j]["extras"]["name"] for j in joints[:3]] == ["root", "tip", "tip"]
    # Rest TRS from the joint's local transform.
    np.testing.assert_allclose(nodes[joints[1]]["translation"], [0, 1, 0])
    np.testing.assert_allclose(nodes[joints[1]]["rotation"],
                               anim.euler_to_quat(box.joints[1].rotation), atol=1e-7)
    ibm = glb_accessor(path, tree, skin["inverseBindMatrices"]).reshape(-1, 4, 4)
    assert np.all(ibm[:, :, 3] == [0, 0, 0, 1])  # column-major: last row
    world = anim.rest_world_matrices(box)
    np.testing.assert_allclose(np.swapaxes(ibm[:3], 1, 2) @ world, np.eye(4)[None].repeat(3, 0),
                               atol=1e-6)
    np.testing.assert_array_equal(ibm[3], np.eye(4))
    for prim in tree["meshes"][0]["primitives"]:
        jacc = tree["accessors"][prim["attributes"]["JOINTS_0"]]
        assert jacc["componentType"] == 5121
        w = glb_accessor(path, tree, prim["attributes"]["WEIGHTS_0"])
        assert np.all(np.abs(w.sum(axis=1, dtype=np.float32) - 1) <= 2e-7)
        j = glb_accessor(path, tree, prim["attributes"]["JOINTS_0"]).astype(int)
        pair = glb_accessor(path, tree, prim["attributes"]["_MM3D_VERTEX"]).astype(int)
        vid = pair[:, 0] + 65536 * pair[:, 1]
        at_rest = vid == 7
        assert np.all(j[at_rest, 0] == 3) and np.all(w[at_rest, 0] == 1)
        _ej, ew = anim.effective_weights(box.vertex_influences)
        np.testing.assert_allclose(np.sort(w[~at_rest], axis=1),
                                   np.sort(ew[vid[~at_rest]], axis=1), atol=1e-7)
    # The rest root is never animated.
    for a in tree["animations"]:
        assert all(c["target"]["node"] != rest_root for c in a["channels"])


def test_no_rest_root_when_not_needed(tmp_path: Path) -> None:
    scene, _ = mm3d2x.read(shared_sample("ms3d_bird"))
    tree, _ = _write(scene, tmp_path / "b.glb")
    skin = tree["skins"][0]
    assert len(skin["joints"]) == len(scene.joints)
    roots = [j for j, joint in enumerate(scene.joints) if joint.parent < 0]
    assert skin["skeleton"] == skin["joints"][roots[0]]


# -- clips -------------------------------------------------------------------------------------

def test_skeletal_animations(box: Scene, tmp_path: Path) -> None:
    path = tmp_path / "a.glb"
    tree, report = _write(box, path)
    names = [a["name"] for a in tree["animations"]]
    assert names == ["walk", "spin", "wave"]
    assert report.has("clip-empty")  # "empty" has 0 frames
    walk = tree["animations"][0]
    ex = walk["extras"]
    assert (ex["fps"], ex["frame_count"], ex["loop"], ex["clip_id"]) == (10.0, 8, False,
                                                                         "skeletal_0")
    assert ex["effective_loop"] is False
    times = glb_accessor(path, tree, walk["samplers"][0]["input"])[:, 0]
    # Key times are the float32 at or just before each exact time (never after it).
    assert times[0] == 0 and times[-1] <= 0.8 and 0.8 - times[-1] < 1e-7
    assert np.all(np.diff(times) > 0)
    # Frames f/fps are all sampled, plus extra samples just before the late first keys.
    gap = (np.arange(9) / 10)[:, None] - times.astype(np.float64)[None, :]
    assert (((gap >= 0) & (gap < 1e-7)).any(axis=1)).all()
    assert len(times) > 9
    assert {s["interpolation"] for s in walk["samplers"]} == {"LINEAR"}
    joint_nodes = tree["skins"][0]["joints"]
    targets = {(c["target"]["node"], c["target"]["path"]) for c in walk["channels"]}
    baked = anim.animated_joints(box)
    assert {(joint_nodes[j], p) for j in baked for p in ("translation", "rotation")} <= targets
    # Quaternions sign-continuous.
    for s, c in zip(walk["samplers"], walk["channels"], strict=True):
        if c["target"]["path"] == "rotation":
            q = glb_accessor(path, tree, s["output"])
            assert np.all(np.sum(q[1:] * q[:-1], axis=1) >= 0)
    # Selection of clips.
    tree2, _ = _write(box, tmp_path / "sel.glb", clips=["frame:wave", "spin"])
    assert [a["name"] for a in tree2["animations"]] == ["spin", "wave"]


def test_frame_clip_morph_targets(box: Scene, tmp_path: Path) -> None:
    path = tmp_path / "f.glb"
    tree, _ = _write(box, path)
    mesh = tree["meshes"][0]
    assert mesh["weights"] == [0.0, 0.0, 0.0]
    assert all(len(p["targets"]) == 3 for p in mesh["primitives"])
    wave = tree["animations"][2]
    assert wave["extras"]["target_offset"] == 0 and wave["extras"]["frame_count"] == 3
    wchan = next(c for c in wave["channels"] if c["target"]["path"] == "weights")
    sampler = wave["samplers"][wchan["sampler"]]
    assert sampler["interpolation"] == "STEP"
    times = glb_accessor(path, tree, sampler["input"])[:, 0]
    # Stepped keys must not land after f/fps: a player at exactly f/fps shows frame f.
    exact = np.array([0, 0.2, 0.4, 0.6])
    assert (times.astype(np.float64) <= exact).all()
    assert (exact - times.astype(np.float64) < 1e-7).all()
    w = glb_accessor(path, tree, sampler["output"]).reshape(4, 3)
    # one-hot f at f/fps; the end sample at T holds the frame shown at T (non-looping: last)
    np.testing.assert_array_equal(w, [[1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 1]])
    prim = mesh["primitives"][0]
    delta = glb_accessor(path, tree, prim["targets"][2]["POSITION"])
    np.testing.assert_allclose(delta, 0.2, atol=1e-6)
    # Point channels of the frame clip: STEP.
    points = [i for i, n in enumerate(tree["nodes"]) if n.get("extras", {}).get("mm3d_role")
              == "point"]
    assert {c["target"]["node"] for c in wave["channels"]} >= set(points)
    # Linear mode and no vertex animation.
    tree2, _ = _write(box, tmp_path / "l.glb", vertex_anim="linear")
    assert {s["interpolation"] for s in tree2["animations"][2]["samplers"]} == {"LINEAR"}
    tree3, report = _write(box, tmp_path / "n.glb", vertex_anim="none")
    assert "targets" not in tree3["meshes"][0]["primitives"][0]
    assert [a["name"] for a in tree3["animations"]] == ["walk", "spin"]
    assert report.has("frame-clip-skipped")
    tree4, _ = _write(box, tmp_path / "mn.glb", morph_normals=True)
    assert all("NORMAL" in t for t in tree4["meshes"][0]["primitives"][0]["targets"])


def test_many_targets_warn_and_weights_go_sparse(tmp_path: Path) -> None:
    scene, _ = mm3d2x.read(shared_sample("md2_faerie"))
    path = tmp_path / "f.glb"
    tree, report = _write(scene, path)
    assert report.has("morph-targets-many")
    total = sum(c.frame_count for c in scene.frame_clips)
    assert len(tree["meshes"][0]["primitives"][0]["targets"]) == total
    for a in tree["animations"]:
        wchan = next(c for c in a["channels"] if c["target"]["path"] == "weights")
        acc = tree["accessors"][a["samplers"][wchan["sampler"]]["output"]]
        assert "sparse" in acc and acc["sparse"]["count"] == a["extras"]["frame_count"] + 1
        dense = glb_accessor(path, tree, a["samplers"][wchan["sampler"]]["output"])
        rows = dense.reshape(-1, total)
        assert np.all(rows.sum(axis=1) == 1)
        off = a["extras"]["target_offset"]
        assert np.argmax(rows[0]) == off


# -- points ------------------------------------------------------------------------------------

def test_points(box: Scene, tmp_path: Path) -> None:
    tree, _ = _write(box, tmp_path / "p.glb")
    nodes = tree["nodes"]
    pts = {n["extras"]["name"]: (i, n) for i, n in enumerate(nodes)
           if n.get("extras", {}).get("mm3d_role") == "point"}
    assert set(pts) == {"tag/one", "free"}
    i_tag, tag = pts["tag/one"]
    assert tag["name"] == "tag_one"
    joint_node = tree["skins"][0]["joints"][1]
    assert i_tag in nodes[joint_node]["children"]
    # Constant local transform A_j⁻¹ · P.
    local = np.linalg.inv(anim.rest_world_matrices(box)[1]) @ anim.rest_point_matrices(box)[0]
    np.testing.assert_allclose(tag.get("translation", [0, 0, 0]), local[:3, 3], atol=1e-6)
    i_free, _free = pts["free"]
    assert i_free in tree["scenes"][0]["nodes"]


@pytest.mark.external
def test_blended_points_get_baked_channels(box: Scene, tmp_path: Path) -> None:
    box.point_influences.joints[1, :2] = [0, 2]
    box.point_influences.weights[1, :2] = [0.5, 0.5]
    tree, _ = _write(box, tmp_path / "p.glb")
    free = next(i for i, n in enumerate(tree["nodes"])
                if n.get("extras", {}).get("name") == "free")
    walk = tree["animations"][0]
    assert {c["target"]["path"] for c in walk["channels"] if c["target"]["node"] == free} == {
        "translation", "rotation"}
    assert_valid(tmp_path / "p.glb")


# -- metadata, names, files ------------------------------------------------------------------

def test_asset_extras_and_dropped_editor_data(tmp_path: Path) -> None:
    scene, _ = mm3d2x.read(shared_sample("mm3d_model_equal_test"))
    tree, report = _write(scene, tmp_path / "e.glb")
    ex = tree["asset"]["extras"]
    assert ex["mm3d_metadata"] == [list(p) for p in scene.metadata]
    assert ex["source_format"] == scene.source.format
    assert ex["source_version"] == scene.source.version
    assert ex["converter"] == f"mm3d2x {mm3d2x.__version__}"
    entry = next(e for e in report.entries if e.code == "editor-data-dropped")
    assert entry.severity == "info" and "projection" in entry.message
    assert "canvas" in entry.message


def test_output_is_deterministic(box: Scene, tmp_path: Path) -> None:
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        mm3d2x.write(box, tmp_path / name / "x.glb")
        mm3d2x.write(box, tmp_path / name / "x.gltf")
    files = sorted(p for p in (tmp_path / "a").rglob("*") if p.is_file())
    assert files
    for f in files:
        assert f.read_bytes() == (tmp_path / "b" / f.relative_to(tmp_path / "a")).read_bytes(), f


@pytest.mark.external
def test_gltf_files_beside_the_output(box: Scene, tmp_path: Path) -> None:
    other = tmp_path / "other"
    other.mkdir()
    # Texture names that collide case-insensitively and need sanitising.
    a = tmp_path / "Skin #1.png"
    b = other / "skin #1.PNG"
    Image.new("RGB", (2, 2), (255, 0, 0)).save(a)
    Image.new("RGB", (2, 2), (0, 255, 0)).save(b, format="PNG")
    box.textures = [Texture(".\\SKIN #1.png", a), Texture("other\\skin #1.PNG", b)]
    out = tmp_path / "out dir"
    out.mkdir()
    tree, _ = _write(box, out / "my model.gltf")
    files = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    uris = [i["uri"] for i in tree["images"]]
    assert tree["buffers"][0]["uri"] == "my_model.bin"
    assert files == sorted(["my model.gltf", "my_model.bin", "my_model_textures/Skin__1.png",
                            "my_model_textures/skin__1_1.png"])
    assert uris == ["my_model_textures/Skin__1.png", "my_model_textures/skin__1_1.png"]
    assert (out / "my_model_textures" / "Skin__1.png").read_bytes() == a.read_bytes()
    assert_valid(out / "my model.gltf")
    # Percent-encoding of what remains unusual (non-ASCII letters are kept).
    accented = tmp_path / "é.png"
    shutil.copy(a, accented)
    box.textures = [Texture("é.png", accented), Texture("x", b)]
    tree, _ = _write(box, out / "u.gltf")
    assert tree["images"][0]["uri"] == "u_textures/%C3%A9.png"
    assert (out / "u_textures" / "é.png").is_file()


def test_output_is_atomic(box: Scene, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from mm3d2x import atomic

    calls = {"n": 0}
    real = atomic.Staging.write_bytes

    def failing(self: Any, rel: Any, data: bytes) -> Path:
        calls["n"] += 1
        if calls["n"] == 2:
            raise OSError(28, "No space left on device")
        return real(self, rel, data)

    monkeypatch.setattr(atomic.Staging, "write_bytes", failing)
    with pytest.raises(OutputError) as info:
        mm3d2x.write(box, tmp_path / "x.gltf")
    assert "No space left" in str(info.value) and "x.gltf" in str(info.value)
    assert list(tmp_path.iterdir()) == []
    monkeypatch.undo()
    with pytest.raises(OutputError):
        mm3d2x.write(box, tmp_path / "missing" / "x.glb")


def test_sample_texture_files_are_converted(tmp_path: Path) -> None:
    scene, _ = mm3d2x.read(shared_sample("md3_teleporter"))
    tree, _ = _write(scene, tmp_path / "t.gltf")
    assert sorted(i["uri"] for i in tree["images"]) == ["t_textures/telepad.jpg",
                                                        "t_textures/telepadparts.png"]
    jpg = SHARED_SAMPLES / "md3_teleporter" / "telepad.jpg"
    assert (tmp_path / "t_textures" / "telepad.jpg").read_bytes() == jpg.read_bytes()


# -- naming helpers (shared with the USD backend) ---------------------------------------

def test_unique_names_keep_first_holder_and_skip_taken_suffixes() -> None:
    from mm3d2x.naming import gltf_safe_name, unique_names

    names = ["a", "a", "a_1", "", "x/y", "x_y", ""]
    out = unique_names(names, gltf_safe_name)
    assert out == ["a", "a_2", "a_1", "unnamed", "x_y", "x_y_1", "unnamed_1"]
    assert len(set(out)) == len(out)
    assert unique_names(["b", "b"], str.upper) == ["B", "B_1"]


def test_usd_identifiers_are_valid() -> None:
    from hypothesis import given, settings
    from hypothesis import strategies as st
    from pxr import Sdf

    from mm3d2x.naming import unique_names, usd_identifier

    @settings(max_examples=200, deadline=None, database=None)
    @given(st.lists(st.text(max_size=12), max_size=6))
    def check(names: list[str]) -> None:
        out = unique_names(names, usd_identifier)
        assert all(Sdf.Path.IsValidIdentifier(n) for n in out), out
        assert len(set(out)) == len(out)

    check()
    assert usd_identifier("1é b") == "_1e_b"


def test_gltf_safe_names_have_no_binding_separators() -> None:
    from mm3d2x.naming import gltf_safe_name

    assert gltf_safe_name(" joint.1/[a]:b\\c\n ") == "joint_1__a__b_c"
    assert gltf_safe_name("   ", "fallback") == "fallback"
    assert gltf_safe_name("ünïcode ok") == "ünïcode ok"


@pytest.mark.external
def test_textures_naming_one_file_share_an_image(box: Scene, tmp_path: Path) -> None:
    box.textures.append(Texture(".\\test_rgba_uncomp.tga", box.textures[0].resolved))
    box.materials[2] = Material("same file", shading=MaterialShading.TEXTURED, texture=2)
    tree, _ = _write(box, tmp_path / "d.glb")
    assert len(tree["images"]) == 2
    tex = [m["pbrMetallicRoughness"]["baseColorTexture"]["index"] for m in tree["materials"][:3]]
    assert tree["textures"][tex[0]]["source"] == tree["textures"][tex[2]]["source"]
    assert_valid(tmp_path / "d.glb")


@pytest.mark.external
def test_non_finite_numbers_are_written_as_zero(box: Scene, tmp_path: Path) -> None:
    box.positions[0] = np.nan
    box.joints[1].rotation[0] = np.inf
    box.frame_clips[0].positions[1, 2] = np.nan
    box.skeletal_clips[0].keys[1].rotation.values[1, 2] = np.nan
    box.materials[0].diffuse = np.array([np.nan, 0.5, 2.0, 1.0])
    tree, report = _write(box, tmp_path / "nan.glb")
    assert report.has("non-finite-zeroed")
    assert np.isnan(box.positions[0]).all()  # the caller's scene is left alone
    assert tree["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] == [0, 0.5, 1, 1]
    assert_valid(tmp_path / "nan.glb")


def test_accessor_runs_lay_out_the_buffer_as_one_accessor_at_a_time() -> None:
    """Morph targets and animation channels are written as runs of accessors in one
    write: the JSON and the bytes are those of one ``add_accessor`` call per accessor."""
    from mm3d2x.gltf.write.buffer import ARRAY_BUFFER, GltfBuilder

    rng = np.random.default_rng(4)
    counts = [5, 0, 3, 7, 1, 4]
    bounds = [True, False, True, True, False, True]
    rows = (rng.normal(size=(sum(counts), 3)) * [1, -1e-3, 1e4]).astype(np.float32)
    rows[2] = -0.0
    single, runs = GltfBuilder(), GltfBuilder()
    for b in (single, runs):
        b.add_view(b"\x01\x02\x03")  # leaves the buffer unaligned
    start = 0
    for count, bound in zip(counts, bounds, strict=True):
        single.add_accessor(rows[start:start + count], target=ARRAY_BUFFER, min_max=bound)
        start += count
    assert runs.add_accessor_runs(rows, counts, bounds, target=ARRAY_BUFFER) == list(range(6))
    channels = [rng.normal(size=(6, 3)).astype(np.float32),
                rng.normal(size=(6, 4)).astype(np.float32), np.arange(6, dtype=np.uint8)]
    for values in channels:
        single.add_accessor(values)
    assert runs.add_accessor_sequence(channels) == [6, 7, 8]
    assert json.dumps(runs.json) == json.dumps(single.json)
    assert b"".join(runs.chunks()) == b"".join(single.chunks())
    assert runs.length == single.length
