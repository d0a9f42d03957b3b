"""Every input format × every output format through the one conversion layer: the six
files this project writes from two samples are converted to every format, at scale 1
and 2.5, with all clips and with one selected. The result is scaled exactly once, holds
the selected clips, and poses like the original MM3D model at every frame of each kept
clip (the input as read, posed by the one evaluator, times the scale, is the reference)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import shared_sample

import mm3d2x
from mm3d2x import anim
from mm3d2x.scene import Scene

FORMATS = (".mm3d", ".glb", ".gltf", ".usda", ".usdc", ".usdz")
#: Sample folder → the one clip selected in the "one clip" runs.
MODELS = {"mm3d_model_equal_test": "frame:rotate", "ms3d_bird": "skeletal:Keyframe"}
SCALES = (1.0, 2.5)
#: Pose agreement, relative to the model size.
POSE_TOLERANCE = 1e-6

pytestmark = pytest.mark.slow


def _size(scene: Scene) -> float:
    return float(np.ptp(np.asarray(scene.positions, np.float64), axis=0).max())


def _bbox(positions: np.ndarray) -> np.ndarray:
    p = np.asarray(positions, np.float64)
    return np.stack([p.min(axis=0), p.max(axis=0)])


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Scene, dict[str, Path]]]:
    """Per model: the original scene and the six files this project writes from it."""
    out = {}
    for folder in MODELS:
        scene, _ = mm3d2x.read(shared_sample(folder))
        d = tmp_path_factory.mktemp(folder)
        files = {}
        for ext in FORMATS:
            mm3d2x.write(scene, d / f"source{ext}")
            files[ext] = d / f"source{ext}"
        out[folder] = (scene, files)
    return out


def _cases() -> list:  # type: ignore[type-arg]
    cases = []
    for folder in sorted(MODELS):
        for source_ext in FORMATS:
            for out_ext in FORMATS:
                for scale in SCALES:
                    for selected in (False, True):
                        cases.append(pytest.param(
                            folder, source_ext, out_ext, scale, selected,
                            id=f"{folder}-{source_ext[1:]}-{out_ext[1:]}-x{scale:g}-"
                               f"{'one' if selected else 'all'}"))
    return cases


@pytest.mark.parametrize("folder, source_ext, out_ext, scale, selected", _cases())
def test_every_path_scales_once_selects_and_poses_alike(
        written: dict[str, tuple[Scene, dict[str, Path]]], folder: str, source_ext: str,
        out_ext: str, scale: float, selected: bool, tmp_path: Path) -> None:
    _, files = written[folder]
    # The reference: the input file as read, posed by the one evaluator.
    original, _ = mm3d2x.read(files[source_ext])
    size = _size(original)
    selector = MODELS[folder]
    expected = ([original.find_clip(selector)[1]] if selected
                else [c for _, c in original.clips()])
    options = {"scale": scale} | ({"clips": [selector]} if selected else {})
    out = tmp_path / f"out{out_ext}"
    report = mm3d2x.convert(files[source_ext], out, **options)
    assert not [e for e in report if e.code == "option-not-applicable"]
    back, _ = mm3d2x.read(out)
    assert np.allclose(_bbox(back.positions), scale * _bbox(original.positions),
                       rtol=0, atol=POSE_TOLERANCE * size * scale)
    assert [(c.kind, c.name) for _, c in back.clips()] == [(c.kind, c.name) for c in expected]
    worst = 0.0
    for clip in expected:
        kept = back.find_clip(f"{clip.kind}:{clip.name}")[1]
        for frame in range(int(clip.frame_count)):
            t = frame / float(clip.fps)
            want = scale * np.asarray(anim.vertex_positions(original, clip, t), np.float64)
            got = np.asarray(anim.vertex_positions(back, kept, t), np.float64)
            worst = max(worst, float(np.abs(got - want).max(initial=0.0)) / (size * scale))
    assert worst <= POSE_TOLERANCE, f"worst pose difference {worst:.2e} of the model size"
