"""What ``mm3d2x batch`` shows while it runs: a progress bar on a terminal (rich), one
line per file otherwise, and a summary table at the end."""

from __future__ import annotations

import sys
from typing import IO, Any

from .engine import Progress
from .results import BatchReport, InputReport


def _line(item: InputReport) -> str:
    if item.status == "failed":
        return f"failed     {item.input}: {item.reason}"
    extra = f" ({len(item.warnings)} warning(s))" if item.warnings else ""
    word = "up to date" if item.status == "skipped" else item.status
    return f"{word:<10} {item.input}{extra}"


class LineProgress(Progress):
    """One line per finished input (for logs and pipes); with ``quiet`` only failures."""

    def __init__(self, stream: IO[str] | None = None, *, quiet: bool = False) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.quiet = quiet

    def advance(self, item: InputReport) -> None:
        if self.quiet and item.status != "failed":
            return
        print(_line(item), file=self.stream, flush=True)

    def finish(self, report: BatchReport) -> None:
        if self.quiet:
            return
        print(summary_text(report), file=self.stream, flush=True)


class BarProgress(Progress):
    """A rich progress bar: files done, failed, elapsed and ETA; failures printed above
    it as they happen; the summary table at the end."""

    def __init__(self, stream: IO[str] | None = None) -> None:
        from rich.console import Console

        self.console = Console(file=stream if stream is not None else sys.stderr)
        self._bar: Any = None
        self._task: Any = None
        self._failed = 0

    def start(self, total: int, skipped: int) -> None:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self._bar = Progress(TextColumn("converting"), BarColumn(), MofNCompleteColumn(),
                             TextColumn("[red]{task.fields[failed]} failed"),
                             TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                             console=self.console, transient=True)
        self._bar.start()
        self._task = self._bar.add_task("batch", total=total, failed=0)

    def advance(self, item: InputReport) -> None:
        if item.status == "failed":
            self._failed += 1
            from rich.markup import escape

            self.console.print(f"[red]failed[/red] {escape(item.input)}: {escape(item.reason)}",
                               markup=True, highlight=False)
        if self._bar is not None:
            self._bar.update(self._task, advance=1, failed=self._failed)

    def finish(self, report: BatchReport) -> None:
        if self._bar is not None:
            self._bar.stop()
        self.console.print(summary_table(report))


def _counts(report: BatchReport) -> list[tuple[str, int]]:
    return [("converted", len(report.converted)), ("up to date", len(report.skipped)),
            ("failed", len(report.failed)),
            ("not run", len(report.with_status("interrupted")))]


def summary_text(report: BatchReport) -> str:
    """The end-of-batch summary as plain text."""
    counts = ", ".join(f"{n} {what}" for what, n in _counts(report) if n or what != "not run")
    lines = [f"{counts} in {report.seconds:.1f} s"]
    lines += [f"  failed: {r.input}: {r.reason}" for r in report.failed]
    return "\n".join(lines)


def summary_table(report: BatchReport) -> Any:
    """The end-of-batch summary as a rich table (failures with their reasons)."""
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=f"mm3d2x batch: {report.seconds:.1f} s", show_lines=False)
    table.add_column("status")
    table.add_column("inputs", justify="right")
    table.add_column("reason")
    for what, n in _counts(report):
        if what == "failed" or what == "not run":
            continue
        table.add_row(what, str(n), "")
    for r in report.failed:
        table.add_row("[red]failed[/red]", escape(r.input), escape(r.reason))
    interrupted = report.with_status("interrupted")
    if interrupted:
        table.add_row("not run", str(len(interrupted)), "stopped before they ran")
    return table


def for_terminal(stream: IO[str] | None = None, *, quiet: bool = False) -> Progress:
    """A bar on a terminal, plain lines otherwise or with ``quiet``."""
    out = stream if stream is not None else sys.stderr
    if not quiet and out.isatty():
        return BarProgress(out)
    return LineProgress(out, quiet=quiet)
