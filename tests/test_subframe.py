"""The dense bake's sub-frame check keeps its promise: played back with lerp/slerp
between its samples, every skinned vertex stays within the sub-frame tolerance × the
rest diagonal of the program's own motion at every time between frames (measured at
many points per interval), with no more sub-frame samples than the check measured at
every interval (tests/subframe_reference.py) adds."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from mm3d2x import anim, read
from mm3d2x.anim.bake import _JUMP_INTERVAL_FRAMES
from mm3d2x.anim.pose import LocalPose, skeletal_local_pose
from mm3d2x.scene import Influences, Joint, JointKeys, KeyTrack, Scene, SkeletalClip, SourceInfo

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conftest import SAMPLE_FILES, shared_sample  # noqa: E402
from subframe_reference import reference_refinement  # noqa: E402

#: Random rigs per tolerance.
RIGS = 16
#: Points measured inside every interval between samples.
PROBES = np.linspace(0.0, 1.0, 17)[1:-1]


def random_rig(seed: int) -> Scene:
    """A random joint tree skinning random vertices, with one clip whose rotation
    keys (up to ±1.5 rad per axis) sit 1–12 frames apart; translation keys on some."""
    rng = np.random.default_rng(seed)
    count = int(rng.integers(1, 12))
    scene = Scene(name=f"rig{seed}", source=SourceInfo(format="mm3d", version="1.7"))
    for j in range(count):
        parent = -1 if j == 0 else int(rng.integers(0, j))
        scene.joints.append(Joint(f"j{j}", parent, rotation=rng.uniform(-0.5, 0.5, 3),
                                  translation=rng.uniform(-2.0, 2.0, 3)))
    vertices = int(rng.integers(4, 60))
    scene.positions = rng.uniform(-3.0, 3.0, (vertices, 3))
    inf = Influences.empty(vertices)
    inf.joints[:, 0] = rng.integers(0, count, vertices)
    inf.weights[:, 0] = 1.0
    second = rng.random(vertices) < 0.5
    inf.joints[second, 1] = rng.integers(0, count, int(second.sum()))
    inf.weights[second, 1] = rng.uniform(0.1, 1.0, int(second.sum()))
    scene.vertex_influences = inf
    frame_count = int(rng.integers(4, 60))
    keys = {}
    for j in range(count):
        if rng.random() < 0.2:
            continue
        frames = np.unique(np.concatenate([[int(rng.integers(0, 3))],
                                           np.cumsum(rng.integers(1, 13, 8))]))
        frames = frames[frames < frame_count]
        rot = KeyTrack(frames, rng.uniform(-1.5, 1.5, (frames.size, 3)))
        trans = KeyTrack(frames[::2], rng.uniform(-0.5, 0.5, (frames[::2].size, 3))) \
            if rng.random() < 0.5 else KeyTrack(np.zeros(0, np.int64), np.zeros((0, 3)))
        keys[j] = JointKeys(rot, trans)
    clip = SkeletalClip("clip", float(rng.choice([10.0, 24.0, 30.0])), frame_count,
                        bool(rng.random() < 0.5), keys)
    scene.skeletal_clips = [clip]
    return scene


def worst_between_frames(scene: Scene, clip: SkeletalClip, bake: anim.SkeletalBake) -> float:
    """Largest distance of any skinned vertex between the program's pose and playback
    of the bake's samples, at PROBES inside every interval (first-key jumps aside)."""
    times = bake.times
    span = np.diff(times)
    rows = np.flatnonzero(span > _JUMP_INTERVAL_FRAMES / bake.fps)
    at = (times[rows, None] + span[rows, None] * PROBES).ravel()
    full = skeletal_local_pose(scene, clip, times)  # every joint, not just the animated
    played = anim.interpolate_samples(times, full, at)
    exact = skeletal_local_pose(scene, clip, at)
    v_played = anim.skin_positions(scene, anim.local_to_world(scene, played))
    v_exact = anim.skin_positions(scene, anim.local_to_world(scene, exact))
    return float(np.linalg.norm(v_played - v_exact, axis=-1).max(initial=0.0))


def reference_times(scene: Scene, clip: SkeletalClip, tolerance: float,
                    max_passes: int = 4) -> np.ndarray:
    """Sample times of the old refinement (four rounds at most, as it was)."""
    frames_only = anim.bake_skeletal(scene, clip, subframe_tolerance=None)
    pose = skeletal_local_pose(scene, clip, frames_only.times)
    times, _ = reference_refinement(scene, clip, frames_only.times,
                                    LocalPose(pose.translations, pose.rotations),
                                    frames_only.fps, tolerance, True, max_passes)
    return times


def check_promise(scene: Scene, clip: SkeletalClip, tolerance: float) -> tuple[int, int]:
    """(sub-frame samples now, before), after checking that the bake keeps the promise
    and adds no more samples than before wherever the old check finished (where it gave
    up after its four rounds, more samples are needed to keep the promise)."""
    bake = anim.bake_skeletal(scene, clip, subframe_tolerance=tolerance)
    limit = tolerance * anim.rest_bbox_diagonal(scene)
    assert worst_between_frames(scene, clip, bake) <= limit
    before = reference_times(scene, clip, tolerance)
    if np.array_equal(before, reference_times(scene, clip, tolerance, max_passes=5)):
        assert bake.times.size <= before.size
    frames = clip.frame_count + 1
    return bake.times.size - frames, before.size - frames


@pytest.mark.slow
@pytest.mark.slow
@pytest.mark.parametrize("tolerance", [1e-3, 1e-4])
def test_random_rigs_stay_within_tolerance_between_frames(tolerance: float) -> None:
    counts = np.array([check_promise(scene, scene.skeletal_clips[0], tolerance)
                       for scene in map(random_rig, range(RIGS))])
    assert counts[:, 0].sum() > 0  # the rigs do turn fast enough to need sub-frame samples


@pytest.mark.slow
@pytest.mark.parametrize("folder", sorted(SAMPLE_FILES))
def test_samples_stay_within_tolerance_between_frames(folder: str) -> None:
    scene, _ = read(shared_sample(folder))
    for clip in scene.skeletal_clips:
        check_promise(scene, clip, anim.SUBFRAME_TOLERANCE)


def test_the_bound_alone_settles_gentle_clips() -> None:
    # Keys 10 frames apart turning 0.3 rad: the bound is far below the tolerance, so no
    # interval needs measuring and none gets a sample.
    scene = random_rig(3)
    clip = scene.skeletal_clips[0]
    for keys in clip.keys.values():
        keys.rotation.frames[:] = np.arange(keys.rotation.frames.size) * 10
        keys.rotation.values[:] = np.clip(keys.rotation.values, -0.1, 0.1)
    from mm3d2x.anim import subframe

    bake = anim.bake_skeletal(scene, clip, subframe_tolerance=None)
    pose = skeletal_local_pose(scene, clip, bake.times)
    limit = anim.SUBFRAME_TOLERANCE * anim.rest_bbox_diagonal(scene)
    reach = np.linalg.norm(pose.translations, axis=-1).max(axis=0)
    radii = subframe.joint_radii(scene, anim.rest_world_matrices(scene)[:, :3, 3])
    bounds = subframe.interval_bounds(
        subframe.rotation_gaps(scene, clip, bake.times, pose, bake.fps, True,
                               np.arange(bake.times.size - 1)),
        subframe.chain_levers(anim.joint_parents(scene), radii, reach))
    assert np.isfinite(bounds).all() and (bounds < limit).all()
    # the same bound from where the samples themselves sit between keys
    segments: dict = {}
    pose = skeletal_local_pose(scene, clip, bake.times, segments=segments)
    from_samples = subframe.interval_bounds(
        subframe.sample_gaps(scene, segments, pose, np.arange(bake.times.size - 1)),
        subframe.chain_levers(anim.joint_parents(scene), radii, reach))
    np.testing.assert_allclose(from_samples, bounds, rtol=1e-9, atol=1e-15)
    # and the bound does bound what is measured between frames
    assert worst_between_frames(scene, clip, anim.bake_skeletal(scene, clip)) <= bounds.max()


def test_the_key_segment_bound_bounds_what_is_measured() -> None:
    # Whenever the bound from the keys alone settles a clip, playback of the frame
    # samples stays within the tolerance between frames, measured; a key off a whole
    # frame leaves it to the interval checks.
    from mm3d2x.anim import subframe
    from mm3d2x.anim.clips import effective_loop

    settled = 0
    for seed in range(RIGS):
        scene = random_rig(seed)
        clip = scene.skeletal_clips[0]
        frames_only = anim.bake_skeletal(scene, clip, subframe_tolerance=None)
        segments: dict = {}
        pose = skeletal_local_pose(scene, clip, frames_only.times, segments=segments)
        measured = worst_between_frames(scene, clip, frames_only)
        diagonal = anim.rest_bbox_diagonal(scene)
        for tolerance in (1e-3, 1e-2, 1e-1):
            rig = subframe._Rig(scene, tolerance, pose.translations)
            arcs = subframe.key_arcs(segments["rotation"][0], clip.frame_count,
                                     effective_loop(scene, clip))
            if subframe.settled_by_key_segments(
                    segments, rig, clip.frame_count, arcs,
                    frames_only.times.size == clip.frame_count + 1):
                settled += 1
                assert measured <= tolerance * diagonal
    assert settled > 0  # some of the rigs are gentle enough
    scene = random_rig(3)
    clip = scene.skeletal_clips[0]

    def settles_at_any_tolerance() -> bool:
        segments: dict = {}
        times = anim.bake_skeletal(scene, clip, subframe_tolerance=None).times
        pose = skeletal_local_pose(scene, clip, times, segments=segments)
        rig = subframe._Rig(scene, 1e6, pose.translations)
        arcs = subframe.key_arcs(segments["rotation"][0], clip.frame_count,
                                 effective_loop(scene, clip))
        return subframe.settled_by_key_segments(segments, rig, clip.frame_count, arcs, True)

    assert settles_at_any_tolerance()
    keys = next(k for k in clip.keys.values() if len(k.rotation) > 1)
    keys.rotation.frames = keys.rotation.frames.astype(np.float64)
    keys.rotation.frames[-1] -= 0.5
    assert not settles_at_any_tolerance()


def test_keys_on_whole_frames_put_every_interval_in_one_key_segment() -> None:
    # Where every key sits on a whole frame, the gaps from the segments alone equal
    # the gaps that check each interval's two ends or its midpoint (which together
    # leave none unbounded); the first-key jumps are steps, not motion, and not checked.
    from mm3d2x.anim import subframe
    from mm3d2x.anim.clips import effective_loop

    for seed in range(RIGS):
        scene = random_rig(seed)
        clip = scene.skeletal_clips[0]
        times = anim.bake_skeletal(scene, clip, subframe_tolerance=None).times
        segments: dict = {}
        pose = skeletal_local_pose(scene, clip, times, segments=segments)
        assert subframe.keys_on_frames(segments, clip.frame_count)
        rows = np.flatnonzero(np.diff(times) > _JUMP_INTERVAL_FRAMES / clip.fps)
        checked = subframe.sample_gaps(scene, segments, pose, rows)
        # an interval ending on a track's last key is bounded from its midpoint instead
        checked = np.where(np.isfinite(checked), checked, subframe.rotation_gaps(
            scene, clip, times, pose, clip.fps, True, rows))
        _, key_cos = subframe.key_arcs(segments["rotation"][0], clip.frame_count,
                                       effective_loop(scene, clip))
        fast = subframe.frame_gaps(segments["rotation"], rows, key_cos, len(scene.joints))
        assert np.isfinite(checked).all()
        np.testing.assert_allclose(fast, checked, rtol=1e-12, atol=1e-15)
        for picked in (slice(None, None, 2), slice(1, 4)):  # scattered rows, a run of rows
            np.testing.assert_allclose(
                subframe.frame_gaps(segments["rotation"], rows[picked], key_cos,
                                    len(scene.joints)),
                checked[picked], rtol=1e-12, atol=1e-15)


def off_frame_rig(seed: int) -> Scene:
    """:func:`random_rig` with every rotation key after a track's first half a frame
    later: key segments that begin and end inside frame intervals."""
    scene = random_rig(seed)
    clip = scene.skeletal_clips[0]
    for keys in clip.keys.values():
        frames = keys.rotation.frames.astype(np.float64)
        frames[1:] = np.minimum(frames[1:] + 0.5, clip.frame_count - 1)
        frames, first = np.unique(frames, return_index=True)
        keys.rotation = KeyTrack(frames, keys.rotation.values[first])
    return scene


@pytest.mark.slow
def test_keys_off_whole_frames_stay_within_tolerance_between_frames() -> None:
    # A key inside a frame interval can turn a joint away and back between two close
    # samples: such intervals are measured, not skipped for their small step, so the
    # promise holds; no more samples than the old check wherever it kept it.
    tolerance = 1e-3
    added = 0
    for scene in map(off_frame_rig, range(RIGS)):
        clip = scene.skeletal_clips[0]
        bake = anim.bake_skeletal(scene, clip, subframe_tolerance=tolerance)
        limit = tolerance * anim.rest_bbox_diagonal(scene)
        assert worst_between_frames(scene, clip, bake) <= limit
        before = reference_times(scene, clip, tolerance)
        old = anim.bake_skeletal(scene, clip, subframe_tolerance=None)
        old.times = before
        if (np.array_equal(before, reference_times(scene, clip, tolerance, max_passes=5))
                and worst_between_frames(scene, clip, old) <= limit):
            assert bake.times.size <= before.size
        added += bake.times.size - clip.frame_count - 1
    assert added > 0
