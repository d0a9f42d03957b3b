"""Runs every benchmark script in this folder and prints their figures (`make bench`).

Each script runs in a process of its own: what one loads or leaves behind (OpenUSD's
libraries, which keep the batch's workers from being forked; caches; a large heap the
collector walks) must not change another's figures.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent

SCRIPTS = ["bench_mm3d", "bench_anim", "bench_gltf", "bench_usd", "bench_web", "bench_batch",
           "bench_safety",
           "bench_goals"]


def main() -> int:
    failed = 0
    for name in SCRIPTS:
        script = HERE / f"{name}.py"
        if not script.is_file():
            print(f"== {name}: missing", flush=True)
            failed += 1
            continue
        t0 = time.perf_counter()
        code = subprocess.run([sys.executable, str(script)], cwd=HERE.parent).returncode
        if code != 0:  # report and go on with the other benchmarks
            print(f"== {name} failed (exit code {code})")
            failed += 1
        print(f"   ({name} took {time.perf_counter() - t0:.1f} s)\n", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
