"""The child-process runner: results and errors come back, a crash, a hang or memory
exhaustion in the child is a clean MM3DError, and a dead child is replaced."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_sample

import mm3d2x
from mm3d2x.isolation import (
    ChildCrashedError,
    ChildFailedError,
    ChildMemoryError,
    ChildRunner,
    ChildTimeoutError,
)
from mm3d2x.report import BadMagicError, MM3DError


@pytest.fixture(scope="module")
def runner():  # type: ignore[no-untyped-def]
    with ChildRunner(memory_limit=1 << 30) as r:
        yield r


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_result_equals_the_same_call_in_process(runner: ChildRunner) -> None:
    path = shared_sample("ms3d_bird")
    scene, report = runner.call(mm3d2x.read, str(path))
    here, here_report = mm3d2x.read(path)
    assert np.array_equal(scene.positions, here.positions)
    assert [j.name for j in scene.joints] == [j.name for j in here.joints]
    assert report.codes() == here_report.codes()


def test_one_child_serves_many_calls(runner: ChildRunner) -> None:
    pids = {runner.call("os:getpid") for _ in range(5)}
    assert pids == {runner.pid} and runner.pid != os.getpid()


def test_mm3d_errors_come_back_with_their_class_and_place(runner: ChildRunner) -> None:
    data = b"NOT AN MM3D FILE" + bytes(40)
    with pytest.raises(BadMagicError) as here:
        mm3d2x.read(data)
    with pytest.raises(BadMagicError) as there:
        runner.call("mm3d2x.api:read", data)
    assert str(there.value) == str(here.value)
    assert (there.value.file, there.value.section, there.value.offset) == (
        here.value.file, here.value.section, here.value.offset)


def test_other_exceptions_come_back_with_the_child_traceback(runner: ChildRunner) -> None:
    with pytest.raises(ValueError) as info:
        runner.call("builtins:int", "not a number")
    assert any("in the child process" in note for note in info.value.__notes__)


def test_a_signal_in_the_child_is_a_clean_error_and_the_child_is_replaced() -> None:
    with ChildRunner(memory_limit=None) as runner:
        first = runner.call("os:getpid")
        with pytest.raises(ChildCrashedError) as info:
            runner.call("ctypes:string_at", 0)  # reads address 0: SIGSEGV
        assert isinstance(info.value, MM3DError) and info.value.exit_code == 1
        assert "SIGSEGV" in str(info.value)
        assert not _alive(first)
        second = runner.call("os:getpid")
        assert second != first and runner.starts == 2


def test_abort_in_native_code_names_the_signal() -> None:
    with ChildRunner(memory_limit=None) as runner, pytest.raises(ChildCrashedError, match="SIGABRT"):
        runner.call("os:abort")


@pytest.mark.slow
def test_the_time_limit_stops_a_hanging_call() -> None:
    with ChildRunner(memory_limit=None, time_limit=0.5) as runner:
        first = runner.call("os:getpid")
        started = time.monotonic()
        with pytest.raises(ChildTimeoutError, match="time limit of 0.5 s") as info:
            runner.call("time:sleep", 30)
        assert time.monotonic() - started < 10
        assert info.value.exit_code == 1 and isinstance(info.value, ChildFailedError)
        assert not _alive(first)
        assert runner.call("time:sleep", 0.01, time_limit=5) is None  # a fresh child


def test_memory_exhaustion_is_a_clean_error_under_the_cap() -> None:
    with ChildRunner(memory_limit=512 << 20) as runner:
        with pytest.raises(ChildMemoryError, match="out of memory") as info:
            runner.call("builtins:bytearray", 2 << 30)
        assert info.value.exit_code == 1
        assert runner.call("builtins:len", b"abc") == 3


def test_output_printed_by_the_child_does_not_break_the_protocol(runner: ChildRunner) -> None:
    assert runner.call("builtins:print", "hello from the child") is None
    assert "hello from the child" in runner.last_stderr
    assert runner.call("builtins:len", "abcd") == 4


def test_a_child_that_cannot_start_is_a_clean_error(tmp_path: Path) -> None:
    with ChildRunner(preload=("no_such_module_anywhere",)) as runner:
        with pytest.raises(ChildFailedError, match="no_such_module_anywhere"):
            runner.call("os:getpid")


def test_close_ends_the_child() -> None:
    runner = ChildRunner()
    pid = runner.call("os:getpid")
    runner.close()
    assert runner.pid is None and not _alive(pid)


def test_lambdas_are_refused_before_anything_runs(runner: ChildRunner) -> None:
    with pytest.raises(ValueError, match="module-level"):
        runner.call(lambda: 1)


def _feed(calls: list[tuple]):  # type: ignore[no-untyped-def,type-arg]
    pending = list(calls)
    return lambda: pending.pop(0) if pending else None


def test_call_each_keeps_order_and_one_child_and_errors_stay_with_their_call(
        runner: ChildRunner) -> None:
    bad = b"NOT AN MM3D FILE" + bytes(40)
    out = list(runner.call_each("builtins:len", _feed([("ab",), ("abc",), (5,), ("",)])))
    assert [args for args, _, _ in out] == [("ab",), ("abc",), (5,), ("",)]
    assert [result for _, result, _ in out] == [2, 3, None, 0]
    assert isinstance(out[2][2], TypeError) and out[0][2] is None
    read = list(runner.call_each("mm3d2x.api:read", _feed([(bad,)])))
    assert isinstance(read[0][2], BadMagicError)
    pids = [r for _, r, _ in runner.call_each("os:getpid", _feed([()] * 6))]
    assert set(pids) == {runner.pid}


def test_call_each_a_crash_costs_one_call_and_the_next_runs_in_a_fresh_child() -> None:
    with ChildRunner(memory_limit=None) as runner:
        first = runner.call("os:getpid")
        out = list(runner.call_each("ctypes:string_at", _feed([(0,), (b"ok",)])))
        assert isinstance(out[0][2], ChildCrashedError) and "SIGSEGV" in str(out[0][2])
        assert out[1][1:] == (b"ok", None) and not _alive(first) and runner.starts == 2


def test_call_each_memory_exhaustion_costs_one_call() -> None:
    with ChildRunner(memory_limit=512 << 20) as runner:
        out = list(runner.call_each("builtins:bytearray", _feed([(2 << 30,), (3,)])))
        assert isinstance(out[0][2], ChildMemoryError)
        assert out[1][1:] == (bytearray(3), None)


@pytest.mark.slow
def test_call_each_time_limit_is_per_call() -> None:
    with ChildRunner(memory_limit=None) as runner:
        calls = [(0.4,), (0.4,), (30,), (0.01,)]  # together over the limit, each within
        started = time.monotonic()
        out = list(runner.call_each("time:sleep", _feed(calls), time_limit=1.5))
        assert time.monotonic() - started < 15
        assert [type(e).__name__ if e else None for _, _, e in out] == [
            None, None, "ChildTimeoutError", None]
        assert runner.starts == 2


def test_call_each_large_arguments_wait_their_turn(runner: ChildRunner) -> None:
    big = b"x" * (4 << 20)  # more than a pipe holds
    out = list(runner.call_each("builtins:len", _feed([(big,), (big + b"y",), ("z",)])))
    assert [r for _, r, _ in out] == [len(big), len(big) + 1, 1]


def test_call_each_closed_early_leaves_no_stale_reply() -> None:
    with ChildRunner(memory_limit=None) as runner:
        calls = runner.call_each("time:sleep", _feed([(0.01,), (0.5,), (0.5,)]))
        next(calls)  # the second call is queued in the child now
        calls.close()
        assert runner.call("builtins:len", "abcd") == 4
        assert runner.call("builtins:len", "ab") == 2


def test_a_package_preload_imports_every_module_in_it() -> None:
    with ChildRunner(memory_limit=None, preload=("mm3d2x.anim.*",)) as runner:
        loaded = runner.call("mm3d2x.isolation.protocol:_loaded_modules", "mm3d2x.anim.")
    expected = {f"mm3d2x.anim.{p.stem}" for p in
                (Path(mm3d2x.__file__).parent / "anim").glob("*.py") if p.stem != "__init__"}
    assert expected and expected <= set(loaded)
