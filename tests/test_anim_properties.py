"""Properties of the animation evaluator over random rigs and clips (hypothesis)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_anim import reference_skin

from mm3d2x import anim
from mm3d2x.scene import Influences, Joint, JointKeys, KeyTrack, Scene, SkeletalClip, SourceInfo

SETTINGS = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])
angles = st.floats(-3.0, 3.0, allow_nan=False)
coords = st.floats(-4.0, 4.0, allow_nan=False)


@st.composite
def rigs(draw: st.DrawFn) -> Scene:
    """A random acyclic skeleton (parents may come after children) with skinned
    vertices of 1–4 influences."""
    count = draw(st.integers(1, 6))
    tree = [-1] + [draw(st.integers(-1, j - 1)) for j in range(1, count)]
    perm = draw(st.permutations(range(count)))  # relabel: forward references appear
    where = {old: new for new, old in enumerate(perm)}
    parents = [-1] * count
    for old, p in enumerate(tree):
        parents[where[old]] = -1 if p < 0 else where[p]
    scene = Scene(source=SourceInfo(format="mm3d", version="1.7"))
    for j in range(count):
        scene.joints.append(Joint(f"j{j}", parents[j],
                                  rotation=np.array(draw(st.lists(angles, min_size=3, max_size=3))),
                                  translation=np.array(draw(st.lists(coords, min_size=3, max_size=3)))))
    verts = draw(st.integers(1, 12))
    seed = draw(st.integers(0, 2**31))
    rng = np.random.default_rng(seed)
    scene.positions = rng.uniform(-5, 5, (verts, 3))
    inf = Influences.empty(verts)
    for v in range(verts):
        k = int(rng.integers(1, min(4, count) + 1))
        inf.joints[v, :k] = rng.choice(count, size=k, replace=False)
        inf.weights[v, :k] = rng.uniform(0.05, 1.0, k)
    scene.vertex_influences = inf
    return scene


@st.composite
def clips(draw: st.DrawFn, scene: Scene, zero: bool = False) -> SkeletalClip:
    frames = draw(st.integers(1, 15))
    fps = draw(st.sampled_from([7.0, 10.0, 24.0, 30.0]))
    keys = {}
    for j in range(len(scene.joints)):
        tracks = []
        for _ in range(2):
            kf = sorted(draw(st.sets(st.integers(0, frames - 1), max_size=4)))
            if zero:
                values = np.zeros((len(kf), 3))
            else:
                values = np.array([draw(st.lists(angles, min_size=3, max_size=3)) for _ in kf])
            tracks.append(KeyTrack(np.array(kf, dtype=np.int64), values.reshape(-1, 3)))
        keys[j] = JointKeys(rotation=tracks[0], translation=tracks[1])
    return SkeletalClip("c", fps=fps, frame_count=frames, loop=draw(st.booleans()), keys=keys)


@SETTINGS
@given(data=st.data())
def test_zero_delta_keys_leave_every_vertex_at_rest(data: st.DataObject) -> None:
    scene = data.draw(rigs())
    clip = data.draw(clips(scene, zero=True))
    times = np.array(data.draw(st.lists(st.floats(0.0, 5.0), min_size=1, max_size=6)))
    world = anim.skeletal_world_matrices(scene, clip, times)
    np.testing.assert_allclose(world, np.broadcast_to(anim.rest_world_matrices(scene),
                                                      world.shape), atol=1e-12)
    np.testing.assert_allclose(anim.skin_positions(scene, world),
                               np.broadcast_to(scene.positions, (len(times),) + scene.positions.shape),
                               atol=1e-11)


@SETTINGS
@given(data=st.data())
def test_looping_clip_repeats_after_its_duration(data: st.DataObject) -> None:
    scene = data.draw(rigs())
    clip = data.draw(clips(scene))
    clip.loop = True
    period = anim.clip_duration(clip)
    t = np.array(data.draw(st.lists(st.floats(0.0, period), min_size=1, max_size=6)))
    a = anim.skeletal_world_matrices(scene, clip, t)
    b = anim.skeletal_world_matrices(scene, clip, t + period)
    c = anim.skeletal_world_matrices(scene, clip, t + 3 * period)
    # Equal up to rounding of t + T (times within 1e-9 frames of a key snap onto it).
    np.testing.assert_allclose(b, a, atol=1e-7)
    np.testing.assert_allclose(c, a, atol=1e-7)


def compose_rig(scene: Scene, translations: np.ndarray, quats: np.ndarray) -> np.ndarray:
    """World matrices from local TRS by recursion over parents (no package code)."""
    def local(j: int) -> np.ndarray:
        x, y, z, w = quats[j] / np.linalg.norm(quats[j])
        m = np.eye(4)
        m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
        m[:3, 3] = translations[j]
        return m

    def world(j: int) -> np.ndarray:
        p = scene.joints[j].parent
        return local(j) if p < 0 else world(p) @ local(j)

    return np.array([world(j) for j in range(len(scene.joints))])


@pytest.mark.slow
@SETTINGS
@given(data=st.data())
def test_dense_bake_samples_reproduce_direct_evaluation(data: st.DataObject) -> None:
    scene = data.draw(rigs())
    clip = data.draw(clips(scene))
    scene.skeletal_clips = [clip]
    bake = anim.bake_skeletal(scene, clip)
    rest = anim.skeletal_local_pose(scene, SkeletalClip("rest"), np.zeros(1))
    fps = anim.clip_fps(clip)
    frame_times = np.arange(clip.frame_count) / fps
    for t in frame_times:
        i = int(np.flatnonzero(np.isclose(bake.times, t, rtol=0, atol=1e-12))[0])
        trans = rest.translations[0].copy()
        quats = rest.rotations[0].copy()
        trans[bake.joints] = bake.translations[i]
        quats[bake.joints] = bake.rotations[i]
        world = compose_rig(scene, trans, quats)
        direct = anim.vertex_positions(scene, clip, float(t))
        np.testing.assert_allclose(reference_skin(scene, world), direct, atol=1e-9)
    # Consecutive samples never flip hemisphere.
    assert (np.sum(bake.rotations[1:] * bake.rotations[:-1], axis=-1) >= 0).all()
