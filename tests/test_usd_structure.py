"""USD outputs shaped for pipelines: the ``clip`` variant set on the default prim (so
clips switch the same way on every referenced instance), assetInfo, kind, extentsHint
and per-frame mesh extents, ``--no-usd-frame-normals`` and ``--usd-clips per-prim``;
usd-core's validators accept every layout, and UsdSkel poses each as the program."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import shared_sample
from pxr import Sdf, Usd, UsdGeom, UsdSkel
from test_usd_skel import RELATIVE_TOLERANCE, _diagonal, clip_frames
from test_usd_writer import rigged_scene, static_scene, validate, write

import mm3d2x
from mm3d2x import anim
from mm3d2x.scene import Scene

LAYOUTS = ["timeline", "variants", "per-prim"]


class InstancePoser:
    """Mesh points of the model under ``root`` as UsdSkel poses them (skinned when
    bound, else as authored), in the model's own space."""

    def __init__(self, stage: Usd.Stage, root: str) -> None:
        self.stage = stage
        self.root = stage.GetPrimAtPath(root)
        self.refresh()

    def refresh(self) -> None:
        self.cache = UsdSkel.Cache()
        self.binding = None
        prims = list(Usd.PrimRange(self.root))
        for prim in prims:
            if prim.IsA(UsdSkel.Root):
                skel_root = UsdSkel.Root(prim)
                self.cache.Populate(skel_root, Usd.PrimDefaultPredicate)
                bindings = self.cache.ComputeSkelBindings(skel_root, Usd.PrimDefaultPredicate)
                self.binding = bindings[0] if bindings else None
        self.mesh = next(UsdGeom.Mesh(p) for p in prims if p.IsA(UsdGeom.Mesh))

    def points(self, code: float) -> np.ndarray:
        pts = self.mesh.GetPointsAttr().Get(code)
        if self.binding is not None:
            query = self.cache.GetSkelQuery(self.binding.GetSkeleton())
            target = self.binding.GetSkinningTargets()[0]
            assert target.ComputeSkinnedPoints(query.ComputeSkinningTransforms(code), pts, code)
        return np.asarray(pts, np.float64)


def _bind(stage: Usd.Stage, animation: str) -> None:
    """Bind a per-prim clip's SkelAnimation (in the session layer, as a pipeline would)."""
    skeleton = next(p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton))
    with Usd.EditContext(stage, stage.GetSessionLayer()):
        UsdSkel.BindingAPI(skeleton).CreateAnimationSourceRel().SetTargets([Sdf.Path(animation)])


def _posed_everywhere(stage: Usd.Stage, scene: Scene) -> list[tuple[str, float, np.ndarray]]:
    """(clip id, time code, UsdSkel's points) at every frame of every clip, switching
    variants or binding per-prim animations as the clip table says; each pose is also
    checked against the program's."""
    root = stage.GetDefaultPrim()
    poser = InstancePoser(stage, str(root.GetPath()))
    tolerance = RELATIVE_TOLERANCE * _diagonal(scene)
    out = []
    for cid, entry, f, code in clip_frames(stage):
        if "variant" in entry:
            root.GetVariantSets().GetVariantSet("clip").SetVariantSelection(entry["variant"])
            poser.refresh()
        if "animation" in entry:
            _bind(stage, entry["animation"])
            poser.refresh()
        got = poser.points(code)
        expected = anim.vertex_positions(scene, cid, f / entry["fps"])
        assert np.abs(got - expected).max(initial=0.0) <= tolerance, (cid, f)
        out.append((cid, code, got))
    return out


@pytest.mark.parametrize("layout", LAYOUTS)
def test_model_prim_carries_the_pipeline_metadata(tmp_path: Path, layout: str) -> None:
    src = shared_sample("mm3d_model_equal_test")  # skinned, skeletal and frame clips
    scene, _ = mm3d2x.read(src)
    out = tmp_path / "equal.usdc"
    mm3d2x.convert(src, out, usd_clips=layout)
    stage = Usd.Stage.Open(str(out))
    root = stage.GetDefaultPrim()
    model = Usd.ModelAPI(root)
    assert model.GetKind() == "component"
    assert model.GetAssetName() == root.GetName()
    assert model.GetAssetIdentifier().path == "equal.usdc"
    assert "converterVersion" in stage.GetRootLayer().customLayerData["mm3d2x"]
    owners = [p for p in stage.Traverse() if p.GetVariantSets().HasVariantSet("clip")]
    assert owners == ([root] if layout == "variants" else [])
    assert validate(stage) == ([], [])

    # extentsHint bounds every pose UsdSkel shows, and is tight (some pose reaches
    # each face of the box).
    poses = _posed_everywhere(stage, scene)
    hint = np.asarray(UsdGeom.ModelAPI(root).GetExtentsHint(), np.float64)
    assert hint.shape == (2, 3)
    points = np.concatenate([p for _c, _t, p in poses] + [np.asarray(scene.positions)])
    slack = RELATIVE_TOLERANCE * _diagonal(scene)
    assert np.all(points.min(axis=0) >= hint[0] - slack)
    assert np.all(points.max(axis=0) <= hint[1] + slack)
    assert np.abs(points.min(axis=0) - hint[0]).max() <= slack
    assert np.abs(points.max(axis=0) - hint[1]).max() <= slack
    # Every frame-clip pose's mesh extent is that pose's own box.
    mesh = next(UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))
    for cid, code, _got in poses:
        if not cid.startswith("frame_"):
            continue
        authored = np.asarray(mesh.GetPointsAttr().Get(code), np.float64)
        extent = np.asarray(mesh.GetExtentAttr().Get(code), np.float64)
        assert np.allclose(extent, [authored.min(axis=0), authored.max(axis=0)], atol=0)


def test_unskinned_and_skinned_models_switch_clips_on_the_default_prim(tmp_path: Path) -> None:
    for scene, name in ((static_scene(), "static"), (rigged_scene(tmp_path), "rigged")):
        stage, _ = write(scene, tmp_path / f"{name}.usda", usd_clips="variants")
        owners = [p for p in stage.Traverse() if p.GetVariantSets().HasVariantSet("clip")]
        assert owners == [stage.GetDefaultPrim()], name
        assert validate(stage) == ([], [])


def test_two_referenced_instances_play_different_clips(tmp_path: Path) -> None:
    src = shared_sample("mm3d_model_equal_test")
    scene, _ = mm3d2x.read(src)
    asset = tmp_path / "equal.usdc"
    mm3d2x.convert(src, asset, usd_clips="variants")
    own = Usd.Stage.Open(str(asset))
    table = own.GetRootLayer().customLayerData["mm3d2x"]["clips"]
    tcps = own.GetTimeCodesPerSecond()
    skeletal = next(c for c in sorted(table) if table[c]["kind"] == "skeletal")
    frame = next(c for c in sorted(table) if table[c]["kind"] == "frame")

    shot = Usd.Stage.CreateInMemory()
    shot.SetTimeCodesPerSecond(tcps)  # else the reference rescales the asset's time
    UsdGeom.SetStageUpAxis(shot, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(shot, 1.0)
    shot.SetDefaultPrim(UsdGeom.Xform.Define(shot, "/World").GetPrim())
    paths = {"/World/A": skeletal, "/World/B": frame}
    for path, cid in paths.items():
        prim = UsdGeom.Xform.Define(shot, path).GetPrim()
        prim.GetReferences().AddReference(str(asset))  # the default prim
        prim.GetVariantSets().GetVariantSet("clip").SetVariantSelection(table[cid]["variant"])
    tolerance = RELATIVE_TOLERANCE * _diagonal(scene)
    posers = {path: InstancePoser(shot, path) for path in paths}
    moved = dict.fromkeys(paths, 0.0)
    for path, cid in paths.items():
        entry = table[cid]
        for f in range(entry["frameCount"]):
            code = entry["startTimeCode"] + f / entry["fps"] * tcps
            got = posers[path].points(code)
            expected = anim.vertex_positions(scene, cid, f / entry["fps"])
            assert np.abs(got - expected).max() <= tolerance, (path, cid, f)
            moved[path] = max(moved[path], float(np.abs(expected - scene.positions).max()))
    # Both clips really move the model, so each instance shows its own clip.
    assert min(moved.values()) > 100 * tolerance
    assert validate(shot) == ([], [])


def test_per_prim_clips_sit_under_the_skeleton(tmp_path: Path) -> None:
    src = shared_sample("mm3d_model_equal_test")
    scene, _ = mm3d2x.read(src)
    out = tmp_path / "equal.usda"
    mm3d2x.convert(src, out, usd_clips="per-prim")
    stage = Usd.Stage.Open(str(out))
    skeleton = next(p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton))
    animations = [p for p in skeleton.GetChildren() if p.IsA(UsdSkel.Animation)]
    names = [c.name for c in scene.skeletal_clips]
    assert [p.GetName() for p in animations] == names
    assert not [p for p in stage.Traverse() if p.IsA(UsdSkel.Animation)
                and p.GetParent() != skeleton]
    table = stage.GetRootLayer().customLayerData["mm3d2x"]["clips"]
    assert sorted(table[c]["animation"] for c in table if table[c]["kind"] == "skeletal") == \
        sorted(str(p.GetPath()) for p in animations)
    bound = UsdSkel.BindingAPI(skeleton).GetAnimationSourceRel().GetTargets()
    assert bound == [animations[0].GetPath()]
    # Read back: every clip as written.
    back, _ = mm3d2x.read(out)
    assert [c.name for c in back.skeletal_clips] == names
    for cid, clip in scene.clips():
        fps = anim.clip_fps(clip)
        for f in range(int(clip.frame_count)):
            assert np.allclose(anim.vertex_positions(back, cid, f / fps),
                               anim.vertex_positions(scene, cid, f / fps),
                               atol=RELATIVE_TOLERANCE * _diagonal(scene))


def test_without_frame_normals_the_mesh_holds_none(tmp_path: Path) -> None:
    src = shared_sample("md2_faerie")
    full, small = tmp_path / "full.usdc", tmp_path / "small.usdc"
    mm3d2x.convert(src, full)
    mm3d2x.convert(src, small, usd_frame_normals=False)
    stage = Usd.Stage.Open(str(small))
    mesh = next(UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))
    assert not mesh.GetNormalsAttr().HasAuthoredValue()
    assert validate(stage) == ([], [])
    before, after = full.stat().st_size, small.stat().st_size
    print(f"\nfaerie.usdc: {before} bytes with frame normals, {after} without")
    assert after < 0.7 * before
    scene, _ = mm3d2x.read(src)
    _posed_everywhere(stage, scene)  # the points still move as the program's
    # A model without frame clips keeps its normals.
    rigged = tmp_path / "cally.usdc"
    mm3d2x.convert(shared_sample("cal3d_cally"), rigged, usd_frame_normals=False)
    rigged_stage = Usd.Stage.Open(str(rigged))
    mesh = next(UsdGeom.Mesh(p) for p in rigged_stage.Traverse() if p.IsA(UsdGeom.Mesh))
    assert mesh.GetNormalsAttr().HasAuthoredValue()


@pytest.mark.parametrize("layout", LAYOUTS)
def test_samples_validate_in_every_layout(sample_path: Path, tmp_path: Path, layout: str) -> None:
    scene, _ = mm3d2x.read(sample_path)
    stage, _ = write(scene, tmp_path / "out.usdc", usd_clips=layout,
                     usd_frame_normals=layout != "per-prim")
    assert validate(stage) == ([], [])
    if layout == "per-prim":
        _posed_everywhere(stage, scene)


def test_frame_clip_normals_are_indexed_per_vertex(tmp_path: Path) -> None:
    from mm3d2x.normals import corner_normals

    src = shared_sample("md2_faerie")
    scene, _ = mm3d2x.read(src)
    out = tmp_path / "faerie.usdc"
    mm3d2x.convert(src, out)
    stage = Usd.Stage.Open(str(out))
    mesh = next(UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))
    normals = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("normals")
    assert normals.IsIndexed() and normals.GetInterpolation() == "faceVarying"
    assert not mesh.GetNormalsAttr().HasAuthoredValue()
    rest = corner_normals(scene).final.reshape(-1, 3)
    assert np.allclose(np.asarray(normals.ComputeFlattened()), rest, atol=1e-6)
    corners = scene.triangles.reshape(-1)
    table = stage.GetRootLayer().customLayerData["mm3d2x"]["clips"]
    tcps = stage.GetTimeCodesPerSecond()
    checked = 0
    for cid, clip in scene.clips():
        entry = table[cid]
        for f in range(0, int(clip.frame_count), 5):
            code = entry["startTimeCode"] + f / entry["fps"] * tcps
            values = np.asarray(normals.Get(code))
            assert values.shape == (scene.vertex_count, 3)  # one per vertex, not per corner
            assert np.array_equal(np.asarray(normals.GetIndices(code)), corners)
            expected = anim.frame_vertex_normals(scene, clip, f)[corners]
            assert np.allclose(np.asarray(normals.ComputeFlattened(code)), expected, atol=1e-6)
            checked += 1
    assert checked > 10
    assert validate(stage) == ([], [])
    # A skinned mesh keeps the plain attribute, which UsdSkel's own baking skins.
    skinned = tmp_path / "equal.usda"
    mm3d2x.convert(shared_sample("mm3d_model_equal_test"), skinned)
    skinned_stage = Usd.Stage.Open(str(skinned))
    mesh = next(UsdGeom.Mesh(p) for p in skinned_stage.Traverse() if p.IsA(UsdGeom.Mesh))
    assert not UsdGeom.PrimvarsAPI(mesh).GetPrimvar("normals")
    table = skinned_stage.GetRootLayer().customLayerData["mm3d2x"]["clips"]
    entry = next(e for e in table.values() if e["kind"] == "skeletal")
    code = (entry["startTimeCode"] + entry["endTimeCode"]) / 2
    unskinned = np.asarray(mesh.GetNormalsAttr().Get(code))
    assert UsdSkel.BakeSkinning(skinned_stage.Traverse())
    assert np.abs(np.asarray(mesh.GetNormalsAttr().Get(code)) - unskinned).max() > 1e-3
    # ARKit's Quick Look gets the plain attribute.
    arkit = tmp_path / "faerie.usdz"
    mm3d2x.convert(src, arkit, arkit=True)
    arkit_stage = Usd.Stage.Open(str(arkit))
    mesh = next(UsdGeom.Mesh(p) for p in arkit_stage.Traverse() if p.IsA(UsdGeom.Mesh))
    assert mesh.GetNormalsAttr().HasAuthoredValue()
    assert not UsdGeom.PrimvarsAPI(mesh).GetPrimvar("normals")
