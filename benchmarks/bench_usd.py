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

from synthetic import large_scene

from mm3d2x.scene import Scene

JOINTS = 50
SKELETAL_CLIPS = 9
SKELETAL_FRAMES = 60
FRAME_CLIP_FRAMES = 8


def build_scene() -> Scene:
    """The shared large synthetic model (benchmarks/synthetic.py)."""
    return large_scene(triangles=200_000, joints=JOINTS, skeletal_clips=SKELETAL_CLIPS,
                       frames=SKELETAL_FRAMES, frame_clips=1, frame_clip_frames=FRAME_CLIP_FRAMES)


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
