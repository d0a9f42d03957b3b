"""What a runner and its child say to each other: the frames on the pipes, errors
carried across, and the child's serving loop."""

from __future__ import annotations

import importlib
import os
import pickle
import select
import struct
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from typing import Any

from ..report import MM3DError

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
from mm3d2x.isolation.protocol import _serve
_serve(read_fd, write_fd, limit, [m for m in sys.argv[4].split(",") if m])
"""


