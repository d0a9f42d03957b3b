"""Peak memory of the running process while a conversion runs."""

from __future__ import annotations

import os
import resource
import sys
import threading
from types import TracebackType

from ..isolation.forking import status_bytes

_PAGE = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096


def resident_bytes() -> int:
    """The process's resident set size now (its lifetime peak where /proc is missing)."""
    try:
        with open("/proc/self/statm", "rb") as f:
            return int(f.read().split()[1]) * _PAGE
    except (OSError, ValueError, IndexError):
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return int(peak) * (1 if sys.platform == "darwin" else 1024)


def reset_peak() -> bool:
    """Reset the kernel's high-water mark of this process's resident set to its current
    size (Linux); False where that cannot be done."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def peak_since_reset() -> int | None:
    """The kernel's high-water mark of the resident set (``VmHWM``), in bytes."""
    return status_bytes("VmHWM")


class PeakMemory:
    """Context manager measuring the largest resident set while it is entered.

    With ``exact`` (for a process of its own: the high-water mark that ``getrusage``
    reports is reset) the kernel's own high-water mark is reset at entry and read at
    exit, so no peak is missed; otherwise, or where the kernel cannot do that, the
    resident set is sampled every ``interval`` seconds (and at entry and exit).
    """

    def __init__(self, interval: float = 0.01, *, exact: bool = False) -> None:
        self.interval = interval
        self.exact = exact
        self.peak = 0
        self._kernel = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _sample(self) -> None:
        self.peak = max(self.peak, resident_bytes())

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            self._sample()

    def __enter__(self) -> PeakMemory:
        self._sample()
        self._kernel = self.exact and reset_peak() and peak_since_reset() is not None
        if not self._kernel:
            self._thread = threading.Thread(target=self._run, name="mm3d2x-memory",
                                            daemon=True)
            self._thread.start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        self._sample()
        if self._kernel:
            self.peak = max(self.peak, peak_since_reset() or 0)
