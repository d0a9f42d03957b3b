"""Children forked by a :class:`~mm3d2x.isolation.ForkServer`: the same guarantees as
exec'd ones (memory cap, time limit, a crash costs one call and the child is replaced,
nothing of the parent's signal handlers or files leaks in), and the exec fallback where
forking is not safe or the inherited data would crowd the cap.

Whether this (pytest) process may fork depends on what earlier tests loaded, so each
check runs in a fresh interpreter, where forking is safe; the code asserts itself."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from batch_models import copy_sample, memory_hungry_file, random_bytes_file, slow_file

TESTS = Path(__file__).resolve().parent

PRELUDE = """
import os, signal, sys, threading, time
from mm3d2x.isolation import (ChildCrashedError, ChildMemoryError, ChildRunner,
                              ChildTimeoutError, ForkServer, fork_is_safe)
assert fork_is_safe()
"""


def fresh(code: str, *args: str) -> str:
    """Run ``code`` (after :data:`PRELUDE`) in a fresh interpreter; its stdout."""
    proc = subprocess.run([sys.executable, "-c", PRELUDE + textwrap.dedent(code), *args],
                          capture_output=True, text=True, timeout=300, cwd=TESTS)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout


def test_a_forked_child_serves_calls_and_is_the_servers_child() -> None:
    fresh("""
    with ForkServer.start() as server, ChildRunner(fork_server=server) as runner:
        pid = runner.call("os:getpid")
        assert runner.start_mode == "fork" and pid == runner.pid != os.getpid()
        assert runner.call("os:getppid") == server.pid
        assert {runner.call("os:getpid") for _ in range(5)} == {pid}
        scene, report = runner.call("mm3d2x.api:read", sys.argv[1])
        assert len(scene.triangles) > 0
    """, str(TESTS.parent.parent / "shared" / "samples" / "ms3d_bird" / "Bird.mm3d"))


def test_a_forked_child_runs_under_the_memory_cap() -> None:
    fresh("""
    import resource
    cap = 1 << 30
    with ForkServer.start() as server, ChildRunner(memory_limit=cap, fork_server=server) as r:
        assert r.call("resource:getrlimit", resource.RLIMIT_DATA)[0] == cap
        assert r.start_mode == "fork"
        first = r.pid
        try:
            r.call("builtins:bytearray", 2 << 30)
        except ChildMemoryError as exc:
            assert "out of memory" in str(exc) and exc.exit_code == 1
        else:
            raise AssertionError("2 GiB allocated under a 1 GiB cap")
        assert r.call("builtins:len", b"abc") == 3  # the child survived or was replaced
        assert r.start_mode == "fork"
    """)


def test_a_crash_in_a_forked_child_is_contained_and_the_child_replaced() -> None:
    fresh("""
    with ForkServer.start() as server, ChildRunner(memory_limit=None, fork_server=server) as r:
        first = r.call("os:getpid")
        try:
            r.call("ctypes:string_at", 0)
        except ChildCrashedError as exc:
            assert "SIGSEGV" in str(exc) and exc.exit_code == 1
        else:
            raise AssertionError("no crash")
        try:
            os.kill(first, 0)
        except ProcessLookupError:
            pass
        else:
            raise AssertionError("the crashed child is still there")
        second = r.call("os:getpid")
        assert second != first and r.starts == 2 and r.start_mode == "fork"
        try:
            r.call("os:abort")
        except ChildCrashedError as exc:
            assert "SIGABRT" in str(exc)
        assert r.call("os:getpid") not in (first, second)
    """)


@pytest.mark.slow
def test_the_time_limit_stops_a_forked_child() -> None:
    fresh("""
    with ForkServer.start() as server, \\
            ChildRunner(memory_limit=None, time_limit=0.5, fork_server=server) as r:
        first = r.call("os:getpid")
        started = time.monotonic()
        try:
            r.call("time:sleep", 30)
        except ChildTimeoutError as exc:
            assert "time limit of 0.5 s" in str(exc)
        else:
            raise AssertionError("no time limit")
        assert time.monotonic() - started < 10
        time.sleep(0.2)
        try:
            os.kill(first, 0)
        except ProcessLookupError:
            pass
        else:
            raise AssertionError("the stopped child is still there")
        assert r.call("time:sleep", 0.01, time_limit=5) is None and r.start_mode == "fork"
    """)


def test_a_forked_child_has_none_of_the_parents_handlers_or_files() -> None:
    fresh("""
    signal.signal(signal.SIGTERM, lambda *a: None)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    kept = open(sys.executable, "rb")  # an open file of the parent's
    with ForkServer.start() as server, ChildRunner(memory_limit=None, fork_server=server) as r:
        assert r.call("signal:getsignal", signal.SIGTERM) == signal.SIG_DFL
        assert r.call("signal:getsignal", signal.SIGINT) is signal.default_int_handler
        fds = set(r.call("os:listdir", "/proc/self/fd"))
        # stdin, stdout, stderr, the two pipes, and the one listdir opened
        assert len(fds) == 6, fds
        assert r.call("builtins:print", "from the child") is None
        assert "from the child" in r.last_stderr
    """)


def test_no_fork_where_it_is_not_safe_children_exec_instead() -> None:
    fresh("""
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()
    try:
        assert not fork_is_safe() and ForkServer.start() is None
        from mm3d2x.batch.pool import ProcessPoolExecutor
        pool = ProcessPoolExecutor(1)
        assert pool.fork_server is None
        pool.close()
    finally:
        stop.set()
        thread.join()
    import pxr.Usd  # OpenUSD's thread pool cannot be used in a forked child
    assert not fork_is_safe()
    """)


def test_a_cap_the_inherited_data_would_crowd_means_exec() -> None:
    fresh("""
    with ForkServer.start() as server:
        assert server.fits(None)
        with ChildRunner(memory_limit=1 << 40, fork_server=server) as r:
            r.call("os:getpid")
            assert r.start_mode == "fork"
        assert server.inherited is not None and server.inherited > 0
        tight = int(server.inherited * 3)  # more than a quarter of it already used
        assert not server.fits(tight)
        with ChildRunner(memory_limit=tight, fork_server=server) as r:
            assert r.call("os:getppid") == os.getpid() and r.start_mode == "exec"
    """)


def test_a_dead_fork_server_means_exec() -> None:
    fresh("""
    server = ForkServer.start()
    with ChildRunner(memory_limit=None, fork_server=server) as r:
        first = r.call("os:getpid")
        assert r.start_mode == "fork"
        os.kill(server.pid, signal.SIGKILL)
        os.waitpid(server.pid, 0)
        try:
            r.call("os:abort")
        except ChildCrashedError:
            pass
        assert r.call("os:getppid") == os.getpid() and r.start_mode == "exec"
    server.close()
    """)


@pytest.mark.slow
def test_a_batch_on_forked_workers_isolates_each_file(tmp_path: Path) -> None:
    src = tmp_path / "src"
    copy_sample("ms3d_bird", src / "good")
    copy_sample("md2_faerie", src / "good2")
    random_bytes_file(src / "bad" / "noise.mm3d")
    memory_hungry_file(src / "costly")
    slow = tmp_path / "slow"
    slow_file(slow / "a_slow.mm3d")
    copy_sample("ms3d_bird", slow / "b")
    out = fresh("""
    import json
    from mm3d2x.batch import convert_many
    from mm3d2x.batch.pool import ProcessPoolExecutor
    from mm3d2x.limits import Limits
    seen = {}
    for src, timeout in ((sys.argv[1], 60), (sys.argv[2], 1)):
        pool = ProcessPoolExecutor(2, timeout=timeout, max_memory=800 << 20)
        assert pool.fork_server is not None
        try:
            report = convert_many([src], sys.argv[3] + str(timeout), "glb", executor=pool,
                                  limits=Limits(max_image_pixels=400_000_000))
            assert {r.start_mode for r in pool._runners} == {"fork"}
        finally:
            pool.close()
        seen.update({r.name: [r.status, r.error and r.error["code"]] for r in report.inputs})
    print(json.dumps(seen))
    """, str(src), str(slow), str(tmp_path / "out"))
    import json

    assert json.loads(out.strip().splitlines()[-1]) == {
        "good/Bird.mm3d": ["converted", None], "good2/faerie.mm3d": ["converted", None],
        "bad/noise.mm3d": ["failed", "bad-magic"], "costly/hungry.mm3d": ["failed", "memory-limit"],
        "a_slow.mm3d": ["failed", "time-limit"], "b/Bird.mm3d": ["converted", None]}
    assert (tmp_path / "out60" / "good" / "Bird.glb").is_file()
    assert (tmp_path / "out1" / "b" / "Bird.glb").is_file()
