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
