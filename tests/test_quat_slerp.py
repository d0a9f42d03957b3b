"""Players' slerp of many pairs at several fractions each, against the geodesic
a ⊗ (a⁻¹ ⊗ b)^s built from the relative rotation's axis and angle."""

from __future__ import annotations

import numpy as np

from mm3d2x.anim.rotations import quat_multiply, quat_slerp, quat_slerp_repeated


def geodesic(a: np.ndarray, b: np.ndarray, s: np.ndarray) -> np.ndarray:
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    b = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0.0, -b, b)
    rel = quat_multiply(a * np.array([-1.0, -1.0, -1.0, 1.0]), b)
    sin_half = np.linalg.norm(rel[..., :3], axis=-1, keepdims=True)
    half = np.arctan2(sin_half, rel[..., 3:])
    axis = np.divide(rel[..., :3], sin_half, out=np.zeros_like(rel[..., :3]),
                     where=sin_half > 0.0)
    part = np.concatenate([axis * np.sin(s[..., None] * half), np.cos(s[..., None] * half)],
                          axis=-1)
    return quat_multiply(a, part)


def test_slerp_of_pairs_at_their_fractions_follows_the_geodesic() -> None:
    rng = np.random.default_rng(7)
    a, b = rng.normal(size=(40, 6, 4)), rng.normal(size=(40, 6, 4))
    b[:8] = -a[:8] + rng.normal(scale=1e-3, size=(8, 6, 4))  # across the sign flip
    fractions = rng.uniform(0.0, 1.0, (40, 3))
    got = quat_slerp_repeated(a, b, fractions)
    pairs = (np.repeat(a, 3, axis=0), np.repeat(b, 3, axis=0))
    s = np.broadcast_to(fractions.reshape(-1, 1), (120, 6))
    want = geodesic(*pairs, s)
    same = np.minimum(np.abs(got - want).max(axis=-1), np.abs(got + want).max(axis=-1))
    assert same.max() < 1e-12
    assert np.array_equal(got, quat_slerp(*pairs, s))
