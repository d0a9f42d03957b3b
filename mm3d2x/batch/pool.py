"""The local worker pool: ``jobs`` child processes (:class:`mm3d2x.isolation.ChildRunner`)
that import the package once and convert many files, each file under the per-file time
limit and memory cap. A file that crashes its child, runs out of time or of memory costs
one failed entry; the runner replaces the child for the next file.

Where this process may fork (see :func:`mm3d2x.isolation.fork_is_safe`), the pool first
forks a :class:`~mm3d2x.isolation.ForkServer` that imports what the workers need while
the batch plans, and the workers (and their replacements) are forked from it in
milliseconds; elsewhere each worker starts a fresh interpreter."""

from __future__ import annotations

import os
import queue
import signal
import threading
from collections.abc import Iterable, Iterator, Sequence

from ..isolation import (
    DEFAULT_MEMORY_LIMIT,
    ChildFailedError,
    ChildRunner,
    ForkServer,
)
from .executors import lost_task
from .failures import exception_code
from .task import Task, TaskResult, run_task

#: What every worker imports once, before its first file (the backends a batch needs
#: are added: see :func:`backend_modules`).
PRELOAD = ("mm3d2x.api", "mm3d2x.batch.task")


def backend_modules(inputs: Iterable[str], outputs: Iterable[str]) -> tuple[str, ...]:
    """What workers preload for a batch reading the ``inputs`` and writing the
    ``outputs`` extensions (``.mm3d``, ``.glb``…): those backends' reader or writer
    packages whole, the animation evaluator and the image modules (otherwise each
    worker would import them during its first file). Pillow's rarer plugins stay
    lazy: loading them all takes longer than most files."""
    from ..api import BACKENDS

    names = {"mm3d2x.images", "PIL.Image", "mm3d2x.anim.*"}
    for role, extensions in (("read", inputs), ("write", outputs)):
        for ext in (e.lower() for e in extensions):
            if ext in BACKENDS:
                names.add(f"mm3d2x{BACKENDS[ext]}.{role}.*")
    return tuple(sorted(names))


def call_in(runner: ChildRunner, task: Task, timeout: float | None) -> TaskResult:
    """Run one task in ``runner``'s child; its death becomes a failed result."""
    try:
        result: TaskResult = runner.call(run_task, task, time_limit=timeout)
        return result
    except ChildFailedError as exc:
        return lost_task(task, exc.reason, exception_code(exc))


class ProcessPoolExecutor:
    """``jobs`` worker processes (default: the CPU count), one file at a time each.

    ``start`` is how workers start: ``"auto"`` forks them from a fork server where that
    is safe and execs them elsewhere, ``"exec"`` always execs."""

    shared_filesystem = True

    def __init__(self, jobs: int | None = None, *, timeout: float | None = None,
                 max_memory: int | None = None, preload: Sequence[str] = (),
                 start: str = "auto") -> None:
        if start not in ("auto", "exec"):
            raise ValueError(f"start must be 'auto' or 'exec', not {start!r}")
        self.jobs = max(1, jobs if jobs is not None else (os.cpu_count() or 1))
        self.timeout = timeout
        self.max_memory = max_memory
        self.preload = PRELOAD + tuple(m for m in preload if m not in PRELOAD)
        self._runners: list[ChildRunner] = []
        # Now, while this thread may be the only one: the pool's own threads come later.
        self.fork_server = ForkServer.start(self.preload) if start == "auto" else None

    def _runner(self, index: int) -> ChildRunner:
        while len(self._runners) <= index:
            self._runners.append(ChildRunner(
                memory_limit=self.max_memory if self.max_memory is not None
                else DEFAULT_MEMORY_LIMIT, preload=self.preload, fork_server=self.fork_server))
        return self._runners[index]

    def warm_up(self, count: int) -> None:
        """Start ``count`` workers now, in the background (their start-up then overlaps
        the client's own checks)."""
        for index in range(min(count, self.jobs)):
            threading.Thread(target=_start_quietly, args=(self._runner(index),), daemon=True,
                             name=f"mm3d2x-start-{index}").start()

    def results(self, tasks: Iterable[Task]) -> Iterator[TaskResult]:
        tasks = list(tasks)
        todo: queue.Queue[Task] = queue.Queue()
        for task in tasks:
            todo.put(task)
        done: queue.Queue[TaskResult] = queue.Queue()
        stop = threading.Event()

        def next_task() -> tuple[Task] | None:
            if stop.is_set():
                return None
            try:
                return (todo.get_nowait(),)
            except queue.Empty:
                return None

        def work(runner: ChildRunner) -> None:
            # Each worker keeps its next file queued, so it never waits for this process.
            calls = runner.call_each(run_task, next_task, time_limit=self.timeout)
            try:
                for args, result, error in calls:
                    if error is None:
                        done.put(result)
                    elif isinstance(error, ChildFailedError):
                        done.put(lost_task(args[0], error.reason, exception_code(error)))
                    else:  # the child was interrupted (Ctrl-C): say so, end
                        if not stop.is_set():
                            done.put(lost_task(args[0], f"{type(error).__name__}: {error}"))
                        return
            except BaseException:  # stopped under us; a task taken and not run is
                pass  # reported as not run
            finally:
                calls.close()

        count = min(self.jobs, len(tasks))
        threads = [threading.Thread(target=work, args=(self._runner(i),), daemon=True,
                                    name=f"mm3d2x-worker-{i}") for i in range(count)]
        for thread in threads:
            thread.start()
        try:
            for _ in range(len(tasks)):
                while True:
                    try:
                        yield done.get(timeout=0.2)
                        break
                    except queue.Empty:
                        if not any(t.is_alive() for t in threads) and done.empty():
                            return
        finally:
            stop.set()
            if any(t.is_alive() for t in threads):
                self._kill()  # children still converting: their files are not wanted
            for thread in threads:
                thread.join(timeout=10)

    def _kill(self) -> None:
        for runner in self._runners:
            pid = runner.pid
            if pid is not None:
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass

    def close(self) -> None:
        for runner in self._runners:
            runner.close()
        if self.fork_server is not None:
            self.fork_server.close()


def ready() -> bool:
    """What a starting worker answers (its imports are done)."""
    return True


def _start_quietly(runner: ChildRunner) -> None:
    try:
        runner.call(ready)
    except (ChildFailedError, OSError):
        pass  # the first real task reports it


_worker_runners: dict[int | None, ChildRunner] = {}
_worker_lock = threading.Lock()


def run_isolated(task: Task, *, timeout: float | None, max_memory: int | None) -> TaskResult:
    """Run ``task`` in a child of this (Dask worker) process, under the limits; the
    child is kept for the next task with the same cap."""
    with _worker_lock:
        runner = _worker_runners.get(max_memory)
        if runner is None:
            runner = ChildRunner(memory_limit=max_memory if max_memory is not None
                                 else DEFAULT_MEMORY_LIMIT, preload=PRELOAD)
            _worker_runners[max_memory] = runner
        return call_in(runner, task, timeout)
