"""The runner: one child process serving calls by name under a time limit and a
memory cap, replaced when it dies."""

from __future__ import annotations

import io
import os
import pickle
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Generator, Sequence
from pathlib import Path
from typing import Any

from .forking import ForkServer, _Process
from .protocol import (
    _CHILD_MAIN,
    _STDERR_TAIL,
    DEFAULT_MEMORY_LIMIT,
    DEFAULT_PRELOAD,
    QUEUE_AHEAD_MAX,
    START_TIMEOUT,
    ChildCrashedError,
    ChildFailedError,
    ChildMemoryError,
    ChildTimeoutError,
    _callable_name,
    _deadline,
    _read_frame,
    _unpack_mm3d_error,
    _write_frame,
)


class ChildRunner:
    """One child process serving calls by name, with a time limit and a memory cap.

    ``memory_limit`` caps the child's data (bytes; None for no cap). ``time_limit`` is
    the default per-call limit in seconds (None for none). ``preload`` names modules the
    child imports once at start (see :func:`import_preloads`). With a ``fork_server`` children are forked by it where
    they fit (see :meth:`ForkServer.fits`), else started by exec. The child starts at
    the first call; :meth:`close` (or leaving a ``with`` block) ends it.
    """

    def __init__(
        self,
        *,
        memory_limit: int | None = DEFAULT_MEMORY_LIMIT,
        time_limit: float | None = None,
        preload: Sequence[str] = DEFAULT_PRELOAD,
        fork_server: ForkServer | None = None,
    ) -> None:
        self.memory_limit = memory_limit
        self.time_limit = time_limit
        self.preload = tuple(preload)
        self.fork_server = fork_server
        self._process: _Process | None = None
        self._to_child = -1
        self._from_child = -1
        self._stderr: io.BufferedRandom | None = None
        self._stderr_seen = 0
        self._lock = threading.Lock()
        #: What the child wrote to stderr (native libraries' diagnostics) during the
        #: last call, decoded leniently.
        self.last_stderr = ""
        #: Children started so far (a crash, timeout or memory exhaustion costs one).
        self.starts = 0
        #: How the last child started: ``"fork"`` or ``"exec"`` (None before the first).
        self.start_mode: str | None = None

    # -- lifetime -------------------------------------------------------------------
    def __enter__(self) -> ChildRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass

    @property
    def pid(self) -> int | None:
        """The running child's process id, or None when none is running."""
        return self._process.pid if self._process is not None else None

    def start(self) -> None:
        """Start the child now (otherwise the first call does)."""
        if self._process is not None and self._process.poll() is None:
            return
        self._discard()
        parent_read, child_write = os.pipe()
        child_read, parent_write = os.pipe()
        # Append mode: the child's writes land at the end whatever the parent reads.
        self._stderr = tempfile.TemporaryFile(mode="a+b")  # type: ignore[assignment]
        self._stderr_seen = 0
        try:
            forked = None
            if self.fork_server is not None:
                forked = self.fork_server.spawn(
                    (child_read, child_write, self._stderr.fileno()), self.memory_limit,
                    self.preload)
            self._process = forked if forked is not None else self._exec(child_read, child_write)
            self.start_mode = "exec" if forked is None else "fork"
        finally:
            os.close(child_read)
            os.close(child_write)
        self._to_child, self._from_child = parent_write, parent_read
        self.starts += 1
        try:
            ready = _read_frame(self._from_child, time.monotonic() + START_TIMEOUT)
        except TimeoutError:
            ready = None
        if ready != b"ready":
            self._collect_stderr()
            raise self._death("starting the child process")

    def _exec(self, child_read: int, child_write: int) -> subprocess.Popen[bytes]:
        env = dict(os.environ)
        package_parent = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = os.pathsep.join(
            [package_parent] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
        limit = "-" if self.memory_limit is None else str(int(self.memory_limit))
        return subprocess.Popen(
            [sys.executable, "-c", _CHILD_MAIN, str(child_read), str(child_write),
             limit, ",".join(self.preload)],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=self._stderr,
            pass_fds=(child_read, child_write), env=env, close_fds=True,
        )

    def close(self) -> None:
        """End the child (it exits when its input closes; killed if it does not)."""
        process = self._process
        if process is not None and process.poll() is None and self._to_child >= 0:
            try:
                os.close(self._to_child)
                self._to_child = -1
                process.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                pass
        self._discard()

    def _discard(self) -> None:
        process, self._process = self._process, None
        if process is not None:
            if process.poll() is None:
                process.kill()
            process.wait()
        for fd in (self._to_child, self._from_child):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._to_child = self._from_child = -1
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None

    # -- calls ----------------------------------------------------------------------
    def call(
        self,
        func: str | Callable[..., Any],
        *args: Any,
        time_limit: float | None = None,
        **kwargs: Any,
    ) -> Any:
        """Call ``func(*args, **kwargs)`` in the child and return its result.

        ``func`` is a module-level callable or its ``"module:qualname"``; arguments and
        result must pickle. ``time_limit`` (seconds) overrides the runner's default.
        An MM3DError raised by ``func`` is raised here; any other exception is raised
        with the child's traceback attached as a note. Raises :class:`ChildFailedError`
        when the child dies, exceeds the time limit or runs out of memory.
        """
        name = _callable_name(func)
        limit = self.time_limit if time_limit is None else time_limit
        request = pickle.dumps((name, args, kwargs), protocol=pickle.HIGHEST_PROTOCOL)
        with self._lock:
            self.start()
            self._send(request)
            kind, value = self._receive(name, limit, _deadline(limit))
        return self._outcome(name, kind, value)

    def call_each(
        self,
        func: str | Callable[..., Any],
        next_args: Callable[[], tuple[Any, ...] | None],
        *,
        time_limit: float | None = None,
    ) -> Generator[tuple[tuple[Any, ...], Any, BaseException | None], None, None]:
        """Call ``func(*args)`` for every ``args`` that ``next_args()`` gives until it
        gives None, yielding ``(args, result, None)`` or ``(args, None, error)`` in order
        (``error`` is what :meth:`call` would raise).

        The next call is sent while the child still works on the current one, so the
        child never waits for this process between calls; each call's time limit runs
        from when the child could start it. A call whose child died (crash, time limit,
        memory) costs only that call: the one queued behind it is sent to a fresh child.
        Arguments that pickle to more than :data:`QUEUE_AHEAD_MAX` bytes wait their turn.
        """
        name = _callable_name(func)
        limit = self.time_limit if time_limit is None else time_limit

        def request(args: tuple[Any, ...]) -> bytes:
            return pickle.dumps((name, args, {}), protocol=pickle.HIGHEST_PROTOCOL)

        with self._lock:
            current = next_args()
            #: Whether the live child has ``current``'s request (it runs it next).
            sent = False
            deadline: float | None = None
            try:
                while current is not None:
                    if not sent:  # the first call, or the one after a child died
                        try:
                            self.start()
                        except (ChildFailedError, OSError) as exc:
                            args, current = current, next_args()
                            yield args, None, exc
                            continue
                        deadline = _deadline(limit)
                        self._send(request(current))
                        sent = True
                    after = next_args()
                    ahead = request(after) if after is not None else b""
                    queued = bool(ahead) and len(ahead) <= QUEUE_AHEAD_MAX
                    if queued:
                        self._send(ahead)
                    result, error = None, None  # type: Any, BaseException | None
                    try:
                        kind, value = self._receive(name, limit, deadline)
                        deadline = _deadline(limit)  # the child goes on with ``after``
                    except Exception as exc:  # ChildFailedError mostly
                        error = exc
                    if error is None:
                        try:
                            result = self._outcome(name, kind, value)
                        except BaseException as exc:  # what func raised, in the child
                            error = exc
                    args, current = current, after
                    sent = queued and self._process is not None
                    if current is not None and not sent and self._process is not None:
                        deadline = _deadline(limit)  # too large to queue: sent now
                        self._send(ahead)
                        sent = True
                    yield args, result, error
            finally:
                if sent and current is not None:
                    # Interrupted or closed with a call sent: the child is converting
                    # what nobody will collect.
                    self._discard()

    def _send(self, request: bytes) -> None:
        try:
            _write_frame(self._to_child, request)
        except BrokenPipeError:
            pass  # the child is gone: reading says how
        except BaseException:
            self._discard()
            raise

    def _receive(self, name: str, limit: float | None, deadline: float | None
                 ) -> tuple[str, Any]:
        """The child's reply to the oldest call sent; a dead child is discarded and its
        death raised as a :class:`ChildFailedError`."""
        try:
            frame = _read_frame(self._from_child, deadline)
        except TimeoutError:
            self._collect_stderr()
            self._discard()
            raise ChildTimeoutError(
                f"{_short(name)} took longer than its time limit of {limit:g} s; "
                "stopped") from None
        except BaseException:  # interrupted mid-call: the child's state is unknown
            self._discard()
            raise
        self._collect_stderr()
        if frame is None:
            raise self._death(name)
        reply: tuple[str, Any] = pickle.loads(frame)
        if reply[0] == "memory":  # the child may be in no state to go on
            self._discard()
        return reply

    def _outcome(self, name: str, kind: str, value: Any) -> Any:
        if kind == "ok":
            return value
        if kind == "mm3d_error":
            raise _unpack_mm3d_error(value)
        if kind == "memory":
            raise ChildMemoryError(f"{_short(name)} ran out of memory{self._cap_text()}")
        exc, text = value
        exc.add_note(f"in the child process:\n{text}")
        raise exc

    def _cap_text(self) -> str:
        if self.memory_limit is None:
            return ""
        return f" (limit {self.memory_limit / (1 << 20):.0f} MiB)"

    def _death(self, name: str) -> ChildFailedError:
        process = self._process
        code = None
        if process is not None:
            try:
                code = process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                pass
        self._discard()
        if name == "starting the child process":
            name = "the child process"
        detail = _last_line(self.last_stderr)
        suffix = f" (last message: {detail})" if detail else ""
        if code is not None and code < 0:
            try:
                signame = signal.Signals(-code).name
            except ValueError:
                signame = f"signal {-code}"
            if "bad_alloc" in self.last_stderr or "MemoryError" in self.last_stderr:
                return ChildMemoryError(
                    f"{_short(name)} ran out of memory{self._cap_text()} ({signame})")
            return ChildCrashedError(f"{_short(name)} crashed ({signame}){suffix}")
        if "MemoryError" in self.last_stderr or "bad_alloc" in self.last_stderr:
            return ChildMemoryError(f"{_short(name)} ran out of memory{self._cap_text()}")
        return ChildCrashedError(f"{_short(name)} ended unexpectedly (exit code {code}){suffix}")

    def _collect_stderr(self) -> None:
        stream = self._stderr
        if stream is None:
            self.last_stderr = ""
            return
        size = os.fstat(stream.fileno()).st_size
        data = os.pread(stream.fileno(), max(0, size - self._stderr_seen), self._stderr_seen)
        self._stderr_seen += len(data)
        self.last_stderr = data.decode("utf-8", "replace")


def _short(name: str) -> str:
    return name.rpartition(":")[2] or name


def _last_line(text: str) -> str:
    lines = [line.strip() for line in text.strip().splitlines() if line.strip()]
    if not lines:
        return ""
    line = lines[-1][-_STDERR_TAIL:]
    return "".join(c if c.isprintable() else "?" for c in line)


_shared: ChildRunner | None = None
_shared_lock = threading.Lock()


def shared_runner() -> ChildRunner:
    """The process-wide runner the readers use (started on first use, ended at exit)."""
    global _shared
    with _shared_lock:
        if _shared is None:
            import atexit

            _shared = ChildRunner()
            atexit.register(_shared.close)
        return _shared


def run_isolated(
    func: str | Callable[..., Any], *args: Any, time_limit: float | None = None, **kwargs: Any
) -> Any:
    """``func(*args, **kwargs)`` in the shared child process (see :meth:`ChildRunner.call`)."""
    return shared_runner().call(func, *args, time_limit=time_limit, **kwargs)
