"""The rest rig the sub-frame checks of one scene's clips share: sharing it changes no
bake, and it is never used for a scene other than the one it describes."""

from __future__ import annotations

import dataclasses

import numpy as np

from mm3d2x import anim
from mm3d2x.scene import Influences, Joint, JointKeys, KeyTrack, Scene, SkeletalClip, SourceInfo


def chain_rig(clips: int = 3, seed: int = 3) -> Scene:
    """A chain of joints skinning a cloud of vertices, with clips of fast turns keyed
    every 5 frames (they need samples between frames)."""
    rng = np.random.default_rng(seed)
    count = 8
    scene = Scene(name="chain", source=SourceInfo(format="mm3d", version="1.7"))
    for j in range(count):
        scene.joints.append(Joint(f"j{j}", j - 1, rotation=rng.uniform(-0.3, 0.3, 3),
                                  translation=np.array([0.0, 1.0 if j else 0.0, 0.0])))
    vertices = 200
    scene.positions = rng.uniform(-1.0, 1.0, (vertices, 3)) + np.array([0.0, 4.0, 0.0])
    inf = Influences.empty(vertices)
    inf.joints[:, 0] = rng.integers(0, count, vertices)
    inf.weights[:, 0] = 1.0
    scene.vertex_influences = inf
    frames = np.arange(0, 40, 5)
    for c in range(clips):
        keys = {j: JointKeys(KeyTrack(frames, rng.uniform(-1.2, 1.2, (frames.size, 3))),
                             KeyTrack(np.zeros(0, np.int64), np.zeros((0, 3))))
                for j in range(count)}
        scene.skeletal_clips.append(SkeletalClip(f"clip{c}", 24.0, 40, False, keys))
    return scene


def same_bake(a: anim.SkeletalBake, b: anim.SkeletalBake) -> bool:
    return (np.array_equal(a.times, b.times) and np.array_equal(a.rotations, b.rotations)
            and np.array_equal(a.translations, b.translations))


def test_a_shared_rest_rig_changes_no_bake() -> None:
    scene = chain_rig()
    rest = anim.RestRig(scene)
    added = 0
    for clip in scene.skeletal_clips:
        alone = anim.bake_skeletal(scene, clip)
        shared = anim.bake_skeletal(scene, clip, rest=rest)
        assert same_bake(shared, alone)
        added += alone.times.size - clip.frame_count - 1
    assert added > 0  # the clips were measured, the shared boxes used


def test_a_rest_rig_never_serves_another_or_changed_scene() -> None:
    scene = chain_rig(clips=1)
    clip = scene.skeletal_clips[0]
    rest = anim.RestRig(scene)
    assert rest.serves(scene)
    # The same clip on vertices three times as far out needs other samples.
    far = dataclasses.replace(scene, positions=scene.positions * 3.0)
    assert not rest.serves(far)
    far_alone = anim.bake_skeletal(far, clip)
    assert not same_bake(far_alone, anim.bake_skeletal(scene, clip))
    assert same_bake(anim.bake_skeletal(far, clip, rest=rest), far_alone)
    # Changes made to the scene after the rig was made are seen too.
    moved = chain_rig(clips=1)
    moved_rest = anim.RestRig(moved)
    moved.positions = moved.positions * 3.0
    assert not moved_rest.serves(moved)
    assert same_bake(anim.bake_skeletal(moved, clip, rest=moved_rest), far_alone)
    turned = chain_rig(clips=1)
    turned_rest = anim.RestRig(turned)
    turned.joints[2] = dataclasses.replace(turned.joints[2], rotation=np.array([1.0, 0.0, 0.0]))
    assert not turned_rest.serves(turned)
    turned.joints[2].parent = 0
    assert not anim.RestRig(turned).serves(chain_rig(clips=1))
    reparented = chain_rig(clips=1)
    reparented_rest = anim.RestRig(reparented)
    reparented.joints[3].parent = 0
    assert not reparented_rest.serves(reparented)
    influenced = chain_rig(clips=1)
    influenced_rest = anim.RestRig(influenced)
    influenced.vertex_influences = dataclasses.replace(
        influenced.vertex_influences, joints=influenced.vertex_influences.joints[::-1].copy())
    assert not influenced_rest.serves(influenced)


def test_bakes_without_a_rest_rig_see_a_scene_edited_in_place() -> None:
    scene = chain_rig(clips=1)
    clip = scene.skeletal_clips[0]
    near = anim.bake_skeletal(scene, clip)
    assert same_bake(anim.bake_skeletal(scene, clip), near)  # reused: the same bake
    far_alone = anim.bake_skeletal(dataclasses.replace(scene, positions=scene.positions * 3.0),
                                   clip)
    assert not same_bake(far_alone, near)
    scene.positions *= 3.0  # the same array, new values
    assert same_bake(anim.bake_skeletal(scene, clip), far_alone)
    scene.joints[2].rotation[0] = 1.0  # a joint's rotation edited in place
    turned = chain_rig(clips=1)
    turned.positions = turned.positions * 3.0
    turned.joints[2].rotation = scene.joints[2].rotation.copy()
    assert same_bake(anim.bake_skeletal(scene, clip), anim.bake_skeletal(turned, clip))
