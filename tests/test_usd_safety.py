"""USD input: composition arcs are confined like textures, joint-influence primvars are
checked before UsdSkel reads them, and the reading happens in a child process so a
native crash is exit 1."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import shared_sample

import mm3d2x
from mm3d2x.cli import main
from mm3d2x.isolation import shared_runner

SECRET = "SECRET-b7e2-layer-contents"

SECRET_LAYER = f'''#usda 1.0
def Xform "Leak" (customData = {{string secret = "{SECRET}"}})
{{
}}
'''


def _model(tmp_path: Path, arc: str) -> Path:
    (tmp_path / "secret").mkdir()
    (tmp_path / "secret" / "layer.usda").write_text(SECRET_LAYER)
    (tmp_path / "model").mkdir()
    target = {"dotdot": "../secret/layer.usda",
              "absolute": str(tmp_path / "secret" / "layer.usda")}[arc.split(":")[1]]
    kind = arc.split(":")[0]
    head = f"(\n    subLayers = [@{target}@]\n)\n" if kind == "sublayer" else ""
    body = (f'def Xform "M" (\n    references = @{target}@</Leak>\n)\n{{\n}}\n'
            if kind == "reference" else
            f'def Xform "M" (\n    payload = @{target}@</Leak>\n)\n{{\n}}\n'
            if kind == "payload" else 'def Xform "M"\n{\n}\n')
    path = tmp_path / "model" / "m.usda"
    path.write_text("#usda 1.0\n" + head + body)
    return path


@pytest.mark.parametrize("arc", ["sublayer:dotdot", "sublayer:absolute", "reference:dotdot",
                                 "reference:absolute", "payload:dotdot"])
def test_layer_arcs_outside_the_root_are_not_opened(
        arc: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _model(tmp_path, arc)
    code = main([str(path), str(tmp_path / "model" / "out.usda")])
    err = capsys.readouterr().err
    assert code == 1 and "outside the asset root" in err and "--asset-root" in err
    assert not (tmp_path / "model" / "out.usda").exists()
    code = main(["info", "--json", str(path)])
    assert code == 1 and SECRET not in capsys.readouterr().out
    # Inside the root (--asset-root at the parent) the same file reads.
    scene, _ = mm3d2x.read(path, asset_root=tmp_path)
    assert scene is not None


def test_usd_reads_run_in_the_shared_child() -> None:
    runner = shared_runner()
    scene, _ = mm3d2x.read(shared_sample("ms3d_bird"))
    before = runner.starts
    import tempfile

    with tempfile.TemporaryDirectory() as work:
        mm3d2x.write(scene, Path(work) / "b.usdc")
        back, _ = mm3d2x.read(Path(work) / "b.usdc")
        again, _ = mm3d2x.read(Path(work) / "b.usdc")
    assert runner.pid is not None and runner.starts - before <= 1
    assert back.vertex_count == scene.vertex_count == again.vertex_count


def _skinned_usda(tmp_path: Path, indices: str, weights: str, size: int) -> Path:
    """A one-triangle skinned mesh whose influence primvars hold exactly what is given."""
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

    path = tmp_path / "s.usda"
    stage = Usd.Stage.CreateNew(str(path))
    root = UsdSkel.Root.Define(stage, "/R")
    skel = UsdSkel.Skeleton.Define(stage, "/R/Skel")
    skel.CreateJointsAttr(["a"])
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray([Gf.Matrix4d(1)]))
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray([Gf.Matrix4d(1)]))
    mesh = UsdGeom.Mesh.Define(stage, "/R/M")
    mesh.CreateFaceVertexCountsAttr([3])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2])
    mesh.CreatePointsAttr([(0, 0, 0), (1, 0, 0), (0, 1, 0)])
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    UsdSkel.BindingAPI.Apply(root.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    api = UsdGeom.PrimvarsAPI(mesh.GetPrim())
    ji = api.CreatePrimvar("skel:jointIndices", Sdf.ValueTypeNames.IntArray, "vertex", size)
    jw = api.CreatePrimvar("skel:jointWeights", Sdf.ValueTypeNames.FloatArray, "vertex", size)
    ji.Set([int(v) for v in indices.split(",")])
    jw.Set([float(v) for v in weights.split(",")])
    stage.Save()
    return path


@pytest.mark.parametrize("indices, weights, size", [
    ("0", "1", 4),                      # far fewer values than points × elementSize
    ("0, 0, 0", "1, 1", 1),             # lengths differ
    ("0, 0, 0", "1, 1, 1", 100000),     # absurd element size
    ("-5, 0, 0", "1, 1, 1", 1),         # negative index
])
def test_damaged_influence_primvars_read_unskinned(indices: str, weights: str, size: int,
                                                   tmp_path: Path) -> None:
    scene, report = mm3d2x.read(_skinned_usda(tmp_path, indices, weights, size))
    assert report.has("influences-invalid")
    assert (scene.vertex_influences.joints == -1).all()


def test_sound_influence_primvars_are_read(tmp_path: Path) -> None:
    scene, report = mm3d2x.read(_skinned_usda(tmp_path, "0, 0, 0", "1, 1, 1", 1))
    assert not report.has("influences-invalid")
    assert (scene.vertex_influences.joints[:, 0] == 0).all()
