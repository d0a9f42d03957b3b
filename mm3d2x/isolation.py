"""Running untrusted work in a child process that can die without taking us with it.

Native parsers (OpenUSD's ``.usdc`` reader, UsdSkel's queries) can crash on hostile
bytes, and any reader can be asked to take more time or memory than a user will give.
:class:`ChildRunner` keeps one child Python process that imports the package once and
then serves calls one at a time::

    with ChildRunner(memory_limit=2 << 30) as runner:
        scene, report = runner.call("mm3d2x.api:read", "model.usdc", time_limit=60)

Results and :class:`~mm3d2x.report.MM3DError` subclasses raised in the child come
back as if the call had run here. A child that is killed by a signal, exceeds the time
limit or runs out of memory becomes a :class:`ChildFailedError` (exit code 1, the
message saying what happened); the dead child is replaced by a fresh one on the next
call. A runner serves one call at a time; for N parallel workers use N runners.

The memory cap is the child's ``RLIMIT_DATA`` (its heap and private mappings, which
is what decoding allocates; address-space reservations by thread stacks do not count).

A child starts by exec (a fresh interpreter that imports ``preload``), or, given a
:class:`ForkServer`, by fork: the server is forked from this process while it is
single-threaded, imports ``preload`` once and forks each child in milliseconds. A forked
child inherits the server's data, which counts against its cap as an exec'd child's
interpreter and imports do; a server holding more than a quarter of the cap (or a parent
where fork is not safe: other threads running, non-Linux) leaves the children to exec.
"""

from __future__ import annotations

import gc
import importlib
import io
import os
import pickle
import select
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Generator, Sequence
from pathlib import Path
from typing import Any, NoReturn, Protocol

from .report import MM3DError

#: Default memory cap of a child (bytes of heap / private data).
DEFAULT_MEMORY_LIMIT = 4 << 30
#: Seconds a child may take to start and import its modules.
START_TIMEOUT = 120.0
#: Modules a child imports before its first call, so each call pays for them once.
DEFAULT_PRELOAD: tuple[str, ...] = ("mm3d2x.api",)

#: Largest request :meth:`ChildRunner.call_each` queues in a busy child (more could
#: fill the pipe and block this process past the running call's time limit).
QUEUE_AHEAD_MAX = 16 << 10

_HEADER = struct.Struct("!Q")
_STDERR_TAIL = 2000


class ChildFailedError(MM3DError):
    """The child process did not return: killed by a signal, too slow or out of memory."""

    code = "worker-lost"


class ChildCrashedError(ChildFailedError):
    """The child process was killed by a signal (a crash in native code, typically)."""

    code = "worker-crashed"


class ChildTimeoutError(ChildFailedError):
    """The call took longer than its time limit; the child was killed."""

    code = "time-limit"


class ChildMemoryError(ChildFailedError):
    """The child ran out of memory under its cap."""

    code = "memory-limit"


def _callable_name(func: str | Callable[..., Any]) -> str:
    if isinstance(func, str):
        if ":" not in func:
            raise ValueError(f"callable name must be 'module:qualname', not {func!r}")
        return func
    module, qualname = getattr(func, "__module__", None), getattr(func, "__qualname__", "")
    if not module or "<" in qualname:
        raise ValueError(f"{func!r} is not a module-level callable a child can import")
    return f"{module}:{qualname}"


def _resolve(name: str) -> Callable[..., Any]:
    module_name, _, qualname = name.partition(":")
    obj: Any = importlib.import_module(module_name)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    return obj  # type: ignore[no-any-return]


def _pack_error(exc: BaseException) -> tuple[str, Any]:
    """An exception as something pickle can carry across, its traceback as a note."""
    if isinstance(exc, MM3DError):
        state = (type(exc).__module__, type(exc).__qualname__,
                 exc.reason, exc.file, exc.section, exc.offset)
        return "mm3d_error", state
    if isinstance(exc, MemoryError):
        return "memory", None
    text = "".join(traceback.format_exception(exc))
    try:
        pickle.dumps(exc)
        return "exception", (exc, text)
    except Exception:
        return "exception", (RuntimeError(f"{type(exc).__name__}: {exc}"), text)


def _unpack_mm3d_error(state: tuple[str, str, str, str | None, str | None, int | None]) -> MM3DError:
    module, qualname, reason, file, section, offset = state
    try:
        cls = _resolve(f"{module}:{qualname}")
        if not (isinstance(cls, type) and issubclass(cls, MM3DError)):
            cls = MM3DError
    except Exception:
        cls = MM3DError
    try:
        err = cls.__new__(cls)
        MM3DError.__init__(err, reason, file=file, section=section, offset=offset)
    except Exception:
        err = MM3DError(reason, file=file, section=section, offset=offset)
    return err


def _deadline(limit: float | None) -> float | None:
    return None if limit is None else time.monotonic() + limit


def _read_exact(fd: int, size: int, deadline: float | None) -> bytes | None:
    """``size`` bytes from ``fd``; None at end of file; TimeoutError past ``deadline``."""
    chunks: list[bytes] = []
    left = size
    while left:
        if deadline is not None:
            wait = deadline - time.monotonic()
            if wait <= 0:
                raise TimeoutError
            ready, _, _ = select.select([fd], [], [], wait)
            if not ready:
                raise TimeoutError
        chunk = os.read(fd, min(left, 1 << 20))
        if not chunk:
            return None
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def _write_frame(fd: int, payload: bytes) -> None:
    data = memoryview(_HEADER.pack(len(payload)) + payload)
    while data:
        written = os.write(fd, data)
        data = data[written:]


def _read_frame(fd: int, deadline: float | None) -> bytes | None:
    head = _read_exact(fd, _HEADER.size, deadline)
    if head is None:
        return None
    (size,) = _HEADER.unpack(head)
    return _read_exact(fd, size, deadline)


_in_child = False


def in_child() -> bool:
    """Whether this process is a runner's child (a process of its own, for one call at
    a time: what it measures or resets about itself concerns nobody else)."""
    return _in_child


def import_preloads(names: Sequence[str]) -> None:
    """Import each of ``names``: a module, or ``package.*`` (the package and every
    module in it)."""
    for name in names:
        if name.endswith(".*"):
            import pkgutil

            package = importlib.import_module(name[:-2])
            for info in pkgutil.walk_packages(getattr(package, "__path__", []),
                                              package.__name__ + "."):
                importlib.import_module(info.name)
        else:
            importlib.import_module(name)


def _loaded_modules(prefix: str) -> list[str]:
    """The imported modules whose names start with ``prefix`` (what a child has)."""
    return sorted(name for name in sys.modules if name.startswith(prefix))


def _serve(read_fd: int, write_fd: int, memory_limit: int | None, preload: Sequence[str]) -> None:
    """The child's loop: apply the cap, import, then answer requests until end of input."""
    global _in_child
    _in_child = True
    if memory_limit is not None:
        import resource

        _, hard = resource.getrlimit(resource.RLIMIT_DATA)
        soft = memory_limit if hard == resource.RLIM_INFINITY else min(memory_limit, hard)
        resource.setrlimit(resource.RLIMIT_DATA, (soft, hard))
    import_preloads(preload)
    _write_frame(write_fd, b"ready")
    while True:
        frame = _read_frame(read_fd, None)
        if frame is None:
            return
        try:
            name, args, kwargs = pickle.loads(frame)
            reply: tuple[str, Any] = ("ok", _resolve(name)(*args, **kwargs))
            payload = pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL)
        except BaseException as exc:  # everything goes back to the parent
            payload = pickle.dumps(_pack_error(exc), protocol=pickle.HIGHEST_PROTOCOL)
        sys.stdout.flush()
        sys.stderr.flush()
        _write_frame(write_fd, payload)


_CHILD_MAIN = """
import os, sys
read_fd, write_fd = int(sys.argv[1]), int(sys.argv[2])
devnull = os.open(os.devnull, os.O_RDONLY)
os.dup2(devnull, 0)
os.dup2(2, 1)  # anything printed goes to the captured stderr, not the protocol
limit = None if sys.argv[3] == "-" else int(sys.argv[3])
from mm3d2x.isolation import _serve
_serve(read_fd, write_fd, limit, [m for m in sys.argv[4].split(",") if m])
"""


# -- starting children by fork ---------------------------------------------------------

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


def _data_bytes() -> int | None:
    """This process's data (``VmData``: what ``RLIMIT_DATA`` counts), in bytes."""
    try:
        with open("/proc/self/status", "rb") as f:
            for line in f:
                if line.startswith(b"VmData:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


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
        package_parent = str(Path(__file__).resolve().parent.parent)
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
            try:
                _write_frame(self._to_child, request)
            except BrokenPipeError:
                pass  # the child is gone: reading says how
            except BaseException:
                self._discard()
                raise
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
