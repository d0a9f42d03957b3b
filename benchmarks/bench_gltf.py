"""glTF writer cost: mm3d → glb wall time and peak memory for a large synthetic model
(≥ 200k triangles, 50 joints, 10 clips: 9 skeletal + 1 frame clip) and for every sample.

Each conversion runs in a fresh process so its peak resident memory is its own; the
Python-level peak (tracemalloc, includes numpy buffers) is printed too.
"""

from __future__ import annotations

import multiprocessing as mp
import resource
import sys
import tempfile
import time
import tracemalloc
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
    Scene,
    SkeletalClip,
    SourceInfo,
)

GRID = 320  # 320 × 320 quads → 204,800 triangles, 103,041 vertices
JOINTS = 50
SKELETAL_CLIPS = 9
FRAME_CLIP_FRAMES = 4


def large_model(seed: int = 3) -> Scene:
    """A rippled sheet skinned to a 50-joint tree, with 9 skeletal clips (keys every 5
    frames on every joint) and one frame clip."""
    rng = np.random.default_rng(seed)
    n = GRID + 1
    u, v = np.meshgrid(np.linspace(0, 10, n), np.linspace(0, 10, n), indexing="ij")
    pos = np.stack([u.ravel(), 0.3 * np.sin(u.ravel()) * np.cos(v.ravel()), v.ravel()], axis=1)
    q = np.arange(GRID * GRID)
    i, j = q // GRID, q % GRID
    a, b, c, d = i * n + j, (i + 1) * n + j, (i + 1) * n + j + 1, i * n + j + 1
    tris = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    scene = Scene(name="bench sheet", positions=pos.astype(np.float32).astype(np.float64),
                  triangles=tris.astype(np.int64),
                  uvs=rng.random((tris.shape[0], 3, 2)).astype(np.float32).astype(np.float64),
                  source=SourceInfo(format="mm3d", version="1.7"))
    half = tris.shape[0] // 2
    scene.materials = [Material("a"), Material("b", diffuse=np.array([0.2, 0.5, 0.9, 1.0]))]
    scene.groups = [Group("left", np.arange(half), material=0),
                    Group("right", np.arange(half, tris.shape[0]), material=1, smoothness=128)]
    for k in range(JOINTS):
        parent = -1 if k == 0 else int(rng.integers(max(0, k - 5), k))
        scene.joints.append(Joint(f"joint {k}", parent, rng.uniform(-0.2, 0.2, 3),
                                  rng.uniform(-0.5, 0.5, 3)))
    infl = Influences.empty(scene.vertex_count)
    # Four distinct joints per vertex.
    infl.joints[:] = (rng.integers(0, JOINTS, (scene.vertex_count, 1)) + [0, 7, 19, 31]) % JOINTS
    infl.weights[:] = np.round(rng.uniform(0.05, 1.0, (scene.vertex_count, 4)), 2)
    scene.vertex_influences = infl
    for c in range(SKELETAL_CLIPS):
        frames = np.arange(0, 60, 5, dtype=np.int64)
        keys = {k: JointKeys(KeyTrack(frames, rng.uniform(-0.5, 0.5, (frames.size, 3))),
                             KeyTrack(frames, rng.uniform(-0.1, 0.1, (frames.size, 3))))
                for k in range(JOINTS)}
        scene.skeletal_clips.append(SkeletalClip(f"clip {c}", fps=30, frame_count=60,
                                                 loop=bool(c % 2), keys=keys))
    wobble = np.stack([pos + [0, 0.05 * f, 0] for f in range(FRAME_CLIP_FRAMES)])
    scene.frame_clips.append(FrameClip("wobble", fps=10, frame_count=FRAME_CLIP_FRAMES,
                                       positions=wobble.astype(np.float32),
                                       point_rotations=np.zeros((FRAME_CLIP_FRAMES, 0, 3)),
                                       point_positions=np.zeros((FRAME_CLIP_FRAMES, 0, 3))))
    return scene


def _peak_rss_kib() -> int:
    # VmHWM belongs to this process image (ru_maxrss would include the parent's).
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def _convert(src: str, dst: str, queue: mp.Queue) -> None:  # type: ignore[type-arg]
    import mm3d2x

    t0 = time.perf_counter()
    mm3d2x.convert(src, dst)  # cold: includes the backends' lazy imports
    cold = time.perf_counter() - t0
    rss_kb = _peak_rss_kib()
    t0 = time.perf_counter()
    mm3d2x.convert(src, dst)
    warm = time.perf_counter() - t0
    tracemalloc.start()
    mm3d2x.convert(src, dst)
    _cur, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    queue.put((cold, warm, peak, rss_kb, Path(dst).stat().st_size))


def measure(src: Path, dst: Path) -> tuple[float, float, int, int, int]:
    """(cold s, warm s, tracemalloc peak bytes, peak RSS KiB of the first conversion,
    output bytes), measured in a fresh process."""
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_convert, args=(str(src), str(dst), queue))
    proc.start()
    result = queue.get(timeout=900)
    proc.join()
    return result


def main() -> None:
    import mm3d2x

    print("== glTF writer (mm3d → glb, one fresh process per conversion)")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        scene = large_model()
        src = folder / "large.mm3d"
        mm3d2x.write(scene, src)
        print(f"large model: {scene.triangle_count:,} triangles, {scene.vertex_count:,} "
              f"vertices, {len(scene.joints)} joints, {len(scene.skeletal_clips)} skeletal "
              f"+ {len(scene.frame_clips)} frame clip(s)")
        cold, warm, peak, rss, size = measure(src, folder / "large.glb")
        print(f"  large.mm3d → glb: {warm:.2f} s warm ({cold:.2f} s cold), python peak "
              f"{peak / 2**20:.0f} MiB, peak RSS {rss / 1024:.0f} MiB, "
              f"output {size / 2**20:.1f} MiB")
        sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
        from conftest import SAMPLE_FILES, SHARED_SAMPLES

        for name, file in sorted(SAMPLE_FILES.items()):
            path = SHARED_SAMPLES / name / file
            if not path.is_file():
                print(f"  {name}: sample missing")
                continue
            cold, warm, peak, rss, size = measure(path, folder / f"{name}.glb")
            print(f"  {name}: {warm * 1e3:.0f} ms warm ({cold * 1e3:.0f} ms cold), python "
                  f"peak {peak / 2**20:.1f} MiB, peak RSS {rss / 1024:.0f} MiB, "
                  f"output {size / 1024:.0f} KiB")


if __name__ == "__main__":
    main()
