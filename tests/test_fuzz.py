"""Fuzzing every reader in CI: a fixed seed and a fixed number of cases per format
(deterministic, about a minute), 0 tracebacks, 0 signals, 0 hangs. ``make fuzz`` runs
long random campaigns (fuzz/campaign.py, and fuzz/atheris_readers.py for
coverage-guided ones). Every finding becomes a regression input in tests/data/fuzz."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from conftest import ROOT

import mm3d2x
from mm3d2x.cli import main
from mm3d2x.isolation import ChildFailedError

sys.path.insert(0, str(ROOT / "fuzz"))

from campaign import FINDINGS, FORMATS, campaign  # noqa: E402

#: CI's campaign: fixed, so a submission never fails by chance.
CI_SEED = 20261215
CI_CASES = 120


@pytest.mark.slow
def test_fixed_campaign_finds_nothing() -> None:
    results = campaign(CI_SEED, CI_CASES)
    assert set(results) == set(FORMATS)
    for fmt, counts in results.items():
        assert sum(counts.values()) == CI_CASES
        assert {k: counts[k] for k in FINDINGS} == dict.fromkeys(FINDINGS, 0), (fmt, counts)
        assert counts["ok"] > 0 and counts["error"] > 0, (fmt, counts)  # the mutations bite


REGRESSIONS = sorted((ROOT / "tests" / "data" / "fuzz").glob("*.bin"))


@pytest.mark.parametrize("path", REGRESSIONS, ids=[p.name for p in REGRESSIONS])
def test_fuzz_findings_are_clean_errors(path: Path, tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    """Each input a campaign found: ``*-signal`` ones crashed OpenUSD's native reader
    (SIGSEGV reading a primvar's value) and, read in the child process, cost exit 1 and
    a message, never the converter; ``*-traceback`` ones raised an uncaught exception
    and are now a clean format error."""
    fmt = "." + path.name.split("-")[0]
    with pytest.raises(mm3d2x.MM3DError) as info:
        mm3d2x.read(path.read_bytes(), format=fmt)
    if path.stem.endswith("-signal"):
        assert isinstance(info.value, ChildFailedError) and "SIGSEGV" in str(info.value)
    else:
        assert not isinstance(info.value, ChildFailedError)
    model = tmp_path / ("m" + fmt)
    model.write_bytes(path.read_bytes())
    assert main([str(model), str(tmp_path / "o.glb")]) == 1
    assert "Traceback" not in capsys.readouterr().err
    assert not (tmp_path / "o.glb").exists()


def test_regression_inputs_exist() -> None:
    assert len(REGRESSIONS) >= 4
