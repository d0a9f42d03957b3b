"""USD writer: stage structure, validation, and UsdSkel posing our files like we do."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from pxr import Usd, UsdGeom, UsdShade, UsdSkel, UsdValidation
from strategies import scenes

import mm3d2x
from mm3d2x import anim
from mm3d2x.report import Report
from mm3d2x.scene import (
    FrameClip,
    Group,
    InfluenceKind,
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

# -- synthetic scenes (shared with the other USD tests) --------------------------------

def _grid(nx: int, ny: int) -> tuple[np.ndarray, np.ndarray]:
    xs, ys = np.meshgrid(np.arange(nx, dtype=np.float64), np.arange(ny, dtype=np.float64))
    bumps = 0.25 * ((xs + ys) % 2).ravel()  # not flat, so smoothing matters
    pos = np.stack([xs.ravel() - (nx - 1) / 2, ys.ravel(), bumps], axis=1)
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    tris = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return pos, tris.astype(np.int64)


def write_png(path: Path, alpha: bool) -> Path:
    from PIL import Image

    img = Image.new("RGBA" if alpha else "RGB", (4, 4), (200, 100, 50, 128) if alpha else (200, 100, 50))
    img.save(path)
    return path


def rigged_scene(texture_dir: Path | None = None, *, blended_point: bool = False) -> Scene:
    """A 4×6 vertex strip on a 3-joint chain plus a second root, two groups (one
    textured), ungrouped faces, unweighted vertices, two skeletal clips (looping at 24
    fps; non-looping at 30 fps with a first key at frame 3), a frame clip, two points."""
    pos, tris = _grid(4, 6)
    v, t = len(pos), len(tris)
    rng = np.random.default_rng(7)
    uvs = rng.random((t, 3, 2))
    joints = [
        Joint("root bone", -1, np.zeros(3), np.array([0.0, 0.0, 0.0])),
        Joint("mid", 0, np.array([0.0, 0.0, 0.2]), np.array([0.0, 2.0, 0.0])),
        Joint("tip", 1, np.array([0.1, 0.0, 0.0]), np.array([0.0, 2.0, 0.0])),
        Joint("mid", -1, np.zeros(3), np.array([3.0, 0.0, 0.0])),
    ]
    infl = Influences.empty(v)
    row = pos[:, 1].astype(int)
    infl.joints[:, 0] = np.minimum(row // 2, 2)
    infl.weights[:, 0] = 0.6
    infl.joints[:, 1] = np.minimum(row // 2 + 1, 2)
    infl.weights[:, 1] = np.where(row % 2 == 1, 0.3, 0.0)
    infl.kinds[:, 1] = InfluenceKind.CUSTOM
    infl.joints[:2, :] = -1
    infl.weights[:2, :] = 0.0
    point_infl = Influences.empty(2)
    point_infl.joints[0, 0], point_infl.weights[0, 0] = 2, 1.0
    point_infl.joints[1, 0], point_infl.weights[1, 0] = 1, 1.0
    if blended_point:  # a point following two joints (baked, no exact attachment)
        point_infl.joints[1, 1], point_infl.weights[1, 1] = 2, 1.0

    walk = SkeletalClip("walk", fps=24.0, frame_count=8, loop=True, keys={
        1: JointKeys(rotation=KeyTrack(np.array([0, 4]), np.array([[0, 0, 0.0], [0, 0, 0.8]]))),
        2: JointKeys(rotation=KeyTrack(np.array([0, 7]), np.array([[0.3, 0, 0], [-0.3, 0.2, 0]])),
                     translation=KeyTrack(np.array([2]), np.array([[0.0, 0.5, 0.0]]))),
    })
    wave = SkeletalClip("wave", fps=30.0, frame_count=6, loop=False, keys={
        0: JointKeys(translation=KeyTrack(np.array([3, 5]), np.array([[1.0, 0, 0], [1.0, 1.0, 0]]))),
        1: JointKeys(rotation=KeyTrack(np.array([3]), np.array([[0, 0.5, 0.0]]))),
    })
    frames = np.stack([pos + np.array([0.0, 0.0, 0.1 * f]) for f in range(3)]).astype(np.float32)
    fclip = FrameClip("bounce", fps=10.0, frame_count=3, loop=False, positions=frames,
                      point_rotations=np.zeros((3, 2, 3)),
                      point_positions=np.stack([np.array([[0.0, 5.0, 0.1 * f], [1.0, 3.0, 0.0]])
                                                for f in range(3)]))
    textures = []
    materials = [Material("red", diffuse=np.array([0.9, 0.1, 0.1, 1.0]), shininess=40.0,
                          shading=MaterialShading.COLOR)]
    if texture_dir is not None:
        png = write_png(texture_dir / "skin.png", alpha=True)
        textures.append(Texture("skin.png", png))
        materials.append(Material("skin/tex", shading=MaterialShading.TEXTURED, texture=0,
                                  clamp_s=True))
    groups = [Group("body", np.arange(0, 10), material=0, smoothness=128),
              Group("head", np.arange(10, 20), material=len(materials) - 1),
              Group("empty", np.zeros(0, np.int64))]
    return Scene(
        name="test model", positions=pos, triangles=tris, uvs=uvs, groups=groups,
        materials=materials, textures=textures, joints=joints,
        points=[Point("tag", np.zeros(3), np.array([0.0, 5.0, 0.0])),
                Point("tag", np.array([0.0, 0.3, 0.0]), np.array([1.0, 3.0, 0.0]))],
        vertex_influences=infl, point_influences=point_infl,
        skeletal_clips=[walk, wave], frame_clips=[fclip],
        metadata=[("author", "me"), ("note", "a"), ("note", "b")],
        source=SourceInfo(format="mm3d", version="1.7"),
    )


def static_scene() -> Scene:
    """Grouped triangles, no joints, one frame clip."""
    pos, tris = _grid(3, 3)
    frames = np.stack([pos * (1 + 0.1 * f) for f in range(4)]).astype(np.float32)
    return Scene(name="static", positions=pos, triangles=tris, uvs=np.zeros((len(tris), 3, 2)),
                 groups=[Group("g", np.arange(4))],
                 frame_clips=[FrameClip("grow", fps=12.5, frame_count=4, loop=True, positions=frames)])


def write(scene: Scene, path: Path, **options: object) -> tuple[Usd.Stage, Report]:
    """Write ``scene`` through the library (scene options applied by the conversion
    layer) and open the result."""
    report = mm3d2x.write(scene, path, **options)
    return Usd.Stage.Open(str(path)), report


# -- usd-core's own validators ---------------------------------------------------------

#: Validator warnings accepted on our output, each with why. (None are expected today:
#: the set is empty, so any warning fails the test until it is understood and listed.)
ACCEPTED_WARNINGS: dict[str, str] = {}


def validate(stage: Usd.Stage) -> tuple[list[str], list[str]]:
    """Run every registered validator; (errors, warnings) as "validator: message"."""
    registry = UsdValidation.ValidationRegistry()
    validators = registry.GetOrLoadAllValidators()
    assert len(validators) >= 25, "usd-core 26.11 registers about 30 validators"
    context = UsdValidation.ValidationContext(validators)
    errors, warnings = [], []
    for issue in context.Validate(stage):
        text = f"{issue.GetValidator().GetMetadata().name}: {issue.GetMessage()}"
        if issue.GetType() == UsdValidation.ValidationErrorType.Error:
            errors.append(text)
        elif issue.GetType() == UsdValidation.ValidationErrorType.Warn:
            name = issue.GetValidator().GetMetadata().name
            if name not in ACCEPTED_WARNINGS:
                warnings.append(text)
    return errors, warnings


def test_validators_catch_a_known_defect() -> None:
    """The harness can fail: a foreign file with a token-typed varname is flagged."""
    from conftest import foreign

    path = foreign("CesiumMan_usdwg.usdz")
    errors, _ = validate(Usd.Stage.Open(str(path)))
    assert any("ShaderSdrCompliance" in e and "varname" in e for e in errors)


@pytest.mark.parametrize("layout", ["timeline", "variants"])
def test_synthetic_scenes_validate(tmp_path: Path, layout: str) -> None:
    for i, scene in enumerate([rigged_scene(tmp_path), static_scene()]):
        stage, _ = write(scene, tmp_path / f"s{i}.usda", usd_clips=layout)
        errors, warnings = validate(stage)
        assert errors == [] and warnings == []


@pytest.mark.slow
@settings(max_examples=30, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(scene=scenes(with_editor=False), layout=st.sampled_from(["timeline", "variants"]))
def test_random_scenes_validate(tmp_path: Path, scene: Scene, layout: str) -> None:
    assume(not (scene.point_influences.count_per_object() > 1).any())  # see test_usd_skel
    stage, _ = write(scene, tmp_path / "r.usdc", usd_clips=layout)
    assert validate(stage) == ([], [])


def test_samples_validate(sample_path: Path, tmp_path: Path) -> None:
    scene, _ = mm3d2x.read(sample_path)
    for layout in ("timeline", "variants"):
        stage, _ = write(scene, tmp_path / f"out_{layout}.usdc", usd_clips=layout)
        errors, warnings = validate(stage)
        assert errors == [] and warnings == [], (errors, warnings)


# -- stage and rig ---------------------------------------------------------------------

def test_stage_metadata_and_layout(tmp_path: Path) -> None:
    scene = rigged_scene(tmp_path)
    stage, _ = write(scene, tmp_path / "m.usda", meters_per_unit=0.01)
    assert UsdGeom.GetStageUpAxis(stage) == "Y"
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.01)
    root = stage.GetDefaultPrim()
    assert root.GetPath() == "/test_model" and root.GetDisplayName() == "test model"
    assert root.IsA(UsdGeom.Xform)
    assert stage.GetPrimAtPath("/test_model/Materials").IsA(UsdGeom.Scope)
    skel_root = stage.GetPrimAtPath("/test_model/Rig")
    assert skel_root.IsA(UsdSkel.Root) and skel_root.HasAPI(UsdSkel.BindingAPI)
    # 24, 30 and 10 fps: LCM 120 time codes per second; clips end to end from 0.
    assert stage.GetTimeCodesPerSecond() == 120
    table = stage.GetRootLayer().customLayerData["mm3d2x"]["clips"]
    assert stage.GetStartTimeCode() == 0
    assert stage.GetEndTimeCode() == max(e["endTimeCode"] for e in table.values())
    data = stage.GetRootLayer().customLayerData["mm3d2x"]
    assert data["converterVersion"] == mm3d2x.__version__
    assert (data["sourceFormat"], data["sourceVersion"]) == ("mm3d", "1.7")
    pairs = [tuple(data["metadata"][k]) for k in sorted(data["metadata"])]
    assert pairs == [("author", "me"), ("note", "a"), ("note", "b")]


def test_clip_table_layout(tmp_path: Path) -> None:
    scene = rigged_scene(tmp_path)
    stage, _ = write(scene, tmp_path / "m.usda")
    table = stage.GetRootLayer().customLayerData["mm3d2x"]["clips"]
    assert sorted(table) == ["frame_0", "skeletal_0", "skeletal_1"]
    walk, wave, bounce = table["skeletal_0"], table["skeletal_1"], table["frame_0"]
    assert (walk["name"], walk["kind"], walk["fps"], walk["loop"], walk["effectiveLoop"]) == \
        ("walk", "skeletal", 24.0, True, True)
    # endTimeCode is the sample at T = N / fps, inclusive.
    assert walk["startTimeCode"] == 0 and walk["endTimeCode"] == 8 / 24 * 120
    assert wave["endTimeCode"] - wave["startTimeCode"] == 6 / 30 * 120
    assert bounce["kind"] == "frame" and bounce["endTimeCode"] - bounce["startTimeCode"] == 3 / 10 * 120
    ranges = sorted((e["startTimeCode"], e["endTimeCode"], e["fps"]) for e in table.values())
    for (_s0, e0, f0), (s1, _, f1) in zip(ranges, ranges[1:], strict=False):
        assert s1 - e0 >= 120 / min(f0, f1) - 1e-9, "gap of at least one frame"
        assert float(s1).is_integer()


def test_fractional_fps_uses_1000_time_codes(tmp_path: Path) -> None:
    stage, _ = write(static_scene(), tmp_path / "s.usda")
    assert stage.GetTimeCodesPerSecond() == 1000
    entry = stage.GetRootLayer().customLayerData["mm3d2x"]["clips"]["frame_0"]
    assert entry["endTimeCode"] - entry["startTimeCode"] == pytest.approx(4 / 12.5 * 1000)


def test_clip_selection_writes_only_chosen(tmp_path: Path) -> None:
    stage, _ = write(rigged_scene(tmp_path), tmp_path / "m.usda", clips=["wave", "frame:bounce"])
    table = stage.GetRootLayer().customLayerData["mm3d2x"]["clips"]
    # The written file holds only the chosen clips, numbered as it holds them.
    assert sorted(table) == ["frame_0", "skeletal_0"]
    assert [table[c]["name"] for c in ("skeletal_0", "frame_0")] == ["wave", "bounce"]
    assert table["skeletal_0"]["startTimeCode"] == 0


def test_skeleton_joints_bind_and_rest(tmp_path: Path) -> None:
    scene = rigged_scene(tmp_path)
    stage, _ = write(scene, tmp_path / "m.usda", scale=2.0)
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/test_model/Rig/Skeleton"))
    joints = [str(j) for j in skel.GetJointsAttr().Get()]
    # Parents first: every joint's parent path appears before it.
    for i, path in enumerate(joints):
        if "/" in path:
            assert path.rsplit("/", 1)[0] in joints[:i]
    custom = skel.GetPrim().GetCustomDataByKey("mm3d2x")
    order = list(custom["sceneJointIndices"])
    assert order[0] == -1 and joints[0] == custom["restRootJoint"]  # extra rest root
    assert sorted(order[1:]) == [0, 1, 2, 3]
    assert [custom["jointNames"][i] for i in range(1, 5)] == [scene.joints[j].name for j in order[1:]]
    bind = np.array(skel.GetBindTransformsAttr().Get())
    rest = np.array(skel.GetRestTransformsAttr().Get())
    slot = {j: i for i, j in enumerate(order)}
    # Row-vector matrices: translation in the last row. "tip" rests at world
    # Rz(0.2)·(0, 2, 0) + (0, 2, 0), scaled by 2; its local translation is (0, 2, 0)·2.
    tip = slot[2]
    expected = np.array([-np.sin(0.2) * 2, 2 + np.cos(0.2) * 2, 0.0]) * 2
    assert np.allclose(bind[tip][3, :3], expected)
    assert np.allclose(rest[tip][3, :3], [0.0, 4.0, 0.0])
    # Rest rotation about +X by 0.1: row-vector form has sin in row 1, column 2.
    assert rest[tip][1, 2] == pytest.approx(np.sin(0.1))
    assert np.allclose(bind[0], np.eye(4)) and np.allclose(rest[0], np.eye(4))


def test_skin_primvars(tmp_path: Path) -> None:
    scene = rigged_scene(tmp_path)
    stage, _ = write(scene, tmp_path / "m.usda")
    mesh = stage.GetPrimAtPath("/test_model/Rig/Mesh")
    binding = UsdSkel.BindingAPI(mesh)
    assert mesh.HasAPI(UsdSkel.BindingAPI)
    assert binding.GetSkeletonRel().GetTargets() == ["/test_model/Rig/Skeleton"]
    idx_pv, w_pv = binding.GetJointIndicesPrimvar(), binding.GetJointWeightsPrimvar()
    assert idx_pv.GetInterpolation() == "vertex" and idx_pv.GetElementSize() == 2
    weights = np.array(w_pv.Get()).reshape(-1, 2)
    indices = np.array(idx_pv.Get()).reshape(-1, 2)
    assert np.allclose(weights.sum(axis=1), 1.0)
    # Rows 1 and 3 of the strip: 0.6 / (0.6 + 0.3) on the first joint.
    odd = scene.positions[:, 1].astype(int) % 2 == 1
    assert np.allclose(weights[odd, 0], 2 / 3) and np.allclose(weights[~odd, 0], 1.0)
    # The two unweighted vertices ride the never-animated rest root (slot 0).
    assert (indices[:2, 0] == 0).all() and np.allclose(weights[:2, 0], 1.0)
    assert (indices[2:, 0] != 0).all()
    assert np.allclose(np.array(binding.GetGeomBindTransformAttr().Get()), np.eye(4))


def test_mesh_topology_uvs_normals_subsets(tmp_path: Path) -> None:
    from mm3d2x.normals import corner_normals

    scene = rigged_scene(tmp_path)
    for mode in ("final", "vn"):
        stage, _ = write(scene, tmp_path / f"m_{mode}.usda", normals=mode)
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/test_model/Rig/Mesh"))
        assert list(mesh.GetFaceVertexIndicesAttr().Get()) == scene.triangles.ravel().tolist()
        assert set(mesh.GetFaceVertexCountsAttr().Get()) == {3}
        assert mesh.GetSubdivisionSchemeAttr().Get() == "none"
        st = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st")
        assert st.GetInterpolation() == "faceVarying"
        assert np.allclose(np.array(st.Get()), scene.uvs.reshape(-1, 2), atol=1e-7)  # no flip
        assert mesh.GetNormalsInterpolation() == "faceVarying"
        expected = getattr(corner_normals(scene), mode).reshape(-1, 3)
        assert np.allclose(np.array(mesh.GetNormalsAttr().Get()), expected, atol=1e-6)
        extent = np.array(mesh.GetExtentAttr().Get())
        assert np.allclose(extent, [scene.positions.min(0), scene.positions.max(0)])
    # "body" is half smoothed, so the two normal modes differ there.
    assert not np.allclose(corner_normals(scene).vn, corner_normals(scene).final)
    subsets = UsdShade.MaterialBindingAPI(mesh.GetPrim()).GetMaterialBindSubsets()
    by_name = {s.GetPrim().GetName(): s for s in subsets}
    assert sorted(by_name) == ["body", "head", "ungrouped"]  # the empty group has none
    assert list(by_name["body"].GetIndicesAttr().Get()) == list(range(10))
    assert list(by_name["ungrouped"].GetIndicesAttr().Get()) == list(range(20, 30))
    bound = {n: UsdShade.MaterialBindingAPI(s.GetPrim()).ComputeBoundMaterial()[0].GetPath().name
             for n, s in by_name.items()}
    assert bound == {"body": "red", "head": "skin_tex", "ungrouped": "default"}
    assert UsdGeom.Subset.GetFamilyType(mesh, "materialBind") == "partition"
    assert mesh.GetPrim().HasAPI(UsdShade.MaterialBindingAPI)


def test_names_sanitised_unique_and_kept(tmp_path: Path) -> None:
    scene = rigged_scene(tmp_path)
    scene.groups[0].name = "1 body"
    scene.groups[1].name = "1 body"
    stage, _ = write(scene, tmp_path / "m.usda")
    subsets = [p for p in stage.GetPrimAtPath("/test_model/Rig/Mesh").GetChildren()]
    names = [p.GetName() for p in subsets]
    assert len(set(names)) == len(names)
    assert all(Usd.Prim.IsValid(p) and p.GetName()[0] == "_" for p in subsets[:2])
    assert [p.GetDisplayName() for p in subsets[:2]] == ["1 body", "1 body"]
    points = [stage.GetPrimAtPath(f"/test_model/Rig/{n}") for n in ("tag", "tag_1")]
    assert all(p.IsA(UsdGeom.Xform) and p.GetDisplayName() == "tag" for p in points)


# -- materials and textures ------------------------------------------------------------

def _surface(stage: Usd.Stage, name: str) -> UsdShade.Shader:
    mat = UsdShade.Material(stage.GetPrimAtPath(f"/test_model/Materials/{name}"))
    return mat.ComputeSurfaceSource()[0]


def test_preview_surface_values(tmp_path: Path) -> None:
    stage, _ = write(rigged_scene(tmp_path), tmp_path / "m.usda")
    red = _surface(stage, "red")
    assert red.GetIdAttr().Get() == "UsdPreviewSurface"
    assert np.allclose(red.GetInput("diffuseColor").Get(), [0.9, 0.1, 0.1])
    assert red.GetInput("roughness").Get() == pytest.approx(np.sqrt(2 / 42), rel=1e-6)
    assert red.GetInput("metallic").Get() == 0 and red.GetInput("useSpecularWorkflow").Get() == 0
    assert red.GetInput("opacity").Get() == 1 and not red.GetInput("opacity").HasConnectedSource()
    custom = stage.GetPrimAtPath("/test_model/Materials/red").GetCustomDataByKey("mm3d2x")
    assert custom["shininess"] == 40 and tuple(custom["diffuse"]) == pytest.approx((0.9, 0.1, 0.1, 1.0))


def test_texture_network_and_files(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    stage, _ = write(rigged_scene(tmp_path), out / "m.usdc")
    surface = _surface(stage, "skin_tex")
    tex_source = surface.GetInput("diffuseColor").GetConnectedSource()[0]
    tex = UsdShade.Shader(tex_source.GetPrim())
    assert tex.GetIdAttr().Get() == "UsdUVTexture"
    assert tex.GetInput("file").Get().path == "./textures/skin.png"
    assert (tex.GetInput("wrapS").Get(), tex.GetInput("wrapT").Get()) == ("clamp", "repeat")
    reader = UsdShade.Shader(tex.GetInput("st").GetConnectedSource()[0].GetPrim())
    assert reader.GetIdAttr().Get() == "UsdPrimvarReader_float2"
    assert reader.GetInput("varname").Get() == "st"
    # The image has alpha 128 everywhere: its alpha drives opacity.
    assert surface.GetInput("opacity").GetConnectedSource()[0].GetPrim() == tex.GetPrim()
    assert (out / "textures" / "skin.png").read_bytes() == (tmp_path / "skin.png").read_bytes()


def test_opaque_texture_leaves_opacity(tmp_path: Path) -> None:
    scene = rigged_scene(tmp_path)
    write_png(tmp_path / "skin.png", alpha=False)
    stage, _ = write(scene, tmp_path / "m.usda")
    assert not _surface(stage, "skin_tex").GetInput("opacity").HasConnectedSource()


def test_non_png_texture_reencoded(tmp_path: Path) -> None:
    from PIL import Image

    scene = rigged_scene(tmp_path)
    Image.new("RGB", (2, 2), (1, 2, 3)).save(tmp_path / "skin.tga")
    scene.textures[0].resolved = tmp_path / "skin.tga"
    out = tmp_path / "o"
    out.mkdir()
    stage, _ = write(scene, out / "m.usda")
    tex = UsdShade.Shader(_surface(stage, "skin_tex").GetInput("diffuseColor")
                          .GetConnectedSource()[0].GetPrim())
    assert tex.GetInput("file").Get().path == "./textures/skin.png"
    with Image.open(out / "textures" / "skin.png") as img:
        assert img.format == "PNG" and img.getpixel((0, 0))[:3] == (1, 2, 3)


def test_missing_texture_warns_and_untextured(tmp_path: Path) -> None:
    scene = rigged_scene(tmp_path)
    scene.textures[0].resolved = None
    stage, report = write(scene, tmp_path / "m.usda")
    assert report.has("texture-missing")
    surface = _surface(stage, "skin_tex")
    assert not surface.GetInput("diffuseColor").HasConnectedSource()
    assert not (tmp_path / "textures").exists()


def test_output_is_all_or_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from mm3d2x.usd.write import writer as _writer

    out = tmp_path / "o"
    out.mkdir()

    def boom(*args: object, **kwargs: object) -> None:
        raise mm3d2x.MM3DError("simulated failure after the textures were written")

    monkeypatch.setattr(_writer._clips, "author_clips", boom)
    with pytest.raises(mm3d2x.MM3DError):
        write(rigged_scene(tmp_path), out / "m.usda")
    assert list(out.iterdir()) == []


def test_unknown_clip_selector_is_a_usage_error(tmp_path: Path) -> None:
    from mm3d2x.report import UsageError

    with pytest.raises(UsageError):
        write(rigged_scene(tmp_path), tmp_path / "m.usda", clips=["nope"])


@pytest.mark.parametrize("legacy_loop", [True, False])
def test_pre_17_clips_loop_as_their_authors_saw(tmp_path: Path, legacy_loop: bool) -> None:
    from test_usd_skel import UsdSkelPoser

    scene = rigged_scene(tmp_path)
    scene.source = SourceInfo(format="mm3d", version="1.6")
    scene.skeletal_clips[0].loop = False
    stage, _ = write(scene, tmp_path / "m.usdc", legacy_loop=legacy_loop)
    entry = stage.GetRootLayer().customLayerData["mm3d2x"]["clips"]["skeletal_0"]
    assert entry["loop"] is False and entry["effectiveLoop"] is legacy_loop
    # The end sample (at T) of a looping clip shows frame 0 again; otherwise the last pose.
    end = UsdSkelPoser(stage).points(entry["endTimeCode"])
    first = anim.vertex_positions(scene, "skeletal_0", 0.0)
    last = anim.vertex_positions(scene, "skeletal_0", 7 / 24, legacy_loop=legacy_loop)
    assert np.allclose(end, first if legacy_loop else last, atol=1e-5)
    assert not np.allclose(first, last, atol=1e-3)
