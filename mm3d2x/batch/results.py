"""The batch report: per input its status, the files it owns, warnings, the error,
time and sampled peak memory; written as JSON by ``mm3d2x batch --report``."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

Status = Literal["converted", "skipped", "failed", "interrupted"]

EXIT_OK, EXIT_INPUT, EXIT_USAGE, EXIT_OUTPUT = 0, 1, 2, 3
REPORT_SCHEMA = 1


@dataclass
class InputReport:
    """What happened to one input."""

    #: The input file as found.
    input: str
    #: Its mirrored name under the output folder.
    name: str
    status: Status
    #: Output per format, relative to the output folder.
    outputs: dict[str, str] = field(default_factory=dict)
    #: Every file this input's outputs consist of (side files included), relative to the
    #: output folder, with the SHA-256 of its bytes; for ``skipped`` the files kept.
    files: dict[str, str] = field(default_factory=dict)
    #: Report entries of severity warning (``severity``, ``code``, ``message``, where).
    warnings: list[dict[str, Any]] = field(default_factory=list)
    #: Report entries of severity info.
    notes: list[dict[str, Any]] = field(default_factory=list)
    #: Why it failed: ``code``, ``type``, ``message``, ``file``, ``section``, ``offset``.
    error: dict[str, Any] | None = None
    seconds: float = 0.0
    #: Largest resident set of the process that converted it while it did, in bytes
    #: (the kernel's high-water mark in a worker process; sampled in this one).
    peak_memory: int = 0

    @property
    def reason(self) -> str:
        """One line: why the input failed (empty otherwise)."""
        if self.error is None:
            return ""
        where = [str(w) for w in (self.error.get("file"),) if w]
        if self.error.get("section"):
            where.append(f"section {self.error['section']}")
        if self.error.get("offset") is not None:
            where.append(f"offset {self.error['offset']}")
        prefix = ", ".join(where)
        return (f"{prefix}: " if prefix else "") + f"{self.error['message']} [{self.error['code']}]"


@dataclass
class BatchReport:
    """The outcome of :func:`mm3d2x.batch.convert_many`."""

    out_dir: str
    formats: list[str]
    inputs: list[InputReport] = field(default_factory=list)
    seconds: float = 0.0
    #: The batch was stopped (Ctrl-C, or ``fail_fast`` after a failure).
    stopped: bool = False
    #: The output folder (or its manifest) could not be written.
    output_error: str | None = None

    def with_status(self, status: Status) -> list[InputReport]:
        return [r for r in self.inputs if r.status == status]

    @property
    def converted(self) -> list[InputReport]:
        return self.with_status("converted")

    @property
    def skipped(self) -> list[InputReport]:
        return self.with_status("skipped")

    @property
    def failed(self) -> list[InputReport]:
        return self.with_status("failed")

    @property
    def files(self) -> list[str]:
        """Every file written by this batch (relative to the output folder)."""
        return sorted({f for r in self.converted for f in r.files})

    @property
    def exit_code(self) -> int:
        """0 all converted or up to date, 1 an input failed or was not run, 3 the output
        folder could not be written."""
        if self.output_error is not None:
            return EXIT_OUTPUT
        if self.failed or self.with_status("interrupted"):
            return EXIT_INPUT
        return EXIT_OK

    def to_dict(self) -> dict[str, Any]:
        return {
            "schema": REPORT_SCHEMA,
            "ok": self.exit_code == EXIT_OK,
            "exit_code": self.exit_code,
            "out_dir": self.out_dir,
            "formats": self.formats,
            "seconds": round(self.seconds, 6),
            "stopped": self.stopped,
            "output_error": self.output_error,
            "counts": {s: len(self.with_status(s))
                       for s in ("converted", "skipped", "failed", "interrupted")},
            "inputs": [{
                "input": r.input, "name": r.name, "status": r.status, "outputs": r.outputs,
                "files": [{"path": p, "sha256": h} for p, h in sorted(r.files.items())],
                "warnings": r.warnings, "notes": r.notes, "error": r.error,
                "seconds": round(r.seconds, 6), "peak_memory": r.peak_memory,
            } for r in self.inputs],
        }

    def write_json(self, path: str | Path) -> None:
        """Write :meth:`to_dict` as JSON, atomically."""
        from ..atomic import staged_output

        target = Path(path)
        with staged_output(target) as stage:
            stage.write_bytes(target.name, (json.dumps(self.to_dict(), indent=2,
                                                       ensure_ascii=False) + "\n").encode())
