"""Influence weights written as MM3D percent bytes keep the ratios the program poses by
(spec §2.16, §6.2): float weights come back within the bound the scale search proves,
ratios of whole numbers come back exactly, and whole percents stay as they were."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mm3d2x.mm3d.read.reader import read_mm3d
from mm3d2x.mm3d.write.writer import write_mm3d
from mm3d2x.scene import Influences, Joint, Scene

#: Float noise allowed on top of the proven bounds.
EPS = 1e-9


def _scene(weights: np.ndarray) -> Scene:
    """One vertex per row of ``weights``, influenced by joints 0..3 in slot order
    (a zero weight leaves its slot empty)."""
    n = weights.shape[0]
    scene = Scene(positions=np.zeros((n, 3)), triangles=np.zeros((0, 3), np.int64))
    scene.joints = [Joint(f"j{i}", parent=i - 1) for i in range(4)]
    infl = Influences.empty(n)
    infl.joints[:] = np.where(weights > 0, np.arange(4), -1)
    infl.weights[:] = weights
    scene.vertex_influences = infl
    return scene


def _written(weights: np.ndarray, tmp_path: Path) -> np.ndarray:
    """The weights as the file holds them (read back, per joint 0..3)."""
    write_mm3d(_scene(weights), tmp_path / "w.mm3d")
    back = read_mm3d(tmp_path / "w.mm3d").vertex_influences
    out = np.zeros(weights.shape)
    rows, slots = np.nonzero(back.joints >= 0)
    out[rows, back.joints[rows, slots]] = back.weights[rows, slots]
    return out


def _normalised(w: np.ndarray) -> np.ndarray:
    return w / w.sum(axis=1, keepdims=True)


def _random_weights(rng: np.random.Generator, n: int) -> np.ndarray:
    """Normalised float weights with 1 to 4 influences per vertex."""
    w = rng.dirichlet(np.ones(4), size=n)
    w[np.arange(4)[None, :] >= rng.integers(1, 5, size=(n, 1))] = 0.0
    return _normalised(w)


def test_float_weights_keep_their_ratios_within_the_proven_bound(tmp_path: Path) -> None:
    weights = _random_weights(np.random.default_rng(11), 3000)
    error = np.abs(_normalised(_written(weights, tmp_path)) - weights).max(axis=1)
    # Scale 127 alone: largest weight exact, k − 1 others off by ≤ ½ each, sum ≥ 127.
    k = (weights > 0).sum(axis=1)
    assert (error <= (k - 1) / 254 + EPS).all()
    # Never worse than rounding each weight to a percent (what was written before).
    percent = np.floor(weights * 100 + 0.5)
    percent_error = np.abs(_normalised(percent) - weights).max(axis=1)
    assert (error <= percent_error + EPS).all()
    assert error.mean() < percent_error.mean() / 4


def test_two_weights_get_the_best_pair_of_bytes(tmp_path: Path) -> None:
    # Independent reference: every pair of bytes (a, b), 0 ≤ b ≤ a ≤ 127, a ≥ 1.
    rng = np.random.default_rng(5)
    first = rng.uniform(0.5, 1.0, 400)
    weights = np.column_stack([first, 1 - first, np.zeros((400, 2))])
    a, b = np.meshgrid(np.arange(1, 128), np.arange(0, 128), indexing="ij")
    a, b = a[b <= a], b[b <= a]
    best = np.abs(a[None, :] / (a + b)[None, :] - first[:, None]).min(axis=1)
    error = np.abs(_normalised(_written(weights, tmp_path)) - weights).max(axis=1)
    assert np.allclose(error, best, rtol=0, atol=EPS)


def test_ratios_of_whole_numbers_come_back_exactly(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    stored = rng.integers(1, 128, size=(2000, 4)).astype(np.float64)
    stored[np.arange(4)[None, :] >= rng.integers(1, 5, size=(2000, 1))] = 0
    stored[0, :2] = [50, 30]  # 0.625 : 0.375 in a glTF file
    # As glTF and USD hold them: normalised, in float32.
    weights = _normalised(stored).astype(np.float32).astype(np.float64)
    back = np.rint(_written(weights, tmp_path) * 100)
    # Same ratio: a_i · b_j == a_j · b_i for every pair of joints.
    assert (stored[:, :, None] * back[:, None, :] == stored[:, None, :] * back[:, :, None]).all()
    assert back[0].tolist() == [60, 36, 0, 0]  # 5 : 3, sum 96 (104 ties; the smaller wins)


def test_whole_percents_and_absolute_weights_are_written_as_before(tmp_path: Path) -> None:
    weights = np.array([[0.6, 0, 0, 0], [0.3, 0.7, 0, 0], [0.61, 0.38, 0, 0],
                        [1.0, 4e-6, 0, 0], [5e-6, 0, 0, 0]])
    back = np.rint(_written(weights, tmp_path) * 100)
    # Sums other than 100 stay; a weight the program ignores (≤ 1e-5) stays 0, and a
    # vertex that only has such weights stays at rest instead of being scaled up.
    assert back.tolist() == [[60, 0, 0, 0], [30, 70, 0, 0], [61, 38, 0, 0],
                             [100, 0, 0, 0], [0, 0, 0, 0]]
