"""Rules of the test suite itself: a missing tool or extra skips only through the
conftest helpers (which fail under CI=true), and the inner-loop markers are registered."""

from __future__ import annotations

import re
import tomllib

from conftest import ROOT

TESTS = ROOT / "tests"
#: Ways to skip that bypass conftest.require (and so would skip silently in CI too).
BYPASSES = re.compile(r"pytest\.importorskip|pytest\.skip\(|pytest\.mark\.skip(?:if)?\b")


def test_skips_go_through_the_conftest_helpers() -> None:
    offenders = [f"{path.relative_to(ROOT)}:{n}: {line.strip()}"
                 for path in sorted(TESTS.rglob("*.py")) if path.name != "conftest.py"
                 for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
                 if BYPASSES.search(line) and path.name != "test_suite_rules.py"]
    assert not offenders, "use conftest.require / require_module instead: " + "; ".join(offenders)


def test_inner_loop_markers_are_registered_and_strict() -> None:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    pytest_config = config["tool"]["pytest"]["ini_options"]
    names = {m.split(":")[0] for m in pytest_config["markers"]}
    assert {"external", "slow"} <= names
    assert "--strict-markers" in pytest_config["addopts"].split()
