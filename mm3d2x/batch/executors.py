"""Where batch tasks run: in this process, in a pool of worker processes, or on a Dask
cluster. Every executor runs the same :func:`~mm3d2x.batch.task.run_task` and yields
results as they finish; closing the iterator early stops what is still queued."""

from __future__ import annotations

import itertools
import uuid
from collections.abc import Iterable, Iterator
from typing import Any, Protocol, runtime_checkable

from .failures import failure
from .task import Task, TaskResult, run_task


def lost_task(task: Task, why: str, code: str | None = None) -> TaskResult:
    """The result of a task whose worker died without answering (``code`` when the
    death has a more precise one, such as ``time-limit``)."""
    error = (failure("worker-lost", why, type="WorkerError", file=task.source) if code is None
             else failure(code, why, type="WorkerError", file=task.source))
    return TaskResult(task.name, ok=False, error=error)


@runtime_checkable
class Executor(Protocol):
    """Runs tasks; results come back in completion order."""

    #: Whether workers see the client's files (inputs read and outputs staged in place);
    #: when not, inputs are shipped as bundles and outputs come back as bytes.
    shared_filesystem: bool

    def results(self, tasks: Iterable[Task]) -> Iterator[TaskResult]: ...

    def close(self) -> None: ...


class InlineExecutor:
    """Runs each task in the calling process, one after another (no time or memory
    limit: a hostile file can stop the caller; the pool isolates)."""

    shared_filesystem = True

    def results(self, tasks: Iterable[Task]) -> Iterator[TaskResult]:
        for task in tasks:
            yield run_task(task)

    def close(self) -> None:
        pass


def _dask_task(task: Task, timeout: float | None, max_memory: int | None) -> TaskResult:
    """What a Dask worker runs: the task, in the worker's own isolated child process
    when limits are set, else in the worker."""
    if timeout is None and max_memory is None:
        return run_task(task)
    from .pool import run_isolated

    return run_isolated(task, timeout=timeout, max_memory=max_memory)


class DaskExecutor:
    """Runs tasks on a ``dask.distributed`` cluster through ``client``.

    A worker lost mid-task has its task rerun elsewhere by the scheduler; because a task
    only stages its outputs (the client commits them), a task that ran twice still
    leaves each output once. ``ship=True`` is for workers that do not see the client's
    files: inputs travel as bundles, outputs come back as bytes.
    """

    def __init__(self, client: Any, *, ship: bool = False, own_client: bool = False,
                 timeout: float | None = None, max_memory: int | None = None) -> None:
        self.client = client
        self.shared_filesystem = not ship
        self._own_client = own_client
        self.timeout = timeout
        self.max_memory = max_memory

    @classmethod
    def connect(cls, scheduler: str, **kwargs: Any) -> DaskExecutor:
        """Connect to a running scheduler (``tcp://HOST:PORT``)."""
        from distributed import Client

        return cls(Client(scheduler), own_client=True, **kwargs)

    def results(self, tasks: Iterable[Task]) -> Iterator[TaskResult]:
        """Keeps a window of tasks in flight (twice the cluster's threads), submitting
        the next as each finishes, so shipped inputs never all sit in memory at once."""
        from distributed import as_completed

        pending = iter(tasks)
        window = max(4, 2 * sum(self.client.nthreads().values()))
        futures: dict[Any, Task] = {}

        def submit(count: int) -> list[Any]:
            new = []
            for task in itertools.islice(pending, count):
                future = self.client.submit(_dask_task, task, self.timeout, self.max_memory,
                                            key=f"mm3d2x-batch-{uuid.uuid4().hex}", pure=False)
                futures[future] = task
                new.append(future)
            return new

        running = as_completed(submit(window))
        try:
            for future in running:
                task = futures.pop(future)
                running.update(submit(1))
                try:
                    yield future.result()
                except Exception as exc:  # the scheduler gave up (workers kept dying)
                    yield lost_task(task, f"{type(exc).__name__}: {exc}")
        finally:
            self.client.cancel(list(futures))

    def close(self) -> None:
        if self._own_client:
            self.client.close()
