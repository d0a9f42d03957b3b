"""Real consumers move our glTF output as the program moves the model.

Every sample with clips is converted to .glb, then posed by two independent glTF
implementations — Blender's bundled importer (armature + shape keys evaluated through
the depsgraph) and three.js (GLTFLoader + AnimationMixer + its CPU skinning) — at every
frame time f/fps of every clip, and at mid-frame times of skeletal clips. Their world
vertex positions are compared with :func:`mm3d2x.anim.vertex_positions`, the program's
pose. Each consumer runs once per sample with all (clip, time) pairs.

Consumers re-index vertices (glTF primitives are split per material and de-indexed;
Blender welds loops into vertices), so each consumer vertex is matched to the model
vertex at the same rest position — once, from the rest pose, never per frame. Model
vertices that share a rest position are told apart by their motion: of the candidates,
the one whose motion the consumer vertex follows through every pose is taken, and every
model vertex must be followed by some consumer vertex.
"""

from __future__ import annotations

import json
import os
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from conftest import BLENDER_NUMPY, ROOT, blender_program, read_glb, shared_sample, three_pose

import mm3d2x
from mm3d2x import anim
from mm3d2x.scene import FrameClip, Scene

pytestmark = pytest.mark.external

TOOLS = ROOT / "tests" / "tools"

#: Samples that have clips.
CLIP_SAMPLES = ["cal3d_cally", "md2_faerie", "md3_teleporter", "mm3d_model_equal_test",
                "ms3d_bird"]

#: At frame times both the program and the file hold the same per-frame pose; only
#: float32 storage (positions, keys, inverse bind matrices) and the consumer's float32
#: maths separate them. Relative to the rest bounding-box diagonal.
FRAME_TOLERANCE = 1e-5
#: Between frames the file's LINEAR samplers interpolate its samples (three.js: slerp;
#: Blender: per-component lerp of the quaternion, normalised), while the program NLERPs
#: its own keys, which can lie several frames apart. The bake adds samples inside a
#: frame where that would stray more than this (× diagonal); the test holds it to it.
MID_FRAME_TOLERANCE = 1e-3


@dataclass
class Pose:
    """One requested pose: glTF animation index, clip, time, whether it is a mid-frame."""

    animation: int
    clip_id: str
    time: float
    mid_frame: bool


@dataclass
class Plan:
    """A converted sample with every pose to check and the program's vertices there."""

    folder: str
    scene: Scene
    glb: Path
    poses: list[Pose]
    expected: np.ndarray  # (P, V, 3)
    used: np.ndarray  # indices of the vertices some triangle uses
    diagonal: float
    limits: np.ndarray  # (P,) largest distance allowed at each pose
    #: (P,) index of the pose one frame earlier, for frame-clip poses (else −1).
    previous: np.ndarray
    #: (P,) frame-clip poses whose STEP key is stored (float32) after the pose's time.
    late_key: np.ndarray


def _accessor_floats(doc: dict, binary: bytes, index: int) -> np.ndarray:
    """A plain (non-sparse) float32 SCALAR accessor of the GLB's binary chunk."""
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    return np.frombuffer(binary, dtype="<f4", count=acc["count"], offset=start)


def _plan(folder: str, tmp: Path) -> Plan:
    src = shared_sample(folder)
    scene, _report = mm3d2x.read(src)
    glb = tmp / f"{folder}.glb"
    mm3d2x.convert(src, glb)
    doc, binary = read_glb(glb)
    animations = doc.get("animations", [])
    index_of = {a.get("extras", {}).get("clip_id"): i for i, a in enumerate(animations)}
    clips = dict(scene.clips())
    assert clips, f"{folder} has no clips"
    assert set(index_of) == set(clips), f"{folder}: animations {sorted(map(str, index_of))}"
    poses: list[Pose] = []
    previous: list[int] = []
    late_key: list[bool] = []
    for clip_id, clip in clips.items():
        fps = anim.clip_fps(clip)
        count = int(clip.frame_count)
        first = len(poses)
        a = index_of[clip_id]
        poses += [Pose(a, clip_id, f / fps, False) for f in range(count)]
        if isinstance(clip, FrameClip):
            previous += [first + f - 1 if f else -1 for f in range(count)]
            late_key += _late_step_keys(doc, binary, animations[a], fps, count)
        else:
            previous += [-1] * count
            late_key += [False] * count
            poses += [Pose(a, clip_id, (f + 0.5) / fps, True) for f in range(count - 1)]
            previous += [-1] * (count - 1)
            late_key += [False] * (count - 1)
    expected = np.stack([anim.vertex_positions(scene, p.clip_id, p.time) for p in poses])
    used = np.unique(np.asarray(scene.triangles, dtype=np.int64))
    diagonal = anim.rest_bbox_diagonal(scene)
    limits = np.full(len(poses), FRAME_TOLERANCE * diagonal)
    mid = np.array([p.mid_frame for p in poses])
    limits[mid] = MID_FRAME_TOLERANCE * diagonal
    return Plan(folder, scene, glb, poses, expected, used, diagonal, limits,
                np.array(previous), np.array(late_key))


def _late_step_keys(doc: dict, binary: bytes, animation: dict, fps: float,
                    count: int) -> list[bool]:
    """For each frame f of a frame clip: is its STEP weights key stored after f/fps?"""
    for channel in animation["channels"]:
        if channel["target"]["path"] == "weights":
            sampler = animation["samplers"][channel["sampler"]]
            times = _accessor_floats(doc, binary, sampler["input"]).astype(np.float64)
            exact = np.arange(count) / fps
            key = np.abs(times[None, :] - exact[:, None]).argmin(axis=1)  # frame f's key
            return list(times[key] > exact)
    return [False] * count


@pytest.fixture(scope="module", params=CLIP_SAMPLES)
def plan(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Plan:
    return _plan(request.param, tmp_path_factory.mktemp(request.param))


def _spec(plan: Plan, tmp: Path) -> Path:
    spec = tmp / "spec.json"
    spec.write_text(json.dumps({"poses": [{"animation": p.animation, "time": p.time}
                                          for p in plan.poses]}))
    return spec


# -- consumers ----------------------------------------------------------------------

def _blender_pose(plan: Plan, tmp: Path) -> tuple[np.ndarray, np.ndarray]:
    """(rest (n, 3), poses (P, n, 3)) from Blender, converted back to glTF axes."""
    exe = blender_program()
    out = tmp / "blender.npz"
    env = dict(os.environ, PYTHONPATH=str(BLENDER_NUMPY))
    proc = subprocess.run(
        [exe, "-b", "--factory-startup", "--python-exit-code", "1",
         "--python", str(TOOLS / "blender_pose.py"), "--", str(plan.glb), str(out),
         str(_spec(plan, tmp))],
        capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0 and out.is_file(), proc.stdout[-2000:] + proc.stderr[-2000:]
    with np.load(out) as data:
        rest, poses = data["rest"], data["poses"]
    return _blender_to_gltf(rest), _blender_to_gltf(poses)


def _blender_to_gltf(points: np.ndarray) -> np.ndarray:
    """Blender is Z up: its importer maps glTF (x, y, z) to (x, −z, y). The rest-pose
    correspondence (every vertex on a model vertex within 1e-5 of the diagonal) is
    what confirms the mapping."""
    return np.stack([points[..., 0], points[..., 2], -points[..., 1]], axis=-1)


def _three_pose(plan: Plan, tmp: Path) -> tuple[np.ndarray, np.ndarray]:
    """(rest (n, 3), poses (P, n, 3)) from three.js."""
    return three_pose(plan.glb, [(p.animation, p.time) for p in plan.poses], tmp, timeout=120)


# -- correspondence -----------------------------------------------------------------

def _correspondence(plan: Plan, rest: np.ndarray, poses: np.ndarray,
                    expected: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Model vertex of each consumer vertex, and the model vertices some consumer vertex
    follows within the plan's limits through every pose.

    Candidates are the used model vertices within the frame tolerance of the consumer
    vertex at rest; among several, the one it follows best (relative to the limits)."""
    model_rest = np.asarray(plan.scene.positions, dtype=np.float64)[plan.used]
    pairs, nearest = [], []
    for start in range(0, rest.shape[0], 512):  # blocks keep the distance table small
        gap = np.linalg.norm(rest[start:start + 512, None] - model_rest[None], axis=-1)
        i, j = np.nonzero(gap <= FRAME_TOLERANCE * plan.diagonal)
        pairs.append(np.stack([i + start, j]))
        nearest.append(gap.min(axis=1))
    cons, cand = np.concatenate(pairs, axis=1)
    unmatched = np.setdiff1d(np.arange(rest.shape[0]), cons)
    assert unmatched.size == 0, (
        f"{unmatched.size} consumer vertices lie on no model vertex at rest, e.g. "
        f"{rest[unmatched[:3]]}; nearest gaps {np.concatenate(nearest)[unmatched[:3]]}")
    # Worst distance over all poses, relative to each pose's limit, of every pair.
    distance = np.linalg.norm(poses[:, cons] - expected[:, plan.used[cand]], axis=-1)
    worst = (distance / plan.limits[:, None]).max(axis=0)
    order = np.lexsort((worst, cons))
    first = order[np.r_[True, cons[order][1:] != cons[order][:-1]]]
    chosen = np.empty(rest.shape[0], dtype=np.int64)
    chosen[cons[first]] = plan.used[cand[first]]
    followed = np.unique(plan.used[cand[worst <= 1.0]])
    return chosen, followed


def _check(plan: Plan, consumer: str, rest: np.ndarray, poses: np.ndarray,
           expected: np.ndarray | None = None) -> None:
    """Every pose within its limit, every model vertex followed; measured maxima kept."""
    expected = plan.expected if expected is None else expected
    assert poses.shape == (len(plan.poses), rest.shape[0], 3)
    chosen, followed = _correspondence(plan, rest, poses, expected)
    model_rest = np.asarray(plan.scene.positions, dtype=np.float64)
    rest_error = float(np.linalg.norm(rest - model_rest[chosen], axis=-1).max())
    per_pose = np.linalg.norm(poses - expected[:, chosen], axis=-1).max(axis=1)
    mid = np.array([p.mid_frame for p in plan.poses])
    d = plan.diagonal
    frame_max = float(per_pose[~mid].max()) / d
    mid_max = float(per_pose[mid].max()) / d if mid.any() else 0.0
    mid_ratio = float((per_pose[mid] / plan.limits[mid]).max()) if mid.any() else 0.0
    print(f"\n{plan.folder} {consumer}: {len(plan.poses)} poses, {rest.shape[0]} vertices; "
          f"max error / diagonal: rest {rest_error / d:.2e}, frames {frame_max:.2e}, "
          f"mid-frames {mid_max:.2e} ({mid_ratio:.2f} of their limit)")
    bad = np.nonzero(per_pose > plan.limits)[0]
    assert bad.size == 0, _describe(plan, consumer, bad, per_pose)
    # Every model vertex moves somewhere in the consumer: a consumer vertex at its rest
    # place that moves like a coincident neighbour instead would not count.
    missing = np.setdiff1d(plan.used, followed)
    assert missing.size == 0, (
        f"{consumer}: {missing.size} model vertices of {plan.folder} are followed by no "
        f"consumer vertex, e.g. {missing[:10]}")


def _describe(plan: Plan, consumer: str, bad: np.ndarray, per_pose: np.ndarray) -> str:
    lines = [f"{consumer} differs from the program at {bad.size} poses of "
             f"{plan.folder} (diagonal {plan.diagonal:.4g}):"]
    for k in bad[:8]:
        p = plan.poses[k]
        kind = "mid-frame" if p.mid_frame else "frame"
        lines.append(f"  {p.clip_id} ({kind}) t={p.time:.6g}: {per_pose[k]:.4g}")
    return "\n".join(lines)


def test_blender_moves_as_the_program(plan: Plan, tmp_path: Path) -> None:
    rest, poses = _blender_pose(plan, tmp_path)
    _check(plan, "blender", rest, poses)


def test_three_moves_as_the_program(plan: Plan, tmp_path: Path) -> None:
    rest, poses = _three_pose(plan, tmp_path)
    # A STEP key stored a hair after f/fps (float32 rounded up) would not be reached at
    # t = f/fps: three.js compares exactly and would still show frame f − 1 there.
    late = [f"{p.clip_id}@{p.time:.6g}" for p, x in zip(plan.poses, plan.late_key, strict=True) if x]
    assert not late, f"stepped keys stored after their frame time: {late[:6]}"
    _check(plan, "three.js", rest, poses)
