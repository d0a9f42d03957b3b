"""Shared test fixtures: where the reference samples live, and how external tools
are required (a missing tool skips locally but fails under CI=true)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED = Path(os.environ.get("MM3D2X_SHARED", ROOT.parent / "shared"))
SHARED_SAMPLES = SHARED / "samples"
FOREIGN_SAMPLES = SHARED / "foreign-samples"
BUNDLED_SAMPLES = ROOT / "samples"
TEST_DATA = ROOT / "tests" / "data"
NODE_MODULES = ROOT / ".cache" / "node" / "node_modules"
IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")

#: Every primary sample: folder name → .mm3d file name.
SAMPLE_FILES = {
    "cal3d_cally": "cally.mm3d",
    "md2_faerie": "faerie.mm3d",
    "md3_teleporter": "teleporter.mm3d",
    "mm3d_model_equal_test": "model_equal_test.mm3d",
    "mm3d_model_hidden_test": "model_hidden_test.mm3d",
    "ms3d_bird": "Bird.mm3d",
    "obj_spider": "spider.mm3d",
}


def require(condition: bool, what: str) -> None:
    """Skip when a tool or data set is missing — except in CI, where it fails."""
    if condition:
        return
    if IN_CI:
        pytest.fail(f"required in CI but missing: {what}")
    pytest.skip(f"missing: {what}")


def shared_sample(folder: str) -> Path:
    """Path of a primary sample in ../shared/samples (fails in CI when absent)."""
    path = SHARED_SAMPLES / folder / SAMPLE_FILES[folder]
    require(path.is_file(), str(path))
    return path


def foreign(name: str) -> Path:
    """A model from ../shared/foreign-samples (written by other tools)."""
    path = FOREIGN_SAMPLES / name
    require(path.is_file(), str(path))
    return path


def sample_export(folder: str, name: str) -> Path:
    """A reference export beside a sample (``.gz`` variants are accepted)."""
    base = SHARED_SAMPLES / folder
    for candidate in (base / name, base / (name + ".gz")):
        if candidate.is_file():
            return candidate
    require(False, str(base / name))
    raise AssertionError  # unreachable


def read_text_maybe_gz(path: Path) -> str:
    import gzip

    data = path.read_bytes()
    if path.suffix == ".gz":
        data = gzip.decompress(data)
    return data.decode("utf-8", errors="replace")


def mm3d_program() -> str:
    """Path of the Maverick Model 3D binary (required in CI)."""
    exe = shutil.which("mm3d")
    require(exe is not None, "the mm3d program (apt-get install mm3d)")
    return exe  # type: ignore[return-value]


def gltf_validator_dir() -> Path:
    """Folder of the npm gltf-validator package (required in CI)."""
    pkg = NODE_MODULES / "gltf-validator"
    require((pkg / "package.json").is_file() and shutil.which("node") is not None,
            "node and the npm package gltf-validator (make tools)")
    return pkg


@pytest.fixture(params=sorted(SAMPLE_FILES))
def sample_path(request: pytest.FixtureRequest) -> Path:
    """Each primary shared sample in turn."""
    return shared_sample(request.param)


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    require(SHARED_SAMPLES.is_dir(), str(SHARED_SAMPLES))
    return SHARED


@pytest.fixture(autouse=True)
def code_violations(monkeypatch: pytest.MonkeyPatch):  # type: ignore[no-untyped-def]
    """Fail any test during which the package emits a report code that
    mm3d2x/codes.py does not declare, or emits one with another severity.

    Collected and failed after the test, so library code that catches exceptions
    cannot hide a violation."""
    from mm3d2x.codes import REGISTRY
    from mm3d2x.report import Report

    found: list[str] = []
    record = Report.add

    def checked(self: Report, severity: str, code: str, message: str, **where: object) -> None:
        declared = REGISTRY.get(code)
        if declared is None:
            found.append(f"report code {code!r} is not declared in mm3d2x/codes.py")
        elif declared.severity != severity:
            found.append(f"report code {code!r} emitted as {severity}, declared "
                         f"{declared.severity}")
        record(self, severity, code, message, **where)  # type: ignore[arg-type]

    monkeypatch.setattr(Report, "add", checked)
    yield found
    if found:
        pytest.fail("; ".join(found))
