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

from .forking import FORK_MAX_SHARE_OF_CAP, ForkServer, fork_is_safe
from .protocol import (
    DEFAULT_MEMORY_LIMIT,
    DEFAULT_PRELOAD,
    QUEUE_AHEAD_MAX,
    START_TIMEOUT,
    ChildCrashedError,
    ChildFailedError,
    ChildMemoryError,
    ChildTimeoutError,
    import_preloads,
    in_child,
)
from .runner import ChildRunner, run_isolated, shared_runner

__all__ = [
    "DEFAULT_MEMORY_LIMIT", "DEFAULT_PRELOAD", "FORK_MAX_SHARE_OF_CAP", "QUEUE_AHEAD_MAX",
    "START_TIMEOUT", "ChildCrashedError", "ChildFailedError", "ChildMemoryError",
    "ChildRunner", "ChildTimeoutError", "ForkServer", "fork_is_safe", "import_preloads",
    "in_child", "run_isolated", "shared_runner",
]
