"""Files we write, opened by the reference program: its OBJ export of them must show
our geometry (positions, faces, texture coordinates, group materials)."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import foreign, mm3d_program, shared_sample

import mm3d2x
from mm3d2x.mm3d.read.reader import read_mm3d
from mm3d2x.mm3d.write.writer import write_mm3d
from mm3d2x.scene import Group, Material, MaterialShading, Scene, Texture

pytestmark = pytest.mark.external

#: The OBJ export prints six decimals.
OBJ_TOLERANCE = 1e-6


def program_obj(model: Path, workdir: Path) -> str:
    """The program's OBJ export of a copy of ``model`` (the program overwrites beside
    its input, so it only ever sees the copy)."""
    workdir.mkdir()
    copy = workdir / "copy.mm3d"
    shutil.copyfile(model, copy)
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    subprocess.run([mm3d_program(), "--convert", "obj", copy.name], cwd=workdir, env=env,
                   check=True, timeout=120, capture_output=True)
    return (workdir / "copy.obj").read_text(encoding="utf-8", errors="replace")


def parse_obj(text: str) -> tuple[np.ndarray, np.ndarray, list[tuple[str, list[list[int]]]]]:
    """Positions, texture coordinates and faces (vertex and vt indices, 0-based) with
    the material each face is drawn with."""
    v, vt, faces = [], [], []
    material = ""
    for line in text.splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            v.append([float(x) for x in parts[1:4]])
        elif parts[0] == "vt":
            vt.append([float(x) for x in parts[1:3]])
        elif parts[0] == "usemtl":
            material = parts[1] if len(parts) > 1 else ""
        elif parts[0] == "f":
            corners = [[int(i) - 1 for i in c.split("/")[:2]] for c in parts[1:]]
            faces.append((material, corners))
    return np.array(v).reshape(-1, 3), np.array(vt).reshape(-1, 2), faces


def assert_obj_shows(scene: Scene, text: str) -> None:
    positions, uvs, faces = parse_obj(text)
    assert np.abs(positions - scene.positions).max() <= OBJ_TOLERANCE
    assert len(faces) == scene.triangle_count
    material_of = {}
    for g in scene.groups:
        name = scene.materials[g.material].name if g.material is not None else ""
        material_of.update({int(t): name for t in g.triangles})

    ours = sorted((tuple(int(i) for i in scene.triangles[t]), material_of.get(t, ""), t)
                  for t in range(scene.triangle_count))
    theirs = sorted((tuple(c[0] for c in corners), mat, i) for i, (mat, corners) in enumerate(faces))
    assert [o[:2] for o in ours] == [f[:2] for f in theirs]
    ours_uv = scene.uvs[[o[2] for o in ours]]
    theirs_uv = np.array([uvs[[c[1] for c in faces[f[2]][1]]] for f in theirs]).reshape(-1, 3, 2)
    assert np.abs(ours_uv - theirs_uv).max() <= OBJ_TOLERANCE


def synthetic_scene() -> Scene:
    rng = np.random.default_rng(7)
    grid = np.array([[x, y, 0.25 * x * y] for y in range(4) for x in range(5)], dtype=np.float64)
    positions = (grid + rng.normal(scale=0.1, size=grid.shape)).astype(np.float32).astype(np.float64)
    tris = []
    for y in range(3):
        for x in range(4):
            a = 5 * y + x
            tris += [[a, a + 1, a + 5], [a + 1, a + 6, a + 5]]
    t = len(tris)
    uvs = rng.uniform(-1, 2, size=(t, 3, 2)).astype(np.float32).astype(np.float64)
    return Scene(
        positions=positions, triangles=np.array(tris), uvs=uvs,
        groups=[Group("front", np.arange(0, 10), material=1, smoothness=200, smooth_angle=60),
                Group("back", np.arange(10, 20), material=0)],  # 20.. ungrouped
        materials=[Material("plain", shading=MaterialShading.COLOR),
                   Material("skin", shading=MaterialShading.TEXTURED, texture=0)],
        textures=[Texture(".\\skin.png")])


def test_program_reads_a_synthetic_scene_we_wrote(tmp_path: Path) -> None:
    scene = synthetic_scene()
    model = tmp_path / "synthetic.mm3d"
    write_mm3d(scene, model)
    assert_obj_shows(scene, program_obj(model, tmp_path / "export"))


def test_program_reads_a_re_encoded_sample(tmp_path: Path) -> None:
    scene = read_mm3d(shared_sample("ms3d_bird"))
    model = tmp_path / "bird.mm3d"
    write_mm3d(scene, model)
    text = program_obj(model, tmp_path / "export")
    assert_obj_shows(scene, text)
    # ... and the same geometry as the program's own export of the original file.
    original = program_obj(shared_sample("ms3d_bird"), tmp_path / "original")
    strip = lambda s: [ln for ln in s.splitlines() if not ln.startswith(("#", "mtllib"))]  # noqa: E731
    assert strip(text) == strip(original)


@pytest.mark.parametrize("name", ["Fox.glb", "CesiumMan.glb", "RiggedFigure_usdwg.usdz"])
def test_program_reads_models_converted_from_other_formats(name: str, tmp_path: Path) -> None:
    # Files written by other tools, through our readers and MM3D writer, must be files
    # the program itself opens, with the geometry our scene holds.
    source = foreign(name)
    model = tmp_path / "converted.mm3d"
    mm3d2x.convert(source, model)
    scene = read_mm3d(model)
    assert scene.triangle_count > 0 and scene.joints
    assert_obj_shows(scene, program_obj(model, tmp_path / "export"))


def program_blends(model: Path, workdir: Path) -> list[tuple[np.ndarray, dict[str, float]]]:
    """Per vertex of the program's IQE export of ``model``: its position in the model's
    axes and its normalised weights by joint name, as the program poses it."""
    workdir.mkdir()
    copy = workdir / "copy.mm3d"
    shutil.copyfile(model, copy)
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    subprocess.run([mm3d_program(), "--convert", "iqe", copy.name], cwd=workdir, env=env,
                   check=True, timeout=120, capture_output=True)
    return parse_iqe_blends((workdir / "copy.iqe").read_text(encoding="utf-8"))


def parse_iqe_blends(text: str) -> list[tuple[np.ndarray, dict[str, float]]]:
    names: list[str] = []
    out: list[tuple[np.ndarray, dict[str, float]]] = []
    for line in text.splitlines():
        parts = line.split()
        if parts[:1] == ["joint"]:
            names.append(line.split('"')[1])
        elif parts[:1] == ["vp"]:
            z, x, y = (float(v) for v in parts[1:4])  # the export lists (z, x, y)
            out.append((np.array([x, y, z]), {}))
        elif parts[:1] == ["vb"]:
            out[-1][1].update({names[int(j)]: float(w)
                               for j, w in zip(parts[1::2], parts[2::2], strict=True)})
    return out


def _matches(blend: dict[str, float], others: list[dict[str, float]], tolerance: float) -> bool:
    return any(o.keys() == blend.keys() and all(abs(o[j] - w) <= tolerance
                                                for j, w in blend.items()) for o in others)


def _at(blends: list[tuple[np.ndarray, dict[str, float]]], position: np.ndarray
        ) -> list[dict[str, float]]:
    return [b for p, b in blends if np.abs(p - position).max() <= 1e-5]


def test_program_poses_weights_from_gltf_by_the_original_ratios(tmp_path: Path) -> None:
    # Bird.mm3d → .glb (normalised float weights) → .mm3d: the program's own export of
    # the result shows, vertex by vertex, the weights of its export of the original.
    scene = read_mm3d(shared_sample("ms3d_bird"))
    mm3d2x.write(scene, tmp_path / "bird.glb")
    mm3d2x.convert(tmp_path / "bird.glb", tmp_path / "bird.mm3d")
    ours = program_blends(tmp_path / "bird.mm3d", tmp_path / "ours")
    original = program_blends(shared_sample("ms3d_bird"), tmp_path / "original")
    assert len(ours) == scene.vertex_count and sum(len(b) > 1 for _, b in ours) == 105
    for position, blend in ours:
        assert _matches(blend, _at(original, position), 1e-7), (position, blend)


def test_program_poses_foreign_float_weights_within_the_bound(tmp_path: Path) -> None:
    # Float weights written by another tool: the program's weights are the ones our
    # reader finds in the file we wrote, and those are within (k − 1)/254 of the glTF's.
    source, _ = mm3d2x.read(foreign("CesiumMan.glb"))
    model = tmp_path / "cesium.mm3d"
    mm3d2x.convert(foreign("CesiumMan.glb"), model)
    written = read_mm3d(model)
    blends = program_blends(model, tmp_path / "export")
    assert len(blends) > 0
    names = [j.name for j in written.joints]
    infl = written.vertex_influences
    for v in range(written.vertex_count):
        used = (infl.joints[v] >= 0) & (infl.weights[v] > 1e-5)
        total = infl.weights[v][used].sum()
        ours = {names[j]: w / total for j, w in zip(infl.joints[v][used], infl.weights[v][used],
                                                     strict=True)}
        assert _matches(ours, _at(blends, written.positions[v]), 1e-6), v
    want = source.vertex_influences
    got = written.vertex_influences
    assert np.array_equal(want.joints >= 0, got.joints >= 0)
    w = np.where(want.joints >= 0, want.weights, 0.0)
    g = np.where(got.joints >= 0, got.weights, 0.0)
    k = (w > 1e-5).sum(axis=1)
    error = np.abs(g / g.sum(axis=1, keepdims=True) - w / w.sum(axis=1, keepdims=True))
    assert (error.max(axis=1) <= (k - 1) / 254 + 1e-7).all()
