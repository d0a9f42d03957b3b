"""Shared test helpers: where the reference data lives, how external tools are
required, and the markers that keep the inner loop fast.

- Data in ../shared/ is part of the test set: a missing file there fails the test.
- A test that runs an external tool (the mm3d program, Blender, node with three.js or
  the glTF validator) is marked ``@pytest.mark.external`` and reaches the tool only
  through the helpers below: a missing tool skips locally and fails under CI=true,
  and a helper called from an unmarked test fails it, so the mark cannot be forgotten.
- A test that takes more than about a second is marked ``@pytest.mark.slow``.
  ``pytest -m "not external and not slow"`` is the inner loop.
"""

from __future__ import annotations

import importlib
import json
import os
import shutil
import struct
import subprocess
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from mm3d2x.report import Report
from mm3d2x.scene import Scene

ROOT = Path(__file__).resolve().parent.parent
SHARED = Path(os.environ.get("MM3D2X_SHARED", ROOT.parent / "shared"))
SHARED_SAMPLES = SHARED / "samples"
FOREIGN_SAMPLES = SHARED / "foreign-samples"
BUNDLED_SAMPLES = ROOT / "samples"
NODE_MODULES = ROOT / ".cache" / "node" / "node_modules"
BLENDER_NUMPY = ROOT / ".cache" / "blender-numpy"
IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")

# Property tests draw fresh examples locally but replay a fixed sequence in CI, so a
# submission never fails by chance (a failure found locally becomes an explicit case).
try:
    from hypothesis import settings as _hypothesis_settings

    _hypothesis_settings.register_profile("ci", derandomize=True, print_blob=True)
    if IN_CI:
        _hypothesis_settings.load_profile("ci")
except ImportError:  # hypothesis is in the dev extra
    pass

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
    """Skip when a tool or an optional extra is missing — except in CI, where it fails."""
    if condition:
        return
    if IN_CI:
        pytest.fail(f"required in CI but missing: {what}")
    pytest.skip(f"missing: {what}", allow_module_level=True)


def require_module(name: str, what: str) -> ModuleType:
    """Import an optional extra, or :func:`require` it (skip locally, fail in CI)."""
    try:
        return importlib.import_module(name)
    except ImportError:
        require(False, what)
        raise


def shared_file(path: Path) -> Path:
    """``path`` (a file under ../shared/), failing the test when it is missing."""
    if not path.is_file():
        pytest.fail(f"missing shared test data: {path}")
    return path


def shared_sample(folder: str) -> Path:
    """Path of a primary sample in ../shared/samples."""
    return shared_file(SHARED_SAMPLES / folder / SAMPLE_FILES[folder])


def foreign(name: str) -> Path:
    """A model from ../shared/foreign-samples (written by other tools)."""
    return shared_file(FOREIGN_SAMPLES / name)


def sample_export(folder: str, name: str) -> Path:
    """A reference export beside a sample (``.gz`` variants are accepted)."""
    base = SHARED_SAMPLES / folder
    for candidate in (base / name, base / (name + ".gz")):
        if candidate.is_file():
            return candidate
    return shared_file(base / name)


def read_glb(path: Path) -> tuple[dict[str, Any], bytes]:
    """(JSON chunk, BIN chunk) of a .glb, read by hand (independent of the package)."""
    data = path.read_bytes()
    assert data[:4] == b"glTF", path
    (length,) = struct.unpack_from("<I", data, 12)
    return json.loads(data[20:20 + length]), data[20 + length + 8:]


def read_mm3d_bytes(data: bytes) -> tuple[Scene, Report]:
    """An MM3D file's scene and report, decoded from bytes (no folder for textures)."""
    from mm3d2x.mm3d.read.reader import read_mm3d

    report = Report(file="<bytes>")
    return read_mm3d(data, report=report), report


def run_cli(*args: str, capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """``mm3d2x ARGS`` in this process: (exit code, stdout, stderr)."""
    from mm3d2x.cli import main

    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def read_text_maybe_gz(path: Path) -> str:
    import gzip

    data = path.read_bytes()
    if path.suffix == ".gz":
        data = gzip.decompress(data)
    return data.decode("utf-8", errors="replace")


# -- external tools ------------------------------------------------------------------

_running: list[pytest.Item] = []


def _while_running(item: pytest.Item):  # type: ignore[no-untyped-def]
    _running.append(item)
    try:
        return (yield)
    finally:
        _running.pop()


pytest_runtest_setup = pytest.hookimpl(wrapper=True)(_while_running)
pytest_runtest_call = pytest.hookimpl(wrapper=True)(_while_running)


def _external(what: str) -> None:
    """Fail an unmarked test that reaches for an external tool."""
    if _running and _running[-1].get_closest_marker("external") is None:
        pytest.fail(f"{_running[-1].nodeid} runs {what}: mark it @pytest.mark.external")


def mm3d_program() -> str:
    """Path of the Maverick Model 3D binary."""
    _external("the mm3d program")
    exe = shutil.which("mm3d")
    require(exe is not None, "the mm3d program (apt-get install mm3d)")
    return exe  # type: ignore[return-value]


def blender_program() -> str:
    """Path of Blender, with the numpy its Python needs for the pose script."""
    _external("Blender")
    exe = shutil.which("blender")
    require(exe is not None, "blender (apt-get install blender)")
    require((BLENDER_NUMPY / "numpy").is_dir(),
            f"numpy for Blender's Python in {BLENDER_NUMPY} (make tools)")
    return exe  # type: ignore[return-value]


def node_package(name: str) -> Path:
    """Folder of an npm package under .cache (three, gltf-validator, draco3d), with node."""
    _external(f"node and the npm package {name}")
    pkg = NODE_MODULES / name
    require(shutil.which("node") is not None, "node")
    require((pkg / "package.json").is_file(), f"the npm package {name} in {NODE_MODULES} "
            "(make tools)")
    return pkg


def gltf_validator_dir() -> Path:
    """Folder of the npm gltf-validator package."""
    return node_package("gltf-validator")


def three_pose(glb: Path, poses: list[tuple[int, float]], tmp: Path,
               timeout: float = 300) -> tuple[np.ndarray, np.ndarray]:
    """(rest (n, 3), poses (P, n, 3)): three.js's vertices of ``glb`` at each
    ``(animation, time)`` (tests/tools/three_pose.mjs)."""
    node_package("three")
    spec = tmp / "three-spec.json"
    spec.write_text(json.dumps({"poses": [{"animation": a, "time": t} for a, t in poses]}))
    out = tmp / "three.bin"
    proc = subprocess.run(["node", str(ROOT / "tests" / "tools" / "three_pose.mjs"),
                           str(NODE_MODULES), str(glb), str(out), str(spec)],
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0 and out.is_file(), proc.stdout[-2000:] + proc.stderr[-2000:]
    data = out.read_bytes()
    (length,) = struct.unpack_from("<I", data, 0)
    header = json.loads(data[4:4 + length])
    positions = np.frombuffer(data[4 + length:], dtype=np.float64)
    positions = positions.reshape(1 + header["pose_count"], header["vertex_count"], 3)
    return positions[0], positions[1:]


@pytest.fixture(params=sorted(SAMPLE_FILES))
def sample_path(request: pytest.FixtureRequest) -> Path:
    """Each primary shared sample in turn."""
    return shared_sample(request.param)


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
