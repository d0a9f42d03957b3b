"""Batch throughput, in files per second, measured side by side in one run: the shared
samples ×10 (nested folders) → .glb with

- a loop calling ``mm3d2x.convert`` in this process (the library's own pace),
- ``mm3d2x batch -j 1`` and ``-j 2`` (``convert_many``: worker processes, manifest,
  hashing; child start-up included), interleaved with the library loop over
  ``ROUNDS`` rounds, the best of each kept,
- a Dask ``LocalCluster`` of 2 single-threaded workers on loopback (cluster start
  excluded, printed apart),
- a shell loop of ``mm3d2x IN OUT`` processes and a shell loop of ``assimp export`` on
  MS3D copies of the samples (the real program writes them): both on the samples ×2,
  since each file costs a whole process.

Beside each of the first three: the CPU per file (this process and its workers) and
the cores busy on average, which tell a run starved of CPU (other sessions busy on a
scheduler that shares CPU per session) from one that wastes it.

Goals: ``-j 1`` ≥ 0.8× the library loop; ``-j 2`` ≥ 1.6× ``-j 1``; ``-j 2`` ≥ the Assimp
loop; the ratio to the loop of processes printed beside them.
"""

from __future__ import annotations

import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from assimp import assimp_export_command, ensure_assimp, make_ms3d
from bench_goals import SAMPLE_FILES, SAMPLES, Row, print_table

#: Copies of the samples in the throughput corpus, and in the process-loop corpus.
COPIES = int(os.environ.get("MM3D2X_BENCH_BATCH_COPIES", "10"))
PROCESS_COPIES = int(os.environ.get("MM3D2X_BENCH_BATCH_PROCESS_COPIES", "2"))
EXE = Path(sys.executable).with_name("mm3d2x")
#: Interleaved rounds of the library loop, -j 1 and -j 2 (the best of each is kept;
#: with two, consecutive runs of the same code moved -j 1 between 0.67x and 0.86x).
ROUNDS = int(os.environ.get("MM3D2X_BENCH_BATCH_ROUNDS", "4"))


def corpus(root: Path, copies: int) -> list[Path]:
    """The samples (with the files beside them) copied ``copies`` times, nested."""
    files = []
    for copy in range(copies):
        for folder, name in SAMPLE_FILES.items():
            src = SAMPLES / folder
            if not (src / name).is_file():
                continue
            dest = root / f"set{copy:02d}" / folder
            dest.mkdir(parents=True, exist_ok=True)
            for item in src.iterdir():
                if item.is_file() and not item.name.endswith((".gz", ".md")) \
                        and (item.suffix.lower() != ".mm3d" or item.name == name):
                    shutil.copy2(item, dest / item.name)
            files.append(dest / name)
    return files


def _cpu_seconds() -> float:
    """CPU time of this process and of every finished (waited-for) descendant."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(
        resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


@dataclass
class Pace:
    """Files per second, and the CPU it took: cores busy on average and ms per file
    (this process and its workers), which tell a starved run from a wasteful one."""

    files_per_s: float = 0.0
    cores: float = 0.0
    cpu_ms_per_file: float = 0.0

    def best(self, other: Pace) -> Pace:
        return other if other.files_per_s > self.files_per_s else self

    def cpu_text(self) -> str:
        return f"{self.cpu_ms_per_file:.1f} ms CPU/file, {self.cores:.2f} cores busy"


def _pace(count: int, fn: Callable[[], object]) -> Pace:
    cpu0, t0 = _cpu_seconds(), time.perf_counter()
    fn()
    wall, cpu = time.perf_counter() - t0, _cpu_seconds() - cpu0
    return Pace(count / wall, cpu / wall, 1000 * cpu / count)


def _rate(count: int, fn: Callable[[], object]) -> float:
    return _pace(count, fn).files_per_s


def library_loop(files: list[Path], out: Path) -> Pace:
    import mm3d2x

    def run() -> None:
        for i, src in enumerate(files):
            mm3d2x.convert(src, out / f"{i}.glb")

    out.mkdir(parents=True)
    return _pace(len(files), run)


def batch(root: Path, out: Path, count: int, **kwargs: object) -> Pace:
    from mm3d2x.batch import convert_many

    def run() -> None:
        report = convert_many([root], out, "glb", force=True, **kwargs)  # type: ignore[arg-type]
        assert len(report.converted) == count, [r.reason for r in report.failed]

    return _pace(count, run)


def dask_cluster(root: Path, out: Path, count: int) -> tuple[float | None, str]:
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        return None, "dask extra missing"
    t0 = time.perf_counter()
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0", silence_logs=40) as cluster, \
            Client(cluster) as client:
        client.run(lambda: __import__("mm3d2x.batch.task"))  # warm the workers' imports
        start = time.perf_counter() - t0
        rate = batch(root, out, count, executor=client).files_per_s
        return rate, f"cluster start {start:.1f} s"


def process_loop(cmds: list[list[str]]) -> float:
    def run() -> None:
        for cmd in cmds:
            subprocess.run(cmd, check=True, capture_output=True)

    return _rate(len(cmds), run)


def assimp_loop(work: Path, copies: int) -> tuple[float | None, str]:
    exe, note = ensure_assimp()
    if exe is None:
        return None, note
    ms3d = [m for folder, name in SAMPLE_FILES.items()
            if (SAMPLES / folder / name).is_file()
            and (m := make_ms3d(SAMPLES / folder / name, work / "ms3d")) is not None]
    if not ms3d:
        return None, "the mm3d program could not write MS3D copies"
    out = work / "assimp-out"
    out.mkdir()
    cmds = [assimp_export_command(exe, m, out / f"{i}-{m.stem}.glb")
            for i in range(copies) for m in ms3d]
    return process_loop(cmds), f"{len(ms3d)} of {len(SAMPLE_FILES)} samples as MS3D"


def collect() -> list[Row]:
    rows: list[Row] = []
    work = Path(tempfile.mkdtemp(prefix="mm3d2x-bench-batch-"))
    try:
        paces = {"lib": Pace(), "j1": Pace(), "j2": Pace()}
        load_before = os.getloadavg()[0]
        for round_ in range(ROUNDS):  # interleaved, best of each: load hits all alike
            files = corpus(work / f"lib-{round_}", COPIES)
            n = len(files)
            paces["lib"] = paces["lib"].best(library_loop(files, work / f"loop{round_}"))
            for jobs in (1, 2):
                src = work / f"in-j{jobs}-{round_}"
                corpus(src, COPIES)
                paces[f"j{jobs}"] = paces[f"j{jobs}"].best(
                    batch(src, work / f"j{jobs}-{round_}", n, jobs=jobs))
        load_after = os.getloadavg()[0]
        lib, j1, j2 = (paces[k].files_per_s for k in ("lib", "j1", "j2"))
        corpus(work / "in-dask", COPIES)
        dask, dask_note = dask_cluster(work / "in-dask", work / "dask", n)
        few = corpus(work / "few", PROCESS_COPIES)
        (work / "proc").mkdir()
        procs = process_loop([[str(EXE), str(src), str(work / "proc" / f"{i}.glb"), "-q"]
                              for i, src in enumerate(few)])
        assimp, assimp_note = assimp_loop(work, PROCESS_COPIES)
    finally:
        shutil.rmtree(work, ignore_errors=True)

    def fps(x: float) -> str:
        return f"{x:.2f} files/s ({x / procs:.1f}× the process loop)"

    def with_cpu(key: str) -> str:
        return f"{fps(paces[key].files_per_s)}; {paces[key].cpu_text()}"

    goal = "batch"
    rows.append(Row(goal, f"library loop in one process ({n} files)", with_cpu("lib"),
                    "reference", None))
    rows.append(Row(goal, "mm3d2x batch -j 1", with_cpu("j1"), "≥ 0.8× library loop "
                    f"(is {j1 / lib:.2f}×)", j1 >= 0.8 * lib))
    rows.append(Row(goal, "mm3d2x batch -j 2", with_cpu("j2"), f"≥ 1.6× -j 1 (is {j2 / j1:.2f}×)",
                    j2 >= 1.6 * j1))
    rows.append(Row(goal, "machine", f"load average {load_before:.1f} → {load_after:.1f} on "
                    f"{os.cpu_count()} CPUs; {_autogroup()}", "reported", None))
    if dask is None:
        rows.append(Row(goal, "Dask LocalCluster, 2 workers", dask_note, "reported", None))
    else:
        rows.append(Row(goal, "Dask LocalCluster, 2 workers", f"{fps(dask)}; {dask_note}",
                        "reported", None))
    rows.append(Row(goal, f"shell loop of mm3d2x processes ({len(few)} files)",
                    f"{procs:.2f} files/s", "reference", None))
    if assimp is None:
        rows.append(Row(goal, "-j 2 vs shell loop of assimp export", assimp_note,
                        "-j 2 ≥ assimp loop", None))
    else:
        rows.append(Row(goal, f"shell loop of assimp export ({assimp_note})",
                        f"{assimp:.2f} files/s", f"-j 2 ≥ this (is {j2 / assimp:.2f}×)",
                        j2 >= assimp))
    return rows


def _autogroup() -> str:
    """Whether the scheduler shares CPU per session (then every process of a session,
    all of a batch's workers together, gets one session's share when others are busy)."""
    try:
        on = Path("/proc/sys/kernel/sched_autogroup_enabled").read_text().strip() == "1"
    except OSError:
        return "scheduler grouping unknown"
    return ("CPU shared per session (autogroup): a batch's workers together get one "
            "session's share while other sessions run") if on else "no per-session CPU sharing"


def main() -> None:
    print(f"== batch throughput (samples ×{COPIES} → glb; process loops on ×{PROCESS_COPIES})")
    rows = collect()
    print_table(rows)
    missed = [r for r in rows if r.ok is False]
    print(f"   {len(rows) - len(missed)} of {len(rows)} rows within their goal"
          + (f"; missed: {', '.join(r.what for r in missed)}" if missed else ""))


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    main()
