"""Runs every benchmark script in this folder and prints their figures (`make bench`)."""

from __future__ import annotations

import importlib
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

SCRIPTS = ["bench_mm3d", "bench_anim", "bench_gltf", "bench_usd", "bench_web", "bench_batch",
           "bench_safety",
           "bench_goals"]


def main() -> int:
    failed = 0
    for name in SCRIPTS:
        if not (HERE / f"{name}.py").is_file():
            print(f"== {name}: missing")
            failed += 1
            continue
        t0 = time.perf_counter()
        try:
            importlib.import_module(name).main()
        except Exception as exc:  # report and go on with the other benchmarks
            print(f"== {name} failed: {type(exc).__name__}: {exc}")
            failed += 1
        print(f"   ({name} took {time.perf_counter() - t0:.1f} s)\n")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
