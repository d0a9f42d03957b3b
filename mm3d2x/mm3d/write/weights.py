"""Influence weights as MM3D can store them: whole percents in a signed byte (spec §2.16).

The program normalises an object's weights by their sum when it poses (§6.2, §6.4), so
only their ratios matter there. Rounding each weight to a percent loses those ratios
(0.625 : 0.375 → 63 : 38). So for every object whose weights mean nothing but ratios,
the integers are chosen by a search over a common scale: the largest weight becomes
``s`` for each ``s`` in 1..127 and the others ``round(s · w / w_max)``. The pick has the
least worst error of the normalised weights. Among picks that tie, the one whose sum is
closest to the weights' own percent sum wins. Plain percent rounding is kept wherever it
is as good as the best pick (so weights that were already whole percents are written
exactly as before).

Maximum error of a normalised weight, with ``k`` weights that count (k ≤ 4): the scale
127 alone gives at most ``(k − 1) / 254``, since the largest weight is exact, each other
is off by at most ½ and the sum is at least 127. The search never picks worse than that
or than percent rounding (up to :data:`TIE`). A ratio of whole numbers up to 127 (such
as 50 : 30 written to glTF as 0.625 : 0.375) comes back exactly.

Weights keep their absolute percent values (plain rounding) where the absolute value
matters: objects with a remainder influence (its weight is 1 − the others, §6.1), with a
negative weight (points and normals count those, vertices do not), or whose weights are
too small for the program to move them at all.
"""

from __future__ import annotations

import numpy as np

from ...scene import InfluenceKind

#: Largest weight a signed percent byte holds.
WEIGHT_MAX = 127
#: Vertex weights at or below this are ignored when the program skins (spec §6.2).
SKIN_THRESHOLD = 1e-5
#: Errors of normalised weights closer than this count as equal. Far below any genuine
#: difference of two ratios of whole numbers up to 127 (at least 1/508² ≈ 3.9e-6).
TIE = 1e-9

_SCALES = np.arange(1, WEIGHT_MAX + 1, dtype=np.float64)
_CHUNK = 2048  # objects per search step: (chunk, 127, 4) arrays of a few MB


def storable_weights(joints: np.ndarray, kinds: np.ndarray, weights: np.ndarray, *,
                     skinned: bool) -> np.ndarray:
    """(N, 4) weights whose percent rounding keeps each object's ratios best.

    ``skinned`` is true for vertices (weights ≤ 1e-5 do not count), false for points.
    Rows kept to plain rounding come back unchanged; searched rows as ``n / 100``.
    """
    w = np.asarray(weights, dtype=np.float64)
    out = w.copy()
    listed = np.asarray(joints) >= 0
    counted = np.where(listed, w, 0.0)
    with np.errstate(invalid="ignore"):
        plain = ((listed & (np.asarray(kinds) == int(InfluenceKind.REMAINDER))).any(axis=1)
                 | (listed & ~(w >= 0)).any(axis=1))  # a remainder, a negative or a NaN
    if skinned:
        counted = np.where(counted > SKIN_THRESHOLD, counted, 0.0)
    total = counted.sum(axis=1)
    ratio_only = ~plain & np.isfinite(total) & (total > (SKIN_THRESHOLD if skinned else 0.0))
    rows = np.flatnonzero(ratio_only)
    if rows.size == 0:
        return out
    target = counted[rows] / total[rows, None]
    percent = np.floor(np.where(listed[rows], w[rows], 0.0) * 100.0 + 0.5)
    percent_error = _ratio_error(percent, target)
    percent_error[(percent > WEIGHT_MAX).any(axis=1)] = np.inf
    loose = percent_error > TIE  # rows whose percents are not already exact
    if not loose.any():
        return out
    # Objects with equal weights are searched once (models share few distinct rows).
    keyed = np.column_stack([target[loose], 100.0 * total[rows[loose]]])
    unique, inverse = np.unique(keyed, axis=0, return_inverse=True)
    chosen, best = _search(unique[:, :-1], unique[:, -1])
    chosen, best = chosen[inverse.ravel()], best[inverse.ravel()]
    better = percent_error[loose] > best + TIE
    searched = rows[loose][better]
    out[searched] = np.where(listed[searched], chosen[better] / 100.0, 0.0)
    return out


def _ratio_error(counts: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(N,) worst difference of normalised ``counts`` from ``target`` (inf for sum 0)."""
    total = counts.sum(axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        err = np.abs(counts / total - target).max(axis=-1)
    return np.where(total[..., 0] > 0, err, np.inf)


def _search(target: np.ndarray, own_sum: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row of normalised ``target`` (U, 4): the best integers over all scales and
    the least error; ties go to the sum closest to ``own_sum``, then to the smaller
    scale."""
    relative = target / target.max(axis=1, keepdims=True)
    chosen = np.empty_like(target)
    best = np.empty(target.shape[0])
    for start in range(0, target.shape[0], _CHUNK):
        part = slice(start, start + _CHUNK)
        counts = np.floor(_SCALES[None, :, None] * relative[part, None, :] + 0.5)
        err = _ratio_error(counts, target[part, None, :])  # (C, S)
        least = err.min(axis=1)
        # Rounded, so that float noise in the weights' sum does not decide a tie.
        distance = np.round(np.abs(counts.sum(axis=2) - own_sum[part, None]), 6)
        pick = np.where(err <= least[:, None] + TIE, distance, np.inf).argmin(axis=1)
        at = np.arange(pick.size)
        chosen[part] = counts[at, pick]
        best[part] = least
    return chosen, best
