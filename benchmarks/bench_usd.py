"""USD writer cost on a large synthetic model: mm3d scene → usdc / usda / usdz wall time
and peak memory (≥ 200k triangles, 50 joints, 10 clips: 9 skeletal, 1 frame clip), and
the time to read each file back into a scene.

Each format is written in a fresh process so its peak resident memory is its own.
"""

from __future__ import annotations

import multiprocessing as mp
import resource
import sys
import tempfile
import time
from pathlib import Path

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

GRID = 318  # 318 × 318 vertices → 2 · 317² = 200,978 triangles
JOINTS = 50
SKELETAL_CLIPS = 9
SKELETAL_FRAMES = 60
FRAME_CLIP_FRAMES = 8


def build_scene(seed: int = 3) -> Scene:
    """A grid bent by a chain of joints (two influences per vertex), 9 keyed clips and
    one frame clip, two materials."""
    rng = np.random.default_rng(seed)
    xs, ys = np.meshgrid(np.linspace(-5, 5, GRID), np.linspace(0, 20, GRID))
    positions = np.stack([xs.ravel(), ys.ravel(), 0.1 * np.sin(xs.ravel())], axis=1)
    idx = np.arange(GRID * GRID).reshape(GRID, GRID)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    triangles = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)]).astype(np.int64)
    t = len(triangles)
    joints = [Joint(f"bone {j}", j - 1, np.zeros(3), np.array([0.0, 0.0 if j == 0 else 20 / JOINTS, 0.0]))
              for j in range(JOINTS)]
    influences = Influences.empty(len(positions))
    along = positions[:, 1] / 20 * (JOINTS - 1)
    low = np.floor(along).astype(np.int64)
    influences.joints[:, 0] = low
    influences.joints[:, 1] = np.minimum(low + 1, JOINTS - 1)
    influences.weights[:, 0] = 1 - (along - low)
    influences.weights[:, 1] = along - low
    clips = []
    for k in range(SKELETAL_CLIPS):
        frames = np.arange(0, SKELETAL_FRAMES, 10)
        keys = {j: JointKeys(rotation=KeyTrack(frames, rng.uniform(-0.2, 0.2, (len(frames), 3))))
                for j in range(JOINTS)}
        clips.append(SkeletalClip(f"clip {k}", fps=30.0, frame_count=SKELETAL_FRAMES,
                                  loop=bool(k % 2), keys=keys))
    wave = np.stack([positions + [0.0, 0.0, 0.2 * f] for f in range(FRAME_CLIP_FRAMES)]).astype(np.float32)
    frame_clip = FrameClip("wave", fps=10.0, frame_count=FRAME_CLIP_FRAMES, positions=wave,
                           point_rotations=np.zeros((FRAME_CLIP_FRAMES, 0, 3)),
                           point_positions=np.zeros((FRAME_CLIP_FRAMES, 0, 3)))
    return Scene(
        name="bench", positions=positions, triangles=triangles,
        uvs=rng.random((t, 3, 2)), joints=joints, vertex_influences=influences,
        materials=[Material("a", shading=MaterialShading.COLOR), Material("b")],
        groups=[Group("left", np.arange(0, t // 2), material=0),
                Group("right", np.arange(t // 2, t), material=1)],
        skeletal_clips=clips, frame_clips=[frame_clip],
        source=SourceInfo(format="mm3d", version="1.7"),
    )


def _write_one(suffix: str, queue: mp.Queue) -> None:  # type: ignore[type-arg]
    from mm3d2x.options import Options
    from mm3d2x.report import Report
    from mm3d2x.usd import read_scene, write_scene

    scene = build_scene()
    base_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with tempfile.TemporaryDirectory() as work:
        path = Path(work) / ("bench" + suffix)
        t0 = time.perf_counter()
        write_scene(scene, path, options=Options(), report=Report())
        elapsed = time.perf_counter() - t0
        size = path.stat().st_size
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        t0 = time.perf_counter()
        read_scene(path, options=Options(), report=Report())
        read_time = time.perf_counter() - t0
    queue.put((elapsed, base_rss, rss, size, read_time))


def main() -> None:
    scene = build_scene()
    print("== USD writer")
    print(f"model: {scene.vertex_count:,} vertices, {scene.triangle_count:,} triangles, "
          f"{len(scene.joints)} joints, {len(scene.skeletal_clips)} skeletal clips × "
          f"{SKELETAL_FRAMES} frames, 1 frame clip × {FRAME_CLIP_FRAMES} frames")
    del scene
    ctx = mp.get_context("spawn")
    for suffix in (".usdc", ".usda", ".usdz"):
        queue: mp.Queue = ctx.Queue()  # type: ignore[type-arg]
        proc = ctx.Process(target=_write_one, args=(suffix, queue))
        proc.start()
        elapsed, base_rss, rss, size, read_time = queue.get()
        proc.join()
        print(f"  mm3d scene → {suffix[1:]}: {elapsed:.2f} s, file {size / 2**20:.1f} MiB, "
              f"peak RSS {rss / 1024:.0f} MiB (of which the scene {base_rss / 1024:.0f} MiB); "
              f"read back in {read_time:.2f} s")


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    main()
