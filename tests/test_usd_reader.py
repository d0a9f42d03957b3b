"""USD → scene on files other tools wrote: posed points against UsdSkel's own skinning,
triangulation, transforms, materials, bad input."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import foreign
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

import mm3d2x
from mm3d2x import anim
from mm3d2x.options import Options
from mm3d2x.report import FormatError, Report
from mm3d2x.usd import read_scene

FOREIGN = ["CesiumMan_usdwg.usdz", "RiggedSimple_usdwg.usdz", "RiggedFigure_usdwg.usdz",
           "handmade_skinned_quad.usda"]


def read(path: Path | bytes, **options: object) -> tuple[mm3d2x.Scene, Report]:
    report = Report()
    return read_scene(path, options=Options.from_kwargs(**options), report=report), report


def usdskel_world_points(stage: Usd.Stage, code: float) -> np.ndarray:
    """The first skinned mesh posed by UsdSkel at ``code``, in world space."""
    cache = UsdSkel.Cache()
    root = next(UsdSkel.Root(p) for p in stage.Traverse() if p.IsA(UsdSkel.Root))
    cache.Populate(root, Usd.PrimDefaultPredicate)
    binding = cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate)[0]
    skel_query = cache.GetSkelQuery(binding.GetSkeleton())
    target = binding.GetSkinningTargets()[0]
    points = UsdGeom.Mesh(target.GetPrim()).GetPointsAttr().Get(code)
    assert target.ComputeSkinnedPoints(skel_query.ComputeSkinningTransforms(code), points, code)
    # Skinned points are in skeleton space; the skeleton's world transform places them.
    world = np.array(UsdGeom.XformCache(code).GetLocalToWorldTransform(binding.GetSkeleton().GetPrim()))
    return np.asarray(points, np.float64) @ world[:3, :3] + world[3, :3]


@pytest.mark.parametrize("name", FOREIGN)
def test_foreign_poses_match_usdskel(name: str) -> None:
    path = foreign(name)
    scene, report = read(path)
    stage = Usd.Stage.Open(str(path))
    assert len(scene.skeletal_clips) == 1 and scene.joints
    clip = scene.skeletal_clips[0]
    assert clip.fps == 30.0 and report.has("animation-resampled")
    # The animation's first time code is the clip's time 0.
    anim_prim = next(p for p in stage.Traverse() if p.IsA(UsdSkel.Animation))
    start = min(UsdSkel.Animation(anim_prim).GetRotationsAttr().GetTimeSamples() or [0.0])
    tcps = stage.GetTimeCodesPerSecond()
    diag = float(np.linalg.norm(np.ptp(scene.positions, axis=0)))
    frames = sorted({0, 1, clip.frame_count // 3, clip.frame_count // 2, clip.frame_count - 1})
    for f in frames:
        code = start + f / clip.fps * tcps
        expected = usdskel_world_points(stage, code)
        got = anim.vertex_positions(scene, clip, f / clip.fps)
        assert got.shape == expected.shape
        assert np.abs(got - expected).max() <= 1e-5 * diag, (name, f)


def test_handmade_quad_against_the_formula() -> None:
    scene, report = read(foreign("handmade_skinned_quad.usda"))
    assert scene.vertex_count == 6 and scene.triangle_count == 4  # two quads, fanned
    assert report.has("polygons-triangulated")
    assert [j.name for j in scene.joints] == ["root", "tip"] and scene.joints[1].parent == 0
    # Time code 24 (one second): the tip joint at (0, 1, 0) has turned 90° about +Z, so
    # the top row, fully on the tip, is (x, 2) → (0, 1) + Rz(90°)·(x, 1) = (−1, 1 + x).
    posed = anim.vertex_positions(scene, scene.skeletal_clips[0], 1.0)
    assert np.allclose(posed[4], [-1.0, 0.5, 0.0], atol=1e-6)
    assert np.allclose(posed[5], [-1.0, 1.5, 0.0], atol=1e-6)
    # The middle row is half on each joint: (±0.5, 1) blended with its turned image.
    assert np.allclose(posed[2], ([-0.5, 1, 0] + np.array([0.0, 0.5, 0.0])) / 2, atol=1e-6)
    assert np.allclose(posed[:2], scene.positions[:2])
    # Red UsdPreviewSurface: roughness 0.5 is shininess 2/0.5² − 2 = 6.
    (material,) = scene.materials
    assert np.allclose(material.diffuse[:3], [0.8, 0.1, 0.1], atol=1e-6)
    assert material.shininess == pytest.approx(6.0)
    assert [g.material for g in scene.groups] == [0]


def test_vertex_uvs_and_packaged_texture() -> None:
    path = foreign("CesiumMan_usdwg.usdz")
    scene, _ = read(path)
    stage = Usd.Stage.Open(str(path))
    mesh = next(UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))
    st = np.asarray(UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st").ComputeFlattened(), np.float64)
    indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
    assert np.allclose(scene.uvs, st[indices])  # vertex interpolation, no flip
    (texture,) = scene.textures
    assert texture.path.endswith(".jpg") and texture.resolved is None
    with zipfile.ZipFile(path) as package:  # the bytes the package holds, read by zipfile
        assert texture.data == package.read(texture.path)
    assert scene.materials[0].texture == 0


def test_bytes_read_like_the_path() -> None:
    path = foreign("handmade_skinned_quad.usda")
    a, _ = read(path)
    b, _ = read(path.read_bytes())
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.triangles, b.triangles)
    assert a.skeletal_clips[0].frame_count == b.skeletal_clips[0].frame_count


@pytest.mark.parametrize("data", [b"", b"hello world", b"#usda 1.0\n(\n  bogus = \n", b"PXR-USDC\x00\x01"])
def test_bad_bytes_raise_format_error(data: bytes) -> None:
    with pytest.raises(FormatError):
        read(data)


def test_missing_file_is_a_format_error(tmp_path: Path) -> None:
    with pytest.raises(FormatError):
        read(tmp_path / "nope.usda")


def _zup_stage(path: Path) -> None:
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    root = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(root.GetPrim())
    root.AddTranslateOp().Set(Gf.Vec3d(10, 0, 0))
    mesh = UsdGeom.Mesh.Define(stage, "/World/Pentagon")
    angles = np.arange(5) * 2 * np.pi / 5
    pts = np.stack([np.cos(angles), np.sin(angles), np.full(5, 2.0)], axis=1)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr([5, 2])  # the 2-corner face is dropped
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3, 4, 0, 1])
    pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                 UsdGeom.Tokens.faceVarying)
    pv.Set(Vt.Vec2fArray.FromNumpy(np.arange(14, dtype=np.float32).reshape(7, 2)))
    UsdGeom.Cube.Define(stage, "/World/Box")
    stage.GetRootLayer().Save()


def test_zup_ngon_transform_and_drops(tmp_path: Path) -> None:
    path = tmp_path / "zup.usda"
    _zup_stage(path)
    scene, report = read(path)
    assert scene.triangle_count == 3
    assert scene.triangles.tolist() == [[0, 1, 2], [0, 2, 3], [0, 3, 4]]
    # The reader keeps the stage's numbers (after the world translation by +10 in x)
    # and reports the axis; the conversion layer turns it: (x, y, z) → (x, z, −y).
    angles = np.arange(5) * 2 * np.pi / 5
    held = np.stack([np.cos(angles) + 10, np.sin(angles), np.full(5, 2.0)], axis=1)
    assert np.allclose(scene.positions, held, atol=1e-6)
    assert scene.up_axis == "z" and not report.has("up-axis-z")
    out = tmp_path / "zup.glb"
    written = mm3d2x.convert(path, out)
    assert written.has("up-axis-z")
    back, _ = mm3d2x.read(out)
    expected = np.stack([np.cos(angles) + 10, np.full(5, 2.0), -np.sin(angles)], axis=1)
    assert np.allclose(back.positions, expected, atol=1e-6)
    # Face-varying st: triangle corners take the pentagon's corners 0, k, k+1.
    assert np.allclose(scene.uvs[1], [[0, 1], [4, 5], [6, 7]])
    assert report.has("faces-degenerate-dropped")
    assert any(e.code == "content-dropped" and "Cube" in e.message for e in report)
    assert not scene.joints and not scene.skeletal_clips


def test_reading_never_scales_and_converting_scales_once(tmp_path: Path) -> None:
    a, _ = read(foreign("handmade_skinned_quad.usda"))
    unscaled, report = mm3d2x.read(foreign("handmade_skinned_quad.usda"), scale=2.0)
    assert np.array_equal(unscaled.positions, a.positions)
    assert any(e.code == "option-not-applicable" and "--scale" in e.message for e in report)
    for out in ("b.usda", "b.glb", "b.mm3d"):
        mm3d2x.convert(foreign("handmade_skinned_quad.usda"), tmp_path / out, scale=2.0)
        b, _ = mm3d2x.read(tmp_path / out)
        assert np.allclose(b.positions, 2 * a.positions, atol=1e-6)
        assert np.allclose(b.joints[1].translation, 2 * a.joints[1].translation, atol=1e-6)
        posed_a = anim.vertex_positions(a, a.skeletal_clips[0], 0.5)
        posed_b = anim.vertex_positions(b, b.skeletal_clips[0], 0.5)
        assert np.allclose(posed_b, 2 * posed_a, atol=1e-6)


def test_resample_rate_follows_fps_option() -> None:
    scene, _ = read(foreign("handmade_skinned_quad.usda"), fps=12.0)
    clip = scene.skeletal_clips[0]
    assert clip.fps == 12.0 and clip.frame_count == 13  # time codes 0–24 at 24/s: 1 s


def _rigid_stage(path: Path) -> None:
    """A triangle bound rigidly (constant interpolation) to the second of two joints
    through a mesh-local joint list (skel:joints), rotating 90° about +Y."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    stage.SetTimeCodesPerSecond(10)
    root = UsdSkel.Root.Define(stage, "/R")
    stage.SetDefaultPrim(root.GetPrim())
    skel = UsdSkel.Skeleton.Define(stage, "/R/Skel")
    skel.CreateJointsAttr(["a", "a/b"])
    bind = [Gf.Matrix4d(1), Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(0, 1, 0))]
    skel.CreateBindTransformsAttr(bind)
    skel.CreateRestTransformsAttr(bind)
    animation = UsdSkel.Animation.Define(stage, "/R/Skel/Anim")
    animation.CreateJointsAttr(["a/b"])
    animation.CreateTranslationsAttr([Gf.Vec3f(0, 1, 0)])
    animation.CreateScalesAttr([Gf.Vec3h(1, 1, 1)])
    rotations = animation.CreateRotationsAttr()
    rotations.Set([Gf.Quatf(1, 0, 0, 0)], 0)
    rotations.Set([Gf.Quatf(np.cos(np.pi / 4), 0, np.sin(np.pi / 4), 0)], 10)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([animation.GetPath()])
    mesh = UsdGeom.Mesh.Define(stage, "/R/Tri")
    mesh.CreatePointsAttr([Gf.Vec3f(1, 1, 0), Gf.Vec3f(0, 2, 0), Gf.Vec3f(0, 1, 1)])
    mesh.CreateFaceVertexCountsAttr([3])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2])
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointsAttr(["a/b"])  # local index 0 is the skeleton's joint 1
    binding.CreateJointIndicesPrimvar(True, 1).Set([0])
    binding.CreateJointWeightsPrimvar(True, 1).Set([1.0])
    stage.GetRootLayer().Save()


def test_rigid_binding_through_a_joint_subset(tmp_path: Path) -> None:
    path = tmp_path / "rigid.usda"
    _rigid_stage(path)
    scene, _ = read(path)
    assert (scene.vertex_influences.joints[:, 0] == 1).all()
    assert np.allclose(scene.vertex_influences.weights[:, 0], 1.0)
    clip = scene.skeletal_clips[0]
    assert clip.frame_count == 31  # one second at 30 fps, both ends
    stage = Usd.Stage.Open(str(path))
    for f in (0, 12, 30):
        expected = usdskel_world_points(stage, f / 30 * 10)
        assert np.allclose(anim.vertex_positions(scene, clip, f / 30), expected, atol=1e-6)
    # At the end the joint at (0, 1, 0) has turned 90° about +Y: (1, 1, 0) → (0, 1, −1).
    assert np.allclose(anim.vertex_positions(scene, clip, 1.0)[0], [0.0, 1.0, -1.0], atol=1e-6)


def test_unresolved_texture_found_in_texture_dir(tmp_path: Path) -> None:
    """An asset USD cannot resolve is looked up like an MM3D texture (--texture-dir)."""
    from test_usd_writer import static_scene, write_png

    from mm3d2x.scene import Material, MaterialShading, Texture
    from mm3d2x.usd import write_scene

    scene = static_scene()
    png = write_png(tmp_path / "wood.png", alpha=False)
    scene.textures = [Texture("wood.png", png)]
    scene.materials = [Material("m", shading=MaterialShading.TEXTURED, texture=0)]
    scene.groups[0].material = 0
    out = tmp_path / "out"
    out.mkdir()
    write_scene(scene, out / "s.usda", options=Options(), report=Report())
    moved = tmp_path / "elsewhere"
    (out / "textures").rename(moved)
    lost, report = read(out / "s.usda")
    assert lost.textures[0].resolved is None and report.has("texture-missing")
    found, _ = read(out / "s.usda", texture_dir=[moved])
    assert found.textures[0].resolved == moved / "wood.png"


def test_damaged_clip_table_is_a_format_error(tmp_path: Path) -> None:
    from test_usd_writer import static_scene

    from mm3d2x.usd import write_scene

    path = tmp_path / "s.usda"
    write_scene(static_scene(), path, options=Options(), report=Report())
    layer = Sdf.Layer.FindOrOpen(str(path))
    data = dict(layer.customLayerData)
    data["mm3d2x"]["clips"]["frame_0"]["fps"] = "fast"
    layer.customLayerData = data
    layer.Save()
    with pytest.raises(FormatError, match="s.usda"):
        read(path)
