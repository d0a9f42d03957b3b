"""The batch on a Dask ``LocalCluster`` (loopback only, 2 workers): the same bytes as a
local run, a worker killed mid-batch costs nothing, shipping mode gives the same bytes
as the shared file system."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest
from batch_models import copy_sample, png, textured_file
from conftest import require_module

import mm3d2x
from mm3d2x.batch import InputReport, convert_many
from mm3d2x.batch.manifest import MANIFEST_NAME
from mm3d2x.batch.ship import bundle_for

distributed = require_module("distributed", "the dask extra (make install)")
pytestmark = pytest.mark.slow

SAMPLES = ("ms3d_bird", "md2_faerie", "md3_teleporter", "cal3d_cally")
FORMATS = "glb,gltf,usdz"


#: No test here may run longer than this: a hung cluster ends the run with tracebacks.
TEST_BOUND_SECONDS = 300


@pytest.fixture(autouse=True)
def bounded_in_time():  # type: ignore[no-untyped-def]
    import faulthandler

    faulthandler.dump_traceback_later(TEST_BOUND_SECONDS, exit=True)
    yield
    faulthandler.cancel_dump_traceback_later()


@pytest.fixture(scope="module")
def cluster():  # type: ignore[no-untyped-def]
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                  silence_logs=40) as local:
        with distributed.Client(local, timeout=60) as client:
            yield local, client


@pytest.fixture(scope="module")
def library(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("dask-library")
    for folder in SAMPLES:
        copy_sample(folder, root / folder)
    return root


@pytest.fixture(scope="module")
def reference(library: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    """The same batch in this process, one file after another."""
    out = tmp_path_factory.mktemp("reference")
    report = convert_many([library], out, FORMATS, executor="inline")
    assert report.exit_code == 0
    return tree(out)


def tree(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name != MANIFEST_NAME}


def test_local_cluster_converts_the_samples(cluster, library: Path,  # type: ignore[no-untyped-def]
                                            reference: dict[str, bytes], tmp_path: Path) -> None:
    _local, client = cluster
    report = convert_many([library], tmp_path / "out", FORMATS, executor=client)
    assert report.exit_code == 0, [r.reason for r in report.failed]
    assert len(report.converted) == len(SAMPLES)
    assert tree(tmp_path / "out") == reference
    # The per-file limits run each task in a child of its Dask worker.
    limited = convert_many([library], tmp_path / "limited", "glb", executor=client,
                           timeout=60, max_memory=2 << 30)
    assert limited.exit_code == 0
    assert all((tmp_path / "limited" / r.outputs["glb"]).read_bytes()
               == reference[r.outputs["glb"]] for r in limited.inputs)


def test_killing_a_worker_mid_batch(cluster, library: Path,  # type: ignore[no-untyped-def]
                                    reference: dict[str, bytes], tmp_path: Path) -> None:
    _local, client = cluster
    pids = client.run(os.getpid)
    killed: list[int] = []

    def kill_one_worker(item: InputReport) -> None:
        if not killed:
            victim = sorted(pids.values())[0]
            os.kill(victim, signal.SIGKILL)
            killed.append(victim)

    out = tmp_path / "out"
    report = convert_many([library], out, FORMATS, executor=client, progress=kill_one_worker)
    assert killed
    assert report.exit_code == 0, [r.reason for r in report.failed]
    assert sorted(r.status for r in report.inputs) == ["converted"] * len(SAMPLES)
    assert tree(out) == reference  # each output once, right bytes, nothing else
    assert [p for p in out.rglob(".*") if p.name != MANIFEST_NAME] == []
    client.wait_for_workers(2, timeout=60)


def test_shipping_gives_the_same_bytes_as_the_shared_file_system(
        cluster, library: Path, reference: dict[str, bytes],  # type: ignore[no-untyped-def]
        tmp_path: Path) -> None:
    _local, client = cluster
    report = convert_many([library], tmp_path / "out", FORMATS, executor=client, ship=True)
    assert report.exit_code == 0, [r.reason for r in report.failed]
    assert tree(tmp_path / "out") == reference
    # The manifest knows the shipped textures: a second shipped run skips everything.
    again = convert_many([library], tmp_path / "out", FORMATS, executor=client, ship=True)
    assert [r.status for r in again.inputs] == ["skipped"] * len(SAMPLES)


def test_bundles_carry_only_files_the_model_may_read(tmp_path: Path) -> None:
    inside = png(tmp_path / "model" / "tex" / "skin.png", (2, 2), (1, 2, 3, 255))
    model = textured_file(tmp_path / "model" / "m.mm3d", inside)
    bundle, carried = bundle_for(model, {"texture_dir": []})
    assert sorted(bundle.files) == ["m.mm3d", "tex/skin.png"]
    assert bundle.files["tex/skin.png"] == inside.read_bytes()
    assert list(carried) == [str(inside.resolve())]

    outside = png(tmp_path / "elsewhere" / "secret.png", (2, 2), (9, 9, 9, 255))
    stray = textured_file(tmp_path / "model" / "stray.mm3d", outside)
    scene, _ = mm3d2x.read(stray)
    assert scene.textures[0].path == ".\\..\\elsewhere\\secret.png"  # the program's form
    bundle, carried = bundle_for(stray, {"texture_dir": []})
    assert sorted(bundle.files) == ["stray.mm3d"] and carried == {}
    # Unless a texture folder allows it: then it travels under that folder's stand-in.
    bundle, _ = bundle_for(stray, {"texture_dir": [str(outside.parent)]})
    assert bundle.files.get("_texture_dirs/0/secret.png") == outside.read_bytes()
    assert bundle.texture_dirs == ("_texture_dirs/0",)


def test_bundles_of_gltf_and_usd_inputs_carry_their_side_files(tmp_path: Path) -> None:
    bird = copy_sample("ms3d_bird", tmp_path / "src")
    gltf = tmp_path / "as-gltf" / "bird.gltf"
    gltf.parent.mkdir()
    mm3d2x.convert(bird, gltf)
    side = sorted(p.relative_to(gltf.parent).as_posix() for p in gltf.parent.rglob("*")
                  if p.is_file() and p != gltf)
    bundle, carried = bundle_for(gltf, {"texture_dir": []})
    assert sorted(bundle.files) == sorted(["bird.gltf", *side])
    assert any(name.endswith(".bin") for name in side) and len(carried) == len(side)

    usda = tmp_path / "as-usda" / "bird.usda"
    usda.parent.mkdir()
    mm3d2x.convert(bird, usda)
    side = sorted(p.relative_to(usda.parent).as_posix() for p in usda.parent.rglob("*")
                  if p.is_file() and p != usda)
    assert side, "the usda output has its texture beside it"
    bundle, _ = bundle_for(usda, {"texture_dir": []})
    assert sorted(bundle.files) == sorted(["bird.usda", *side])
