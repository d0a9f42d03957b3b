"""Report entries for scene content glTF cannot express, or holds only in another form."""

from __future__ import annotations

import numpy as np

from ... import anim
from ...arrays import sorted_unique
from ...dropped import report_not_kept
from ...report import Report
from ...scene import Scene


def report_dropped(scene: Scene, report: Report) -> None:
    """Name what the scene holds that glTF cannot express (editor state and more)."""
    report_not_kept(scene, report, blending="glTF materials blend by alpha only")
    _report_unkept(scene, report)
    _report_approximations(scene, report)


def _report_unkept(scene: Scene, report: Report) -> None:
    """Scene content this writer leaves out (glTF could hold some with extensions)."""
    if scene.uv_animations:
        report.warn("uv-animation-dropped", f"{len(scene.uv_animations)} UV animation(s) "
                    "dropped: glTF animates texture transforms only through "
                    "KHR_animation_pointer, which this writer does not use")
    if rest_scale_turns(scene):
        report.warn("rest-scale-approximated", "joints with a non-uniform rest scale turn "
                    "in a clip; their node TRS holds rest · key only approximately")


def rest_scale_turns(scene: Scene) -> bool:
    """Whether a joint with a non-uniform rest scale has rotation keys."""
    turned = {i for c in scene.skeletal_clips for i, k in c.keys.items() if len(k.rotation)}
    if not turned:
        return False
    scales = [np.asarray(j.scale) for j in scene.joints]
    if len({(s.dtype, s.shape) for s in scales}) == 1 and scales[0].ndim == 1 and scales[0].size:
        # One isclose over all joints: what allclose per joint gives, in one call.
        stacked = np.stack(scales)
        odd = ~np.isclose(stacked, stacked[:, :1]).all(axis=1)
    else:
        odd = np.array([not np.allclose(s, s[0]) for s in scales], dtype=bool)
    return any(bool(odd[i]) for i in turned if 0 <= i < len(odd))


def _report_approximations(scene: Scene, report: Report) -> None:
    """Scene data glTF holds only in another form."""
    infl = scene.vertex_influences
    if scene.joints and len(infl) == scene.vertex_count and len(infl):
        used = infl.joints >= 0
        if np.any(infl.kinds[used] != 0):
            report.info("influence-kinds-dropped",
                        "influence kinds (automatic / remainder) are not kept: glTF stores "
                        "the resolved weights only")
        ignored = used & (infl.weights <= anim.WEIGHT_EPSILON)
        if ignored.any():
            report.info("influence-weight-negligible",
                        f"{int(ignored.sum())} influence(s) with weight <= "
                        f"{anim.WEIGHT_EPSILON:g} not written (skinning ignores them)")
        total = np.where(used, infl.weights, 0).sum(axis=1)
        if np.any(np.abs(total[used.any(axis=1)] - 1.0) > 1e-6):
            report.info("weights-normalised",
                        "vertex weights written normalised (MM3D normalises them when "
                        "skinning; the stored values are not kept)")
    if scene.groups:
        counts = _group_counts(scene)
        if np.any(counts > 1):
            report.info("group-overlap-written-once",
                        f"{int((counts > 1).sum())} triangle(s) in several groups: written "
                        "once, in the last group (as drawn)")
    if any(c.keys for c in scene.skeletal_clips):
        report.info("keys-baked",
                    "skeletal keys are written as per-frame samples (the sparse key lists "
                    "are not kept)")


def _group_counts(scene: Scene) -> np.ndarray:
    """How many groups list each triangle (each group counted once per triangle)."""
    count = scene.triangle_count
    lists = [np.asarray(g.triangles).ravel() for g in scene.groups]
    if not all(t.dtype.kind in "iu" for t in lists):
        counts = np.zeros(count, np.int64)
        for t in lists:
            np.add.at(counts, sorted_unique(t[(t >= 0) & (t < count)]), 1)
        return counts
    # Every group's distinct triangles at once, as distinct (group, triangle) pairs.
    tris = np.concatenate(lists).astype(np.int64)
    group = np.repeat(np.arange(len(lists), dtype=np.int64), [t.size for t in lists])
    valid = (tris >= 0) & (tris < count)
    pairs = sorted_unique(group[valid] * max(count, 1) + tris[valid])
    return np.bincount(pairs % max(count, 1), minlength=count).astype(np.int64)
