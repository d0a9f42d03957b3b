"""``--quantize`` and ``--compress draco|meshopt`` outputs: valid, decodable by
independent decoders, and posed like the program within the quantisation error.

Every sample with clips is converted each way. The Khronos validator checks each file
(it cannot look inside Draco or meshopt data); Draco files are decoded by Google's own
decoder (npm draco3d, through tests/tools/draco_decode.mjs) into plain accessors;
three.js (KHR_mesh_quantization is core to its loader, EXT_meshopt_compression goes
through its own MeshoptDecoder) poses the result at every frame of every clip, and
each vertex — matched to its model vertex by the file's own vertex-id attribute — is
held to the program's pose (:func:`mm3d2x.anim.vertex_positions`) within the float32
tolerance of test_consumers plus the largest move the encoding's quantisation can
make, worked out here from the model's own extent (meshopt itself is lossless).
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from conftest import (
    NODE_MODULES,
    ROOT,
    gltf_validator_dir,
    node_package,
    read_glb,
    require,
    shared_sample,
    three_pose,
)

import mm3d2x
from mm3d2x import anim
from mm3d2x.gltf.read.document import parse_gltf
from mm3d2x.scene import FrameClip

pytestmark = pytest.mark.external

TOOLS = ROOT / "tests" / "tools"
CLIP_SAMPLES = ["cal3d_cally", "md2_faerie", "md3_teleporter", "mm3d_model_equal_test",
                "ms3d_bird"]
MODES: dict[str, dict[str, object]] = {
    "quantize": {"quantize": True},
    "draco": {"compress": "draco"},
    "meshopt": {"compress": "meshopt"},
    "quantize-meshopt": {"quantize": True, "compress": "meshopt"},
}
#: Extensions each mode's files require.
REQUIRED = {"quantize": ["KHR_mesh_quantization"], "draco": ["KHR_draco_mesh_compression"],
            "meshopt": ["EXT_meshopt_compression"],
            "quantize-meshopt": ["KHR_mesh_quantization", "EXT_meshopt_compression"]}
#: float32 storage and three.js's float32 maths (as in test_consumers), × diagonal.
FRAME_TOLERANCE = 1e-5


def _need(mode: str) -> None:
    node_package("three")
    if "meshopt" in mode:
        require(importlib.util.find_spec("meshopt") is not None,
                "meshopt (the meshopt extra: pip install -e '.[meshopt]')")
    if mode == "draco":
        require(importlib.util.find_spec("DracoPy") is not None,
                "DracoPy (the draco extra: pip install -e '.[draco]')")
        node_package("draco3d")


def _model_vertices(path: Path) -> np.ndarray:
    """The model vertex of every glTF vertex, primitives in order (three.js's order for
    a mesh of several primitives), from the file's _MM3D_VERTEX attribute (meshopt
    views decoded by the reader's decoder: this only pairs vertices up)."""
    doc = parse_gltf(path, None)
    ids = []
    for mesh in doc.items("meshes"):
        for prim in mesh["primitives"]:
            pairs = doc.accessor(prim["attributes"]["_MM3D_VERTEX"]).astype(np.int64)
            ids.append(pairs[:, 0] + (pairs[:, 1] << 16))
    return np.concatenate(ids)


def draco_decode(glb: Path, out: Path) -> dict:
    """Decode a Draco .glb with npm draco3d into a plain one; the decoder's summary."""
    proc = subprocess.run(["node", str(TOOLS / "draco_decode.mjs"), str(NODE_MODULES),
                           str(glb), str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and out.is_file(), proc.stdout[-2000:] + proc.stderr[-2000:]
    summary: dict = json.loads(proc.stdout.strip().splitlines()[-1])
    return summary


def _extent_and_half(scene: mm3d2x.Scene) -> tuple[float, float]:
    """Largest box extent and largest half-extent about the box centre, over the rest
    pose and every frame of every frame clip (what the quantisation grid covers)."""
    points = [np.asarray(scene.positions, np.float64)]
    points += [np.asarray(c.positions, np.float64).reshape(-1, 3)
               for _cid, c in scene.clips() if isinstance(c, FrameClip)]
    p = np.concatenate(points)
    lo, hi = p.min(axis=0), p.max(axis=0)
    return float((hi - lo).max()), float(((hi - lo) / 2).max())


def quantisation_bound(scene: mm3d2x.Scene, mode: str) -> float:
    """Largest distance the encoding may move a vertex: half a grid step on each axis.
    --quantize: 32767 steps over the largest half-extent (signed 16-bit grid);
    draco: 2^16 − 1 steps over the largest extent (Draco's 16-bit positions; its
    per-primitive box is never larger than the model's); meshopt alone: lossless."""
    extent, half = _extent_and_half(scene)
    if mode == "meshopt":
        return 0.0
    step = half / 32767 if mode.startswith("quantize") else extent / 65535
    return 0.5 * step * float(np.sqrt(3.0)) * (1 + 1e-6)


@dataclass
class Converted:
    folder: str
    mode: str
    scene: mm3d2x.Scene
    glb: Path
    plain: Path  # what consumers load (the draco3d-decoded file for draco)


@pytest.fixture(scope="module", params=[(f, m) for f in CLIP_SAMPLES for m in MODES],
                ids=lambda p: f"{p[0]}-{p[1]}")
def converted(request: pytest.FixtureRequest,
              tmp_path_factory: pytest.TempPathFactory) -> Converted:
    folder, mode = request.param
    _need(mode)
    src = shared_sample(folder)
    tmp = tmp_path_factory.mktemp(f"{folder}-{mode}")
    glb = tmp / f"{folder}.glb"
    mm3d2x.convert(src, glb, **MODES[mode])
    scene, _ = mm3d2x.read(src)
    plain = glb
    if mode == "draco":
        plain = tmp / f"{folder}.decoded.glb"
        summary = draco_decode(glb, plain)
        doc, _ = read_glb(glb)
        prims = sum(len(m["primitives"]) for m in doc["meshes"])
        assert summary["primitives"] == prims  # every primitive was compressed
    return Converted(folder, mode, scene, glb, plain)


def test_compressed_outputs_are_valid(converted: Converted) -> None:
    validator = gltf_validator_dir()
    files = [converted.glb] + ([converted.plain] if converted.plain != converted.glb else [])
    proc = subprocess.run(["node", str(TOOLS / "gltf_validate.mjs"), str(validator),
                           *map(str, files)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    for line in proc.stdout.strip().splitlines():
        result = json.loads(line)
        bad = [m for m in result["messages"] if m["severity"] <= 1]
        assert result["errors"] == 0 and result["warnings"] == 0, (result["file"], bad[:5])
    doc, _ = read_glb(converted.glb)
    assert doc["extensionsRequired"] == REQUIRED[converted.mode]


def test_three_poses_compressed_output_within_the_quantisation(converted: Converted,
                                                               tmp_path: Path) -> None:
    scene = converted.scene
    doc, _binary = read_glb(converted.plain)
    index_of = {a["extras"]["clip_id"]: i for i, a in enumerate(doc.get("animations", []))}
    requests, expected = [], []
    for clip_id, clip in scene.clips():
        fps = anim.clip_fps(clip)
        for f in range(int(clip.frame_count)):
            requests.append((index_of[clip_id], f / fps))
            expected.append(anim.vertex_positions(scene, clip_id, f / fps))
    rest, poses = three_pose(converted.plain, requests, tmp_path)
    model = _model_vertices(converted.plain)
    assert model.shape[0] == rest.shape[0]
    diagonal = anim.rest_bbox_diagonal(scene)
    bound = quantisation_bound(scene, converted.mode)
    limit = FRAME_TOLERANCE * diagonal + bound
    rest_error = np.linalg.norm(rest - np.asarray(scene.positions)[model], axis=1).max()
    error = np.linalg.norm(poses - np.stack(expected)[:, model], axis=2).max(axis=1)
    print(f"\n{converted.folder} {converted.mode}: {len(requests)} frames; max error / "
          f"diagonal: rest {rest_error / diagonal:.2e}, frames {error.max() / diagonal:.2e} "
          f"(bound {bound / diagonal:.2e}); {converted.glb.stat().st_size} bytes")
    assert rest_error <= limit
    assert error.max() <= limit, np.argsort(error)[-5:]


def test_reader_reads_compressed_output_back(converted: Converted) -> None:
    back, report = mm3d2x.read(converted.glb)
    assert not [e for e in report if e.code == "extensions-ignored"]  # all interpreted
    scene = converted.scene
    assert back.vertex_count == scene.vertex_count
    bound = quantisation_bound(scene, converted.mode)
    gap = np.linalg.norm(np.asarray(back.positions) - np.asarray(scene.positions), axis=1)
    assert gap.max() <= bound + FRAME_TOLERANCE * anim.rest_bbox_diagonal(scene)
    assert [c for c, _ in back.clips()] == [c for c, _ in scene.clips()]
