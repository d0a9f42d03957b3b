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

from synthetic import large_scene

from mm3d2x.scene import Scene

JOINTS = 50
SKELETAL_CLIPS = 9
FRAME_CLIP_FRAMES = 4


def large_model() -> Scene:
    """The shared large synthetic model (benchmarks/synthetic.py)."""
    return large_scene(triangles=200_000, joints=JOINTS, skeletal_clips=SKELETAL_CLIPS,
                       frames=60, frame_clips=1, frame_clip_frames=FRAME_CLIP_FRAMES)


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
