"""Starting children by fork: a server forked from the parent while it is
single-threaded imports once and forks each child in milliseconds."""

from __future__ import annotations

import gc
import os
import pickle
import signal
import socket
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Sequence
from typing import Any, NoReturn, Protocol

from .protocol import DEFAULT_PRELOAD, START_TIMEOUT, _serve, import_preloads

#: Share of a child's memory cap its inherited data may take for it to be forked.
FORK_MAX_SHARE_OF_CAP = 0.25
_FORK_MESSAGE = 1 << 16


class _Process(Protocol):
    """What a runner needs of its child: a :class:`subprocess.Popen` or a forked one."""

    pid: int

    def poll(self) -> int | None: ...

    def wait(self, timeout: float | None = None) -> int: ...

    def kill(self) -> None: ...


def _openblas_threads() -> int:
    """Threads OpenBLAS (loaded with numpy) keeps besides the caller; it stops them
    itself around a fork, so they do not make forking unsafe."""
    if "numpy" not in sys.modules:
        return 0
    for var in ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS"):
        value = os.environ.get(var, "").strip()
        if value:
            try:
                return max(0, int(value.split(",")[0]) - 1)
            except ValueError:
                return 0
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    return max(0, cpus - 1)


def fork_is_safe() -> bool:
    """Whether this process can fork a child that then runs Python safely: Linux, the
    main thread the only Python thread, no native threads but OpenBLAS's, and OpenUSD
    (whose thread pool a forked child cannot use) not loaded."""
    if not sys.platform.startswith("linux") or not hasattr(os, "fork"):
        return False
    if threading.active_count() != 1 or threading.current_thread() is not threading.main_thread():
        return False
    if "pxr" in sys.modules:
        return False
    try:
        native = len(os.listdir("/proc/self/task"))
    except OSError:
        return False
    return native <= 1 + _openblas_threads()


def status_bytes(field: str) -> int | None:
    """A size this process's ``/proc/self/status`` gives (``VmData``: what
    ``RLIMIT_DATA`` counts; ``VmHWM``: the resident high-water mark), in bytes; None
    where it cannot be read (not Linux)."""
    key = field.encode() + b":"
    try:
        with open("/proc/self/status", "rb") as f:
            for line in f:
                if line.startswith(key):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _data_bytes() -> int | None:
    return status_bytes("VmData")


def _close_fds_except(keep: set[int]) -> None:
    try:
        fds: Sequence[int] = [int(name) for name in os.listdir("/proc/self/fd")]
    except OSError:
        fds = range(os.sysconf("SC_OPEN_MAX"))
    for fd in fds:
        if fd not in keep:
            try:
                os.close(fd)
            except OSError:
                pass


def _reset_signals(sigint: Any) -> None:
    """Handlers of the parent (Python ones, the wakeup fd, the mask) do not apply here."""
    for signum in signal.valid_signals():
        try:
            if callable(signal.getsignal(signum)):
                signal.signal(signum, signal.SIG_DFL)
        except (OSError, ValueError):
            pass
    signal.signal(signal.SIGINT, sigint)
    signal.set_wakeup_fd(-1)
    signal.pthread_sigmask(signal.SIG_SETMASK, ())


def _fork_child(fds: list[int], memory_limit: int | None, preload: Sequence[str]) -> int:
    """In the server: fork a child serving on ``fds`` (request, reply, stderr)."""
    read_fd, write_fd, stderr_fd = fds
    pid = os.fork()
    if pid:
        return pid
    code = 1
    try:
        # As an exec'd interpreter would be: Ctrl-C is KeyboardInterrupt, stdin empty,
        # stdout and stderr into the runner's capture file.
        _reset_signals(signal.default_int_handler)
        os.dup2(stderr_fd, 2)
        os.dup2(2, 1)
        _close_fds_except({0, 1, 2, read_fd, write_fd})
        _serve(read_fd, write_fd, memory_limit, preload)
        code = 0
    except BaseException:
        traceback.print_exc()
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


def _reap(pid: int, timeout: float | None) -> int | None:
    """In the server: ``pid``'s exit code as :class:`subprocess.Popen` gives it
    (negative: the signal), waiting up to ``timeout``; None while it still runs."""
    deadline = None if timeout is None else time.monotonic() + timeout
    delay = 0.0005
    while True:
        try:
            done, status = os.waitpid(pid, os.WNOHANG)
        except ChildProcessError:
            return 1
        if done:
            return os.waitstatus_to_exitcode(status)
        if deadline is not None and time.monotonic() >= deadline:
            return None
        time.sleep(delay)
        delay = min(delay * 2, 0.02)


def _fork_server_main(sock: socket.socket, preload: Sequence[str]) -> NoReturn:
    """The server's loop: import, then fork children and report their ends on request
    until the parent closes the socket (or dies)."""
    # Everything inherited is left to reference counting: a collection would write to
    # every object, copying the whole inherited heap into this process and its children.
    gc.freeze()
    code = 1
    try:
        _reset_signals(signal.SIG_IGN)  # Ctrl-C is for the parent and the children
        devnull = os.open(os.devnull, os.O_RDWR)
        for fd in (0, 1, 2):
            os.dup2(devnull, fd)
        _close_fds_except({0, 1, 2, sock.fileno()})
        try:
            import_preloads(preload)
        except BaseException as exc:
            sock.send(pickle.dumps(("failed", f"{type(exc).__name__}: {exc}")))
            raise
        gc.freeze()  # and what the imports made: the children share these pages too
        sock.send(pickle.dumps(("ready", _data_bytes())))
        while True:
            try:
                message, fds, _flags, _addr = socket.recv_fds(sock, _FORK_MESSAGE, 3)
            except OSError:
                break
            if not message:
                break
            request = pickle.loads(message)
            reply: tuple[Any, ...]
            try:
                if request[0] == "spawn":
                    reply = ("pid", _fork_child(fds, request[1], request[2]))
                elif request[0] == "reap":
                    reply = ("status", _reap(request[1], request[2]))
                else:
                    reply = ("ok", None)
            except Exception as exc:
                reply = ("error", f"{type(exc).__name__}: {exc}")
            finally:
                for fd in fds:
                    os.close(fd)
            sock.send(pickle.dumps(reply))
        code = 0
    finally:
        os._exit(code)


class ForkServer:
    """A process forked from this one (while it is single-threaded: see
    :func:`fork_is_safe`) that imports ``preload`` once and then forks children for
    :class:`ChildRunner` on request, in milliseconds instead of an interpreter's start.

    Create it with :meth:`start` (None where fork is not safe); any thread may then ask
    it for children. :meth:`close` ends it (children it forked keep running until their
    runners close them).
    """

    def __init__(self, preload: Sequence[str] = DEFAULT_PRELOAD) -> None:
        if not fork_is_safe():
            raise RuntimeError("forking is not safe in this process")
        self.preload = tuple(preload)
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        for stream in (sys.stdout, sys.stderr):  # or the server would repeat their buffers
            try:
                stream.flush()
            except (AttributeError, OSError, ValueError):
                pass
        pid = os.fork()
        if pid == 0:
            try:
                ours.close()
                _fork_server_main(theirs, self.preload)
            finally:
                os._exit(1)
        theirs.close()
        self.pid = pid
        self._sock: socket.socket | None = ours
        self._lock = threading.Lock()
        self._ready = False
        #: The server's data once it is ready (each child starts with as much).
        self.inherited: int | None = None
        #: Why the server is of no use (children then start by exec), or None.
        self.broken: str | None = None

    @classmethod
    def start(cls, preload: Sequence[str] = DEFAULT_PRELOAD) -> ForkServer | None:
        """A server, or None where fork is not safe or fails."""
        if not fork_is_safe():
            return None
        try:
            return cls(preload)
        except OSError:
            return None

    def _receive(self, timeout: float) -> Any:
        assert self._sock is not None
        self._sock.settimeout(timeout)
        data = self._sock.recv(_FORK_MESSAGE)
        if not data:
            raise OSError("the fork server ended")
        return pickle.loads(data)

    def _request(self, message: tuple[Any, ...], fds: Sequence[int] = (),
                 timeout: float = START_TIMEOUT) -> Any:
        """Send ``message`` (with ``fds``) and return the reply; OSError when the
        server is gone or broken."""
        with self._lock:
            if self.broken is not None or self._sock is None:
                raise OSError(self.broken or "the fork server is closed")
            try:
                if not self._ready:
                    kind, value = self._receive(START_TIMEOUT)
                    if kind != "ready":
                        raise OSError(f"the fork server could not start: {value}")
                    self._ready, self.inherited = True, value
                socket.send_fds(self._sock, [pickle.dumps(message)], list(fds))
                kind, value = self._receive(timeout)
            except (OSError, pickle.UnpicklingError, ValueError) as exc:
                self.broken = str(exc) or type(exc).__name__
                raise OSError(self.broken) from exc
        if kind == "error":
            raise OSError(value)
        return value

    def fits(self, memory_limit: int | None) -> bool:
        """Whether a child under ``memory_limit`` may be forked (what it inherits is at
        most a quarter of it); waits for the server to be ready."""
        if memory_limit is None:
            return True
        try:
            self._request(("ping",))
        except OSError:
            return False
        return self.inherited is not None and \
            self.inherited <= FORK_MAX_SHARE_OF_CAP * memory_limit

    def spawn(self, fds: tuple[int, int, int], memory_limit: int | None,
              preload: Sequence[str]) -> _Process | None:
        """A child serving requests on ``fds`` (its request and reply pipes, its stderr
        file) under ``memory_limit``; None when it cannot be forked (the caller then
        starts one by exec)."""
        if not self.fits(memory_limit):
            return None
        try:
            extra = tuple(m for m in preload if m not in self.preload)  # the rest it has
            pid = self._request(("spawn", memory_limit, extra), fds)
        except OSError:
            return None
        return _ForkedProcess(self, int(pid))

    def reap(self, pid: int, timeout: float | None) -> int | None:
        """The exit code of child ``pid`` once it ended (None if it still runs after
        ``timeout``); with the server gone, the child is killed and counted as such."""
        try:
            return self._request(("reap", pid, timeout),  # type: ignore[no-any-return]
                                 timeout=START_TIMEOUT if timeout is None else timeout + 30)
        except OSError:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
            return -signal.SIGKILL

    def close(self) -> None:
        """End the server (it exits when its socket closes)."""
        sock, self._sock = self._sock, None
        if sock is not None:
            sock.close()
            try:
                _, status = os.waitpid(self.pid, 0)
            except ChildProcessError:
                pass

    def __enter__(self) -> ForkServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            if self._sock is not None and os.getpid() != self.pid:
                self.close()
        except Exception:
            pass


class _ForkedProcess:
    """A child forked by a :class:`ForkServer`, with the :class:`subprocess.Popen`
    calls a runner uses (the server, its parent, collects its exit status)."""

    def __init__(self, server: ForkServer, pid: int) -> None:
        self.server = server
        self.pid = pid
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is None and not self._running():
            self.returncode = self.server.reap(self.pid, 0.0)
        return self.returncode

    def _running(self) -> bool:
        """Whether the child still runs, from its state in /proc (no round trip to
        the server); False when that cannot be read (the server then says)."""
        try:
            with open(f"/proc/{self.pid}/stat", "rb") as f:
                state = f.read().rpartition(b")")[2].split()[0]
        except (OSError, IndexError):
            return False
        return state not in (b"Z", b"X")

    def wait(self, timeout: float | None = None) -> int:
        if self.returncode is None:
            code = self.server.reap(self.pid, timeout)
            if code is None:
                raise subprocess.TimeoutExpired(f"child {self.pid}", timeout or 0.0)
            self.returncode = code
        return self.returncode

    def kill(self) -> None:
        if self.returncode is None:  # not reaped yet, so the pid is still this child's
            try:
                os.kill(self.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


