"""USD writer: stage structure, validation, and UsdSkel posing our files like we do."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdShade, UsdSkel, UsdValidation

import mm3d2x
from mm3d2x import anim
from mm3d2x.options import Options
from mm3d2x.report import Report
from mm3d2x.scene import (
    FrameClip,
    Group,
    Influences,
    InfluenceKind,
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
from mm3d2x.usd import write_scene


# -- synthetic scenes (shared with the other USD tests) --------------------------------

def _grid(nx: int, ny: int) -> tuple[np.ndarray, np.ndarray]:
    xs, ys = np.meshgrid(np.arange(nx, dtype=np.float64), np.arange(ny, dtype=np.float64))
    pos = np.stack([xs.ravel() - (nx - 1) / 2, ys.ravel(), np.zeros(nx * ny)], axis=1)
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    tris = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return pos, tris.astype(np.int64)


def write_png(path: Path, alpha: bool) -> Path:
    from PIL import Image

    img = Image.new("RGBA" if alpha else "RGB", (4, 4), (200, 100, 50, 128) if alpha else (200, 100, 50))
    img.save(path)
    return path


def rigged_scene(texture_dir: Path | None = None) -> Scene:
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
    point_infl.joints[1, :2], point_infl.weights[1, :2] = [1, 2], [0.5, 0.5]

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
