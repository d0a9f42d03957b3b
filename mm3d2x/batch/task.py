"""The per-file task every batch executor runs: read one input, write each requested
format into a private staging folder, and describe what was written.

The task never writes an output in place: the batch (on the client) checks the files
against every other input's and commits them. On a shared file system the staged
files stay in ``staging`` for the client to move; otherwise (``staging=None``) they come
back as bytes. Everything here is plain data so a task pickles to any worker.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import time
import traceback
import uuid
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

from ..isolation import in_child
from ..report import InputError, MM3DError, OutputError, Report
from ..scene import Scene
from .failures import exception_code, failure
from .memory import PeakMemory


@dataclass(frozen=True)
class Bundle:
    """An input shipped to a worker that cannot see the client's files: the input and
    every file it resolves, by path relative to the bundle's root."""

    files: dict[str, bytes]
    #: The input's path inside ``files``.
    input: str
    #: Bundle folders standing in for the client's ``texture_dir`` folders, in order.
    texture_dirs: tuple[str, ...] = ()


@dataclass(frozen=True)
class Task:
    """One input to convert: where it is (or its bundle), its outputs, the options."""

    #: The input's mirrored relative name (identifies the task).
    name: str
    #: Output path per format, relative to the output folder.
    outputs: dict[str, str]
    #: Conversion options as :class:`~mm3d2x.options.Options` keyword arguments.
    options: dict[str, Any]
    #: Path of the input as the worker sees it (``None`` with a bundle).
    source: str | None = None
    bundle: Bundle | None = None
    #: Folder (seen by worker and client) to stage outputs in; ``None``: return bytes.
    staging: str | None = None
    #: Every output format of the batch (an option is reported as not applying only
    #: when it applies to none of them).
    batch_formats: tuple[str, ...] = ()


@dataclass
class TaskResult:
    """What one task did; ``files`` maps each output file (relative to the output
    folder, side files included) to the SHA-256 of its bytes."""

    name: str
    ok: bool
    files: dict[str, str] = field(default_factory=dict)
    #: Shared file system mode: each file's staged path, for the client to move.
    staged: dict[str, str] | None = None
    #: The task's private folder (removed by the client after the move).
    folder: str | None = None
    #: The files' bytes (shipping mode).
    data: dict[str, bytes] | None = None
    entries: list[dict[str, Any]] = field(default_factory=list)
    error: dict[str, Any] | None = None
    input_sha256: str | None = None
    #: Which of ``files`` make up each format's output.
    by_format: dict[str, list[str]] = field(default_factory=dict)
    #: Resolved texture file → SHA-256 (paths as the worker saw them).
    textures: dict[str, str] = field(default_factory=dict)
    #: Stored paths of textures that resolved to no file.
    missing_textures: list[str] = field(default_factory=list)
    seconds: float = 0.0
    peak_memory: int = 0


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def error_record(exc: BaseException) -> dict[str, Any]:
    """A failure as plain data (see :func:`mm3d2x.batch.failures.failure`)."""
    if isinstance(exc, MM3DError):
        return failure(exception_code(exc), exc.reason, type=type(exc).__name__,
                       file=exc.file, section=exc.section, offset=exc.offset)
    if isinstance(exc, MemoryError):
        return failure("memory-limit", "ran out of memory", type="MemoryError")
    last = traceback.extract_tb(exc.__traceback__)[-1:] if exc.__traceback__ else []
    where = f" ({last[0].filename}:{last[0].lineno})" if last else ""
    return failure("internal", f"unexpected {type(exc).__name__}: {exc}{where}",
                   type=type(exc).__name__)


def _unpack(bundle: Bundle, root: Path) -> Path:
    for rel, data in bundle.files.items():
        pure = PurePosixPath(rel)
        if pure.is_absolute() or ".." in pure.parts:
            raise OutputError(f"bundle path escapes its folder: {rel!r}")
        target = root / pure
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)
    return root / bundle.input


def _convert(task: Task, source: Path, options: Any, folder: Path, report: Report
             ) -> tuple[Scene, dict[str, Path], dict[str, list[str]]]:
    """Read once, then write every format into its own subfolder through the conversion
    layer, and merge them (two formats of one input may share a side file only when
    its bytes agree). Returns the scene, the merged files and each format's files;
    ``report`` gets what was noticed (also when an error is raised)."""
    from ..convert import pipeline, report_ineffective_options

    # Once for the whole batch's formats: an option for some of them only is no mistake.
    report_ineffective_options(options, report, inputs=[source],
                               outputs=["." + f for f in task.batch_formats or task.outputs])
    try:
        scene = pipeline.read_scene(source, options=options.for_reading(), report=report)
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", file=str(source)) from exc
    merged: dict[str, Path] = {}
    by_format: dict[str, list[str]] = {}
    for index, (fmt, rel) in enumerate(sorted(task.outputs.items())):
        # Staged flat (the output and its side files only): every folder made here is
        # one more to remove, and removing folders is slow on journaled file systems.
        own = folder / f"f{index}"
        own.mkdir()
        pure = PurePosixPath(rel)
        target = own / pure.name
        written = Report(file=rel)
        try:
            pipeline.write_scene(scene, target, options=options, report=written)
        except OSError as exc:
            raise OutputError(f"cannot write: {exc.strerror or exc}", file=rel) from exc
        finally:
            report.extend(written)
        by_format[fmt] = []
        for path in sorted(p for p in own.rglob("*") if p.is_file()):
            name = (pure.parent / path.relative_to(own).as_posix()).as_posix()
            by_format[fmt].append(name)
            if name in merged and merged[name].read_bytes() != path.read_bytes():
                raise OutputError(f"the {fmt} output and another format both write {name!r} "
                                  "with different contents", file=rel)
            merged.setdefault(name, path)
    return scene, merged, by_format


def run_task(task: Task) -> TaskResult:
    """Convert one input (see the module docstring); never raises for a bad input."""
    from ..options import Options

    start = time.perf_counter()
    result = TaskResult(task.name, ok=False)
    base = Path(task.staging) if task.staging is not None else Path(tempfile.gettempdir())
    base.mkdir(parents=True, exist_ok=True)
    folder = Path(tempfile.mkdtemp(prefix=f"task-{uuid.uuid4().hex[:8]}-", dir=base))
    keep = False
    sampler = PeakMemory(exact=in_child())
    report = Report(file=task.source or (task.bundle.input if task.bundle else task.name))
    try:
        with sampler:
            kwargs = dict(task.options)
            if task.bundle is not None:
                source = _unpack(task.bundle, folder / "in")
                kwargs["texture_dir"] = [folder / "in" / d for d in task.bundle.texture_dirs]
            else:
                assert task.source is not None
                source = Path(task.source)
            options = Options.from_kwargs(**kwargs)
            try:
                result.input_sha256 = sha256_file(source)
            except OSError as exc:
                raise MM3DError(f"cannot read: {exc.strerror or exc}", file=str(source)) from exc
            scene, staged, result.by_format = _convert(task, source, options,
                                                       folder, report)
            for tex in scene.textures:
                resolved = getattr(tex, "resolved", None)
                if resolved is not None and Path(resolved).is_file():
                    result.textures[str(resolved)] = sha256_file(Path(resolved))
                elif tex.data is None:
                    result.missing_textures.append(tex.path)
            result.files = {name: sha256_file(path) for name, path in staged.items()}
            if task.staging is not None:
                result.staged = {name: os.fspath(path) for name, path in staged.items()}
                result.folder = os.fspath(folder)
                keep = True
            else:
                result.data = {name: path.read_bytes() for name, path in staged.items()}
            result.ok = True
    except Exception as exc:  # one bad input costs one failed entry, never the batch
        result.error = error_record(exc)
        result.files = {}
    finally:
        if not keep:
            shutil.rmtree(folder, ignore_errors=True)
    result.entries = [_entry_dict(e) for e in report]
    result.seconds = time.perf_counter() - start
    result.peak_memory = sampler.peak
    return result


def _entry_dict(entry: Any) -> dict[str, Any]:
    return {"severity": entry.severity, "code": entry.code, "message": entry.message,
            "file": entry.file, "section": entry.section, "offset": entry.offset}
