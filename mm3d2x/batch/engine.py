""":func:`convert_many`: plan, skip what is up to date, run the tasks, commit outputs,
keep the manifest, report."""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from .. import __version__
from ..api import BACKENDS
from ..codes import NOT_STRICT
from ..options import Options
from ..report import OutputError, UsageError
from ..textures import resolve_texture
from .executors import DaskExecutor, Executor, InlineExecutor
from .failures import failure
from .manifest import MANIFEST_NAME, Entry, Manifest, options_digest
from .results import BatchReport, InputReport
from .sources import Job, plan
from .task import Task, TaskResult, error_record

STAGING_NAME = ".mm3d2x-staging"



class Progress:
    """Told about a batch as it runs (subclass and override what you need)."""

    def start(self, total: int, skipped: int) -> None:
        """``total`` inputs, of which ``skipped`` are already up to date."""

    def advance(self, item: InputReport) -> None:
        """One input finished (converted, skipped or failed)."""

    def finish(self, report: BatchReport) -> None:
        """The batch ended (also after an interruption)."""


class _CallbackProgress(Progress):
    def __init__(self, fn: Callable[[InputReport], None]) -> None:
        self.fn = fn

    def advance(self, item: InputReport) -> None:
        self.fn(item)


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C during a batch: finished outputs and the manifest are consistent;
    ``report`` says what was done."""

    def __init__(self, report: BatchReport) -> None:
        super().__init__("batch interrupted")
        self.report = report


@dataclass
class _Run:
    out_dir: Path
    manifest: Manifest
    report: BatchReport
    progress: Progress
    strict: bool
    options_sha: str
    texture_dirs: list[Path]
    claims: dict[str, str]
    #: Input name → its place in the batch (the report lists inputs in this order).
    order: dict[str, int] = field(default_factory=dict)
    #: Shipping mode: the client-side files each input's bundle carried, with hashes.
    shipped: dict[str, dict[str, str]] = field(default_factory=dict)


def _formats(formats: str | Sequence[str]) -> list[str]:
    items = formats.split(",") if isinstance(formats, str) else list(formats)
    out: list[str] = []
    for item in items:
        fmt = item.strip().lower().lstrip(".")
        if not fmt:
            continue
        if "." + fmt not in BACKENDS:
            known = ", ".join(sorted(b.lstrip(".") for b in BACKENDS))
            raise UsageError(f"unknown output format {item!r} (known: {known})")
        if fmt not in out:
            out.append(fmt)
    if not out:
        raise UsageError("no output format given")
    return out


def _option_kwargs(options: Options) -> dict[str, Any]:
    out = {f.name: getattr(options, f.name) for f in fields(options)}
    out["texture_dir"] = [os.fspath(Path(p).resolve()) for p in options.texture_dir]
    return out


def _make_executor(executor: Any, jobs: int | None, timeout: float | None,
                   max_memory: int | None, scheduler: str | None, ship: bool,
                   extensions: tuple[set[str], set[str]]) -> tuple[Executor, bool]:
    """The executor to use, and whether this call owns it (closes it at the end)."""
    if isinstance(executor, Executor):
        return executor, False
    if executor == "dask" or scheduler is not None:
        if scheduler is None:
            raise UsageError("the dask executor needs a scheduler address (tcp://HOST:PORT)")
        try:
            return DaskExecutor.connect(scheduler, ship=ship, timeout=timeout,
                                        max_memory=max_memory), True
        except ImportError as exc:
            raise UsageError("the dask executor needs dask: pip install 'mm3d2x[dask]'") from exc
        except OSError as exc:
            raise UsageError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from exc
    if executor is not None and type(executor).__name__ == "Client":  # dask.distributed
        return DaskExecutor(executor, ship=ship, timeout=timeout, max_memory=max_memory), False
    if executor == "inline" or jobs == 0:
        return InlineExecutor(), True
    if executor not in (None, "processes"):
        raise UsageError(f"unknown executor {executor!r} (processes, inline or dask)")
    from .pool import ProcessPoolExecutor, backend_modules

    return ProcessPoolExecutor(jobs, timeout=timeout, max_memory=max_memory,
                               preload=backend_modules(*extensions)), True


def convert_many(
    sources: Sequence[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str],
    formats: str | Sequence[str],
    *,
    jobs: int | None = None,
    executor: Any = None,
    progress: Progress | Callable[[InputReport], None] | None = None,
    force: bool = False,
    fail_fast: bool = False,
    strict: bool = False,
    timeout: float | None = None,
    max_memory: int | None = None,
    scheduler: str | None = None,
    ship: bool = False,
    **options: Any,
) -> BatchReport:
    """Convert every model under ``sources`` into ``out_dir``, once per format.

    ``sources`` are files, folders (searched recursively for every input extension,
    case-insensitively; ``out_dir`` itself is skipped) or glob patterns; outputs mirror
    the source tree (``SRC/sub/a.mm3d`` → ``OUT/sub/a.glb``). ``formats`` is a list
    (or comma-separated string) of output extensions: ``["glb", "usdc"]``.

    ``jobs`` worker processes (default: the CPU count) each convert many files, with a
    per-file ``timeout`` (seconds) and ``max_memory`` cap (bytes); ``executor`` may
    instead be ``"inline"`` (this process), ``"dask"`` with ``scheduler="tcp://HOST:PORT"``,
    a ``dask.distributed.Client``, or an :class:`~mm3d2x.batch.executors.Executor`.
    ``ship=True`` sends each input with the files it resolves to Dask workers that do
    not share the file system, and brings outputs back as bytes.

    Inputs whose outputs are up to date (see :mod:`mm3d2x.batch.manifest`) are skipped
    unless ``force``. One bad input is one failed entry; ``fail_fast`` stops at the
    first. ``strict`` counts an input with warnings as failed. ``progress`` is a
    :class:`Progress` or a function called with each finished
    :class:`~mm3d2x.batch.results.InputReport`. The other keywords are the conversion
    options of :func:`mm3d2x.convert`.

    Raises :class:`~mm3d2x.report.UsageError` (before anything runs) for bad options,
    missing sources, or two inputs mapping to one output;
    :class:`~mm3d2x.report.OutputError` when ``out_dir`` cannot be created. Ctrl-C
    raises :class:`BatchInterrupted` carrying the report of what finished.
    """
    start = time.perf_counter()
    fmts = _formats(formats)
    opts = Options.from_kwargs(**options)
    if jobs is not None and jobs < 0:
        raise UsageError(f"jobs must be 0 or more, not {jobs}")
    if timeout is not None and not timeout > 0:
        raise UsageError(f"timeout must be positive, not {timeout}")
    if max_memory is not None and max_memory <= 0:
        raise UsageError(f"max_memory must be positive, not {max_memory}")
    out = Path(out_dir)
    jobs_list = plan(sources, out, fmts)
    extensions = ({job.source.suffix.lower() for job in jobs_list}, {"." + f for f in fmts})
    # The executor first: a scheduler that cannot be reached is a usage error before
    # anything is written (local workers start only with their first file).
    runner, owned = _make_executor(executor, jobs, timeout, max_memory, scheduler, ship,
                                   extensions)
    try:
        out.mkdir(parents=True, exist_ok=True)
        staging_root = out / STAGING_NAME
        staging_root.mkdir(exist_ok=True)
        if not os.access(out, os.W_OK):
            raise PermissionError(13, "Permission denied")
    except OSError as exc:
        if owned:
            runner.close()
        raise OutputError(f"cannot write to the output folder: {exc.strerror or exc}",
                          file=str(out)) from exc
    warm_up = getattr(runner, "warm_up", None)
    if warm_up is not None and (force or not (out / MANIFEST_NAME).is_file()):
        warm_up(len(jobs_list))  # everything will run: start the workers meanwhile
    tracker = progress if isinstance(progress, Progress) else (
        _CallbackProgress(progress) if progress is not None else Progress())
    kwargs = _option_kwargs(opts)
    run = _Run(out, Manifest.load(out), BatchReport(str(out), fmts), tracker, strict,
               options_digest({"options": kwargs, "converter": __version__}),
               [Path(p) for p in kwargs["texture_dir"]],
               {rel.casefold(): job.name for job in jobs_list for rel in job.outputs.values()})
    run.order = {job.name: i for i, job in enumerate(jobs_list)}
    pending: list[tuple[Job, dict[str, str]]] = []
    skipped: list[InputReport] = []
    for job in jobs_list:
        todo = {fmt: rel for fmt, rel in job.outputs.items()
                if force or not run.manifest.up_to_date(rel, job.source, run.options_sha,
                                                        _still_missing(job, run))}
        if todo:
            pending.append((job, todo))
        else:
            skipped.append(_strict(run, _skipped(job, run.manifest)))
    tracker.start(len(jobs_list), len(skipped))
    for item in skipped:
        run.report.inputs.append(item)
        tracker.advance(item)

    by_name = {job.name: (job, todo) for job, todo in pending}
    done: set[str] = set()
    try:
        # Built as the executor asks for them: shipped bundles are never all in memory.
        staging = os.fspath(staging_root.resolve())
        tasks = (_task(run, job, todo, kwargs, runner, staging) for job, todo in pending)
        results = runner.results(tasks)
        try:
            for result in results:
                if result.name in done:  # a task the executor ran twice
                    _discard(result)
                    continue
                done.add(result.name)
                job, todo = by_name[result.name]
                item = _finish(run, job, todo, result)
                run.report.inputs.append(item)
                tracker.advance(item)
                if fail_fast and item.status == "failed":
                    run.report.stopped = True
                    break
        finally:
            close = getattr(results, "close", None)
            if close is not None:
                close()
    except KeyboardInterrupt:
        run.report.stopped = True
        _wrap_up(run, by_name, done, runner if owned else None, staging_root, start)
        raise BatchInterrupted(run.report) from None
    _wrap_up(run, by_name, done, runner if owned else None, staging_root, start)
    return run.report


def _wrap_up(run: _Run, by_name: dict[str, tuple[Job, dict[str, str]]], done: set[str],
             runner: Executor | None, staging_root: Path, start: float) -> None:
    for name, (job, _todo) in by_name.items():
        if name not in done:
            run.report.inputs.append(InputReport(str(job.source), job.name, "interrupted",
                                                 dict(job.outputs)))
    run.report.inputs.sort(key=lambda r: run.order.get(r.name, -1))
    try:
        run.manifest.save()
    except OSError as exc:
        run.report.output_error = f"cannot write the manifest: {exc.strerror or exc}"
    if runner is not None:
        runner.close()
    shutil.rmtree(staging_root, ignore_errors=True)
    run.report.seconds = time.perf_counter() - start
    run.progress.finish(run.report)


def _still_missing(job: Job, run: _Run) -> Callable[[str], bool]:
    def check(stored: str) -> bool:
        return resolve_texture(stored, job.source.parent, run.texture_dirs) is None
    return check


def _skipped(job: Job, manifest: Manifest) -> InputReport:
    item = InputReport(str(job.source), job.name, "skipped", dict(job.outputs))
    for rel in job.outputs.values():
        entry = manifest.entries[rel]
        item.files.update(entry.files)
        item.warnings += [w for w in entry.warnings if w not in item.warnings]
    return item


def _strict(run: _Run, item: InputReport) -> InputReport:
    """Under ``strict``, an input with warnings fails (its outputs stay written)."""
    failing = [w for w in item.warnings if w["code"] not in NOT_STRICT]
    if run.strict and failing:
        item.status = "failed"
        item.error = failure("strict", f"{len(failing)} warning(s) under strict: "
                             f"{failing[0]['message']} [{failing[0]['code']}]",
                             type="StrictError", file=item.input)
    return item


def _resolved(job: Job) -> Path:
    return job.resolved if job.resolved is not None else job.source.resolve()


def _task(run: _Run, job: Job, todo: dict[str, str], kwargs: dict[str, Any],
          runner: Executor, staging: str) -> Task:
    if runner.shared_filesystem:
        return Task(job.name, todo, kwargs, source=os.fspath(_resolved(job)),
                    staging=staging, batch_formats=tuple(run.report.formats))
    from .ship import bundle_for

    bundle, run.shipped[job.name] = bundle_for(job.source, kwargs)
    return Task(job.name, todo, kwargs, bundle=bundle, batch_formats=tuple(run.report.formats))


def _discard(result: TaskResult) -> None:
    """Remove the task's staging folder: once its files are committed, only its empty
    folders are left (removed one by one, cheaper than walking them)."""
    if result.folder is None:
        return
    folders = {os.path.dirname(p) for p in (result.staged or {}).values()}
    try:
        for folder in sorted(folders, key=len, reverse=True):
            if folder != result.folder:
                os.rmdir(folder)
        os.rmdir(result.folder)
    except OSError:
        shutil.rmtree(result.folder, ignore_errors=True)


def _finish(run: _Run, job: Job, todo: dict[str, str], result: TaskResult) -> InputReport:
    item = InputReport(str(job.source), job.name, "failed", dict(job.outputs),
                       seconds=result.seconds, peak_memory=result.peak_memory)
    item.warnings = [e for e in result.entries if e["severity"] in ("warning", "error")]
    item.notes = [e for e in result.entries if e["severity"] == "info"]
    try:
        if not result.ok:
            item.error = result.error
            return item
        clash = _collision(run, job, result)
        if clash is not None:
            item.error = failure("output-collision", clash, type="OutputError",
                                 file=str(job.source))
            return item
        try:
            _commit(run, result)
        except OutputError as exc:
            item.error = error_record(exc)
            return item
        item.files = dict(result.files)
        for fmt, rel in job.outputs.items():  # formats that were up to date
            if fmt not in todo:
                item.files.update(run.manifest.entries[rel].files)
        _record(run, job, todo, result, item.warnings)
        item.status = "converted"
        return _strict(run, item)
    finally:
        _discard(result)


def _collision(run: _Run, job: Job, result: TaskResult) -> str | None:
    """Files another input of this batch owns (its outputs, or side files it wrote)."""
    for rel in result.files:
        owner = run.claims.get(rel.casefold())
        if owner is not None and owner != job.name:
            return f"{rel!r} is also written for {owner}; not replaced"
    for rel in result.files:
        run.claims[rel.casefold()] = job.name
    return None


def _commit(run: _Run, result: TaskResult) -> None:
    """Move the staged (or shipped) files into place, each atomically."""
    staged = result.staged
    temp: Path | None = None
    try:
        if staged is None:
            assert result.data is not None
            temp = Path(tempfile.mkdtemp(prefix="commit-", dir=run.out_dir / STAGING_NAME))
            staged = {}
            for index, (rel, data) in enumerate(sorted(result.data.items())):
                path = temp / str(index)
                path.write_bytes(data)
                staged[rel] = os.fspath(path)
        for rel, src in sorted(staged.items()):
            dst = run.out_dir / rel
            dst.parent.mkdir(parents=True, exist_ok=True)
            os.replace(src, dst)
    except OSError as exc:
        raise OutputError(f"cannot write output: {exc.strerror or exc}",
                          file=str(run.out_dir)) from exc
    finally:
        if temp is not None:
            shutil.rmtree(temp, ignore_errors=True)


def _record(run: _Run, job: Job, todo: dict[str, str], result: TaskResult,
            warnings: list[dict[str, Any]]) -> None:
    textures = run.shipped.pop(job.name, None)
    if textures is None:
        textures = dict(result.textures)
    for fmt, rel in todo.items():
        files = {f: result.files[f] for f in result.by_format.get(fmt, [])}
        old = run.manifest.entries.get(rel)
        if old is not None:  # side files the output no longer has
            for stale, sha in old.files.items():
                path = run.out_dir / stale
                if stale not in result.files and stale.casefold() not in run.claims \
                        and run.manifest.hash_of(path) == sha:
                    path.unlink(missing_ok=True)
        run.manifest.record(rel, Entry(
            input=os.fspath(_resolved(job)), input_sha256=result.input_sha256 or "",
            options_sha256=run.options_sha, files=files, textures=textures,
            missing_textures=list(result.missing_textures), warnings=warnings))
