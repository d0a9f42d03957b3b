"""Large synthetic models for the benchmarks (built directly as scenes)."""

from __future__ import annotations

import numpy as np

from mm3d2x.scene import (
    FrameClip,
    Group,
    Influences,
    Joint,
    JointKeys,
    KeyTrack,
    Material,
    MaterialShading,
    Scene,
    SkeletalClip,
    SourceInfo,
)


def large_scene(
    triangles: int = 200_000,
    joints: int = 50,
    skeletal_clips: int = 10,
    frames: int = 60,
    frame_clips: int = 0,
    frame_clip_frames: int = 8,
    seed: int = 1,
    key_every: int = 5,
    turn: float = 0.2,
) -> Scene:
    """A grid mesh of about ``triangles`` triangles bent by a chain of ``joints`` joints,
    every vertex with two influences, ``skeletal_clips`` clips of ``frames`` frames
    keying every joint every ``key_every`` frames (rotations drawn with spread ``turn``
    radians per axis), and ``frame_clips`` vertex clips of
    ``frame_clip_frames`` frames."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(triangles / 2))) + 1
    xs, zs = np.meshgrid(np.linspace(0, 10, side), np.linspace(0, 10, side), indexing="ij")
    positions = np.stack([xs.ravel(), np.zeros(side * side), zs.ravel()], axis=1)
    idx = np.arange(side * side).reshape(side, side)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    # Both triangles of a cell side by side, so the two groups are the two halves of the
    # grid and share only the seam's vertices (MS3D copies a vertex per group).
    tris = np.stack([np.stack([a, b, c], 1), np.stack([a, c, d], 1)], 1).reshape(-1, 3)[:triangles]
    uvs = positions[tris][:, :, [0, 2]] / 10.0
    half = len(tris) // 2
    groups = [
        Group("left", np.arange(half, dtype=np.int64), material=0, smoothness=255),
        Group("right", np.arange(half, len(tris), dtype=np.int64), material=1, smoothness=128),
    ]
    materials = [
        Material("matte", shading=MaterialShading.BLANK),
        Material("shiny", shading=MaterialShading.BLANK, shininess=50.0),
    ]
    skeleton = [Joint("root", -1, np.zeros(3), np.zeros(3))]
    for j in range(1, joints):
        skeleton.append(Joint(f"bone{j}", j - 1, np.zeros(3), np.array([10.0 / joints, 0, 0])))
    # each vertex follows the two joints nearest along x
    along = positions[:, 0] / 10.0 * (joints - 1)
    j0 = np.clip(np.floor(along).astype(np.int64), 0, joints - 1)
    j1 = np.clip(j0 + 1, 0, joints - 1)
    frac = along - j0
    inf = Influences.empty(len(positions))
    inf.joints[:, 0], inf.joints[:, 1] = j0, np.where(j1 == j0, -1, j1)
    inf.weights[:, 0] = np.round(1 - frac, 2)
    inf.weights[:, 1] = np.where(j1 == j0, 0.0, np.round(frac, 2))
    clips = []
    key_frames = np.arange(0, frames, key_every, dtype=np.int64)
    for ci in range(skeletal_clips):
        keys = {}
        for j in range(joints):
            rot = rng.normal(scale=turn, size=(len(key_frames), 3))
            trans = rng.normal(scale=0.05, size=(len(key_frames), 3))
            keys[j] = JointKeys(KeyTrack(key_frames.copy(), rot), KeyTrack(key_frames.copy(), trans))
        clips.append(SkeletalClip(f"clip{ci}", 30.0, frames, bool(ci % 2), keys))
    fclips = []
    for fi in range(frame_clips):
        n = frame_clip_frames
        pos = np.repeat(positions[None].astype(np.float32), n, axis=0)
        pos[:, :, 1] += np.sin(np.arange(n) / 5.0 + fi)[:, None].astype(np.float32)
        fclips.append(FrameClip(f"wave{fi}", 10.0, n, False, pos,
                                np.zeros((n, 0, 3)), np.zeros((n, 0, 3))))
    scene = Scene(
        name="synthetic",
        positions=positions,
        triangles=tris.astype(np.int64),
        uvs=uvs,
        groups=groups,
        materials=materials,
        joints=skeleton,
        vertex_influences=inf,
        skeletal_clips=clips,
        frame_clips=fclips,
        metadata=[("generator", "benchmarks/synthetic.py")],
        source=SourceInfo(format="mm3d", version="1.7"),
    )
    scene.editor.vertex_flags = np.zeros(len(positions), np.int64)
    scene.editor.triangle_flags = np.zeros(len(tris), np.int64)
    scene.editor.group_flags = np.zeros(len(groups), np.int64)
    scene.editor.joint_flags = np.zeros(joints, np.int64)
    scene.editor.material_texture_indices = np.zeros(len(materials), np.int64)
    scene.editor.triangle_projections = np.full(len(tris), -1, np.int64)
    return scene
