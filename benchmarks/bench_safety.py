"""Safety figures: what reading USD in a child process costs, and that hostile inputs
are refused in bounded time and memory (each in a fresh child, so its peak memory is
its own). Goals beside each figure."""

from __future__ import annotations

import resource
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from timing import best_time  # noqa: E402

import mm3d2x  # noqa: E402
from mm3d2x.isolation import ChildRunner  # noqa: E402

SAMPLES = ROOT.parent / "shared" / "samples"


def _hostile_case(kind: str) -> tuple[str, float, int]:
    """Build one hostile input, read it in-process; outcome, seconds, peak RSS (KiB)."""
    import hostile

    from mm3d2x.limits import LimitError

    with tempfile.TemporaryDirectory() as work:
        path = Path(work) / "h"
        if kind == "frames×joints 2000×30000 (.mm3d, 330 KB)":
            path = path.with_suffix(".mm3d")
            path.write_bytes(hostile.frames_times_joints_mm3d(2000, 30000))
        elif kind == "16,000 chained joints (.mm3d)":
            path = path.with_suffix(".mm3d")
            path.write_bytes(hostile.deep_chain_mm3d(16000))
        elif kind == "key time 1e9 s (.glb)":
            path = path.with_suffix(".glb")
            path.write_bytes(hostile.glb(hostile.with_animation(hostile.minimal_gltf(), 1e9)))
        elif kind == "accessor of 1e12 elements without data (.glb)":
            tree = hostile.minimal_gltf()
            tree["accessors"][0] = {"componentType": 5126, "count": 10**12, "type": "VEC3"}
            path = path.with_suffix(".glb")
            path.write_bytes(hostile.glb(tree))
        elif kind == "20,000-triangle fan (valence 20,000, .mm3d)":
            path = path.with_suffix(".mm3d")
            from mm3d2x.limits import Limits

            mm3d2x.write(hostile.fan_scene(20000), path, limits=Limits(max_elements=10**10))
        started = time.perf_counter()
        try:
            mm3d2x.convert(path, Path(work) / "out.glb")
            outcome = "converted"
        except LimitError as exc:
            outcome = "refused: " + exc.reason.split(" (")[-1].rstrip(")")
        except mm3d2x.MM3DError as exc:
            outcome = f"error: {type(exc).__name__}"
        seconds = time.perf_counter() - started
    return outcome, seconds, _peak_kib()


def _peak_kib() -> int:
    """This process's peak resident memory (KiB), from ``VmHWM``: unlike ``ru_maxrss``,
    it starts afresh at exec instead of carrying the parent's peak over."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


CASES = ["frames×joints 2000×30000 (.mm3d, 330 KB)", "16,000 chained joints (.mm3d)",
         "key time 1e9 s (.glb)", "accessor of 1e12 elements without data (.glb)",
         "20,000-triangle fan (valence 20,000, .mm3d)"]


def main() -> None:
    import os

    print("== safety: the USD reader's child process, hostile inputs")
    # The cases run in children, which import this module and the test builders.
    os.environ["PYTHONPATH"] = os.pathsep.join(
        [str(HERE), str(ROOT / "tests")] + [p for p in [os.environ.get("PYTHONPATH")] if p])
    bird = SAMPLES / "ms3d_bird" / "Bird.mm3d"
    with tempfile.TemporaryDirectory() as work:
        usdc = Path(work) / "bird.usdc"
        mm3d2x.convert(bird, usdc)
        here = best_time(lambda: mm3d2x.read(usdc, isolate=False), 5)
        mm3d2x.read(usdc)  # start the shared child
        child = best_time(lambda: mm3d2x.read(usdc), 5)
        started = time.perf_counter()
        with ChildRunner() as runner:
            runner.start()
        start_cost = time.perf_counter() - started
    print(f"   Bird.usdc read in-process {here * 1e3:7.1f} ms, in the warm child "
          f"{child * 1e3:7.1f} ms (+{(child - here) * 1e3:.1f} ms; goal < +50 ms)")
    print(f"   starting a child (imports the package once per process) {start_cost:.2f} s "
          "(goal < 2 s)")
    with ChildRunner(memory_limit=4 << 30) as runner:
        for kind in CASES:
            outcome, seconds, peak = runner.call(_hostile_case, kind)
            runner.close()  # a fresh child per case: its peak memory is its own
            print(f"   {kind:48} {outcome:28} {seconds:6.2f} s  peak {peak / 1024:6.0f} MiB "
                  "(goal < 2 s, < 500 MiB)")


if __name__ == "__main__":
    # Run as the module the children import, so they can find ``_hostile_case``.
    import bench_safety

    bench_safety.main()
