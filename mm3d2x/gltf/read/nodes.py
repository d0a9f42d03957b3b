"""Node transforms and animation sampling of a parsed glTF asset (glTF rules:
LINEAR lerp/slerp, STEP, CUBICSPLINE Hermite; clamped outside the input range)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ... import anim
from .document import GltfFile

_IDENTITY_Q = np.array([0.0, 0.0, 0.0, 1.0])


@dataclass
class NodeTRS:
    """Per node rest translation (N, 3), rotation (N, 4) and scale (N, 3)."""

    translation: np.ndarray
    rotation: np.ndarray
    scale: np.ndarray


def node_parents(doc: GltfFile) -> np.ndarray:
    """(N,) parent node of every node (-1 for roots)."""
    nodes = doc.items("nodes")
    parents = np.full(len(nodes), -1, dtype=np.int64)
    for i, node in enumerate(nodes):
        for c in node.get("children", []):
            if not (0 <= c < len(nodes)) or parents[c] != -1 or c == i:
                raise doc.error(f"node {c} has several parents or does not exist",
                                f"nodes[{i}]")
            parents[c] = i
    return parents


def node_order(parents: np.ndarray) -> np.ndarray:
    """Node indices with every parent before its children."""
    depth = np.zeros(parents.shape[0], dtype=np.int64)
    for _ in range(parents.shape[0]):
        has = parents >= 0
        new = np.where(has, depth[np.maximum(parents, 0)] + 1, 0)
        if np.array_equal(new, depth):
            break
        depth = new
    return np.argsort(depth, kind="stable")


def rest_trs(doc: GltfFile) -> NodeTRS:
    """Rest TRS of every node (a ``matrix`` is decomposed)."""
    nodes = doc.items("nodes")
    n = len(nodes)
    t = np.zeros((n, 3))
    r = np.tile(_IDENTITY_Q, (n, 1))
    s = np.ones((n, 3))
    for i, node in enumerate(nodes):
        if "matrix" in node:
            m = np.asarray(node["matrix"], np.float64).reshape(4, 4).T
            ti, qi, si = anim.decompose_matrix(m)
            t[i], r[i], s[i] = ti, qi, si
        else:
            t[i] = node.get("translation", [0, 0, 0])
            r[i] = node.get("rotation", [0, 0, 0, 1])
            s[i] = node.get("scale", [1, 1, 1])
    norm = np.linalg.norm(r, axis=1, keepdims=True)
    r = r / np.where(norm > 0, norm, 1.0)
    return NodeTRS(t, r, s)


def trs_matrices(t: np.ndarray, q: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(..., 4, 4) ``T · R · S``."""
    m = anim.compose_matrix(t, q)
    m[..., :3, :3] = m[..., :3, :3] * s[..., None, :]
    return m


def world_matrices(local: np.ndarray, parents: np.ndarray, order: np.ndarray) -> np.ndarray:
    """(…, N, 4, 4) world transforms from local ones (loop over nodes, vectorised
    over the leading axes)."""
    world = local.copy()
    for i in order:
        p = parents[i]
        if p >= 0:
            world[..., i, :, :] = world[..., p, :, :] @ local[..., i, :, :]
    return world


def sample_sampler(doc: GltfFile, sampler: dict, path: str, times: np.ndarray) -> np.ndarray:
    """Values of one animation sampler at ``times`` (n, k) following glTF rules."""
    t_in = np.asarray(doc.accessor(int(sampler["input"])), np.float64).reshape(-1)
    out = np.asarray(doc.accessor(int(sampler["output"])), np.float64)
    interp = sampler.get("interpolation", "LINEAR")
    n_keys = t_in.shape[0]
    out = out.reshape(n_keys * (3 if interp == "CUBICSPLINE" else 1), -1)
    if interp == "CUBICSPLINE":
        tri = out.reshape(n_keys, 3, -1)
        values, in_tan, out_tan = tri[:, 1], tri[:, 0], tri[:, 2]
    else:
        values = out.reshape(n_keys, -1)
    if n_keys == 1:
        return np.repeat(values[:1], times.shape[0], axis=0)
    tc = np.clip(times, t_in[0], t_in[-1])
    i = np.clip(np.searchsorted(t_in, tc, side="right") - 1, 0, n_keys - 2)
    span = t_in[i + 1] - t_in[i]
    s = np.where(span > 0, (tc - t_in[i]) / np.where(span > 0, span, 1.0), 0.0)
    if interp == "STEP":
        res = values[np.where(tc >= t_in[i + 1], i + 1, i)]
    elif interp == "CUBICSPLINE":
        s2, s3 = s * s, s * s * s
        d = span[:, None]
        res = ((2 * s3 - 3 * s2 + 1)[:, None] * values[i]
               + (s3 - 2 * s2 + s)[:, None] * d * out_tan[i]
               + (-2 * s3 + 3 * s2)[:, None] * values[i + 1]
               + (s3 - s2)[:, None] * d * in_tan[i + 1])
    elif path == "rotation":
        res = anim.quat_slerp(values[i], values[i + 1], s)
    else:
        res = values[i] + s[:, None] * (values[i + 1] - values[i])
    if path == "rotation":
        norm = np.linalg.norm(res, axis=1, keepdims=True)
        res = res / np.where(norm > 0, norm, 1.0)
    return res


def animation_duration(doc: GltfFile, animation: dict) -> float:
    """Largest input time of an animation's samplers."""
    ends = [float(np.max(doc.accessor(int(s["input"])))) for s in animation.get("samplers", [])
            if len(doc.accessor(int(s["input"])))]
    return max(ends, default=0.0)


def animated_trs(doc: GltfFile, animation: dict, rest: NodeTRS,
                 times: np.ndarray) -> tuple[NodeTRS, dict[int, np.ndarray], set[int]]:
    """Node TRS at each time (n, N, …), morph weights per animated node, and the nodes
    whose scale is animated."""
    n = times.shape[0]
    t = np.repeat(rest.translation[None], n, axis=0)
    r = np.repeat(rest.rotation[None], n, axis=0)
    s = np.repeat(rest.scale[None], n, axis=0)
    weights: dict[int, np.ndarray] = {}
    scaled: set[int] = set()
    samplers = animation.get("samplers", [])
    for ch in animation.get("channels", []):
        target = ch.get("target", {})
        node = target.get("node")
        if node is None or not (0 <= node < rest.translation.shape[0]):
            continue
        path = target.get("path")
        values = sample_sampler(doc, samplers[int(ch["sampler"])], path, times)
        if path == "translation":
            t[:, node] = values
        elif path == "rotation":
            r[:, node] = values
        elif path == "scale":
            s[:, node] = values
            scaled.add(int(node))
        elif path == "weights":
            weights[int(node)] = values
    return NodeTRS(t, r, s), weights, scaled
