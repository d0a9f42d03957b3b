"""UsdSkel itself poses our files exactly as mm3d2x.anim does: every clip, every frame,
both clip layouts; frame clips are time-sampled points; nothing leaks between clips."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdSkel
from test_usd_writer import rigged_scene, static_scene, write

import mm3d2x
from mm3d2x import anim
from mm3d2x.scene import Scene

#: Allowed deviation, as a fraction of the rest bounding-box diagonal.
RELATIVE_TOLERANCE = 1e-5


def _diagonal(scene: Scene) -> float:
    if scene.vertex_count == 0:
        return 1.0
    return max(float(np.linalg.norm(scene.positions.max(0) - scene.positions.min(0))), 1e-9)


class UsdSkelPoser:
    """Mesh points as UsdSkel computes them (skinned when bound, else as authored)."""

    def __init__(self, stage: Usd.Stage) -> None:
        self.stage = stage
        self.refresh()

    def refresh(self) -> None:
        """Rebuild the UsdSkel caches (after a variant switch)."""
        self.cache = UsdSkel.Cache()
        self.binding = None
        for prim in self.stage.Traverse():
            if prim.IsA(UsdSkel.Root):
                root = UsdSkel.Root(prim)
                self.cache.Populate(root, Usd.PrimDefaultPredicate)
                bindings = self.cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate)
                if bindings:
                    self.binding = bindings[0]
        self.mesh = next(UsdGeom.Mesh(p) for p in self.stage.Traverse() if p.IsA(UsdGeom.Mesh))

    def points(self, code: float) -> np.ndarray:
        pts = self.mesh.GetPointsAttr().Get(code)
        if self.binding is not None:
            skel_query = self.cache.GetSkelQuery(self.binding.GetSkeleton())
            target = self.binding.GetSkinningTargets()[0]
            transforms = skel_query.ComputeSkinningTransforms(code)
            assert target.ComputeSkinnedPoints(transforms, pts, code)
        return np.asarray(pts, np.float64)


def clip_frames(stage: Usd.Stage):  # type: ignore[no-untyped-def]
    """(clip id, table entry, frame, time code) for every frame of every clip, and the
    end sample at T."""
    tcps = stage.GetTimeCodesPerSecond()
    table = stage.GetRootLayer().customLayerData["mm3d2x"]["clips"]
    for cid in sorted(table):
        entry = table[cid]
        for f in range(entry["frameCount"] + 1):
            yield cid, entry, f, entry["startTimeCode"] + f / entry["fps"] * tcps


def assert_usdskel_matches(scene: Scene, stage: Usd.Stage, scale: float = 1.0) -> int:
    """Compare UsdSkel's pose with anim.vertex_positions at every frame; returns the
    number of frames compared."""
    poser = UsdSkelPoser(stage)
    owner = next((p for p in stage.Traverse() if p.GetVariantSets().HasVariantSet("clip")), None)
    tolerance = RELATIVE_TOLERANCE * _diagonal(scene) * scale
    compared = 0
    current = None
    for cid, entry, f, code in clip_frames(stage):
        if "variant" in entry and entry["variant"] != current:
            owner.GetVariantSets().GetVariantSet("clip").SetVariantSelection(entry["variant"])
            current = entry["variant"]
            poser.refresh()
        expected = anim.vertex_positions(scene, cid, f / entry["fps"]) * scale
        got = poser.points(code)
        worst = np.abs(got - expected).max(initial=0.0)
        assert worst <= tolerance, f"{cid} frame {f} (time code {code}): off by {worst}"
        compared += 1
    return compared


@pytest.mark.parametrize("layout", ["timeline", "variants"])
def test_synthetic_poses_match_usdskel(tmp_path: Path, layout: str) -> None:
    scene = rigged_scene(tmp_path)
    stage, _ = write(scene, tmp_path / "m.usdc", usd_clips=layout)
    assert assert_usdskel_matches(scene, stage) == 9 + 7 + 4


def test_scaled_poses_match_usdskel(tmp_path: Path) -> None:
    scene = rigged_scene(tmp_path)
    stage, _ = write(scene, tmp_path / "m.usdc", scale=3.0)
    assert_usdskel_matches(scene, stage, scale=3.0)


@pytest.mark.parametrize("layout", ["timeline", "variants"])
def test_sample_poses_match_usdskel(sample_path: Path, tmp_path: Path, layout: str) -> None:
    scene, _ = mm3d2x.read(sample_path)
    stage, _ = write(scene, tmp_path / "m.usdc", usd_clips=layout)
    compared = assert_usdskel_matches(scene, stage)
    assert compared == sum(c.frame_count + 1 for _, c in scene.clips())


def test_frame_clip_points_are_the_frames(tmp_path: Path) -> None:
    scene = static_scene()
    stage, _ = write(scene, tmp_path / "s.usda")
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/static/Mesh"))
    entry = stage.GetRootLayer().customLayerData["mm3d2x"]["clips"]["frame_0"]
    step = 1000 / 12.5
    for f in range(4):
        code = entry["startTimeCode"] + f * step
        frame = scene.frame_clips[0].positions[f]
        assert np.array_equal(np.asarray(mesh.GetPointsAttr().Get(code)), frame)
        # Held until just before the next frame (USD has no STEP interpolation).
        assert np.array_equal(np.asarray(mesh.GetPointsAttr().Get(code + 0.9 * step)), frame)


def test_without_step_hold_frames_blend(tmp_path: Path) -> None:
    scene = static_scene()
    stage, _ = write(scene, tmp_path / "s.usda", usd_step_hold=False)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/static/Mesh"))
    frames = scene.frame_clips[0].positions
    halfway = np.asarray(mesh.GetPointsAttr().Get(40.0))
    assert np.allclose(halfway, (frames[0] + frames[1]) / 2, atol=1e-6)


def test_first_key_jump_is_stepped(tmp_path: Path) -> None:
    """"wave" is non-looping with its first keys at frame 3: rest until then."""
    scene = rigged_scene(tmp_path)
    stage, _ = write(scene, tmp_path / "m.usdc")
    poser = UsdSkelPoser(stage)
    entry = stage.GetRootLayer().customLayerData["mm3d2x"]["clips"]["skeletal_1"]
    frame = 120 / 30
    almost_key = entry["startTimeCode"] + 2.95 * frame
    rest = anim.vertex_positions(scene, "skeletal_1", 2 / 30)
    assert np.allclose(rest, scene.positions)
    assert np.abs(poser.points(almost_key) - rest).max() < 1e-4
    assert np.abs(poser.points(entry["startTimeCode"] + 3 * frame) - rest).max() > 0.5


def test_nothing_leaks_between_clips(tmp_path: Path) -> None:
    scene = rigged_scene(tmp_path)
    stage, _ = write(scene, tmp_path / "m.usdc")
    poser = UsdSkelPoser(stage)
    table = stage.GetRootLayer().customLayerData["mm3d2x"]["clips"]
    frame_entry = table["frame_0"]
    skel_query = poser.cache.GetSkelQuery(poser.binding.GetSkeleton())
    for code in (frame_entry["startTimeCode"], frame_entry["endTimeCode"]):
        # The skeleton rests during the frame clip: skinning is the identity.
        transforms = np.asarray(skel_query.ComputeSkinningTransforms(code))
        assert np.allclose(transforms, np.eye(4), atol=1e-6)
    mesh = poser.mesh
    for cid in ("skeletal_0", "skeletal_1"):
        for code in (table[cid]["startTimeCode"], table[cid]["endTimeCode"]):
            assert np.allclose(np.asarray(mesh.GetPointsAttr().Get(code)), scene.positions, atol=1e-6)


def test_points_follow_the_clip(tmp_path: Path) -> None:
    scene = rigged_scene(tmp_path)
    stage, _ = write(scene, tmp_path / "m.usdc")
    cache = UsdGeom.XformCache()
    prims = [stage.GetPrimAtPath(f"/test_model/Rig/{n}") for n in ("tag", "tag_1")]
    for cid, entry, f, code in clip_frames(stage):
        if f == entry["frameCount"]:
            continue
        expected = anim.point_transforms(scene, cid, f / entry["fps"])
        cache.SetTime(code)
        for pi, prim in enumerate(prims):
            got = np.array(cache.GetLocalToWorldTransform(prim)).T
            assert np.allclose(got, expected[pi], atol=1e-6), (cid, f, pi)


def test_blended_point_follows_the_clip(tmp_path: Path) -> None:
    scene = rigged_scene(tmp_path, blended_point=True)
    stage, _ = write(scene, tmp_path / "m.usdc")
    prim = stage.GetPrimAtPath("/test_model/Rig/tag_1")
    cache = UsdGeom.XformCache()
    for cid, entry, f, code in clip_frames(stage):
        if f == entry["frameCount"] or entry["kind"] != "skeletal":
            continue
        cache.SetTime(code)
        got = np.array(cache.GetLocalToWorldTransform(prim)).T
        assert np.allclose(got, anim.point_transforms(scene, cid, f / entry["fps"])[1], atol=1e-6)
