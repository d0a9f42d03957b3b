"""glTF animations → skeletal clips (joint keys relative to rest, resampled per frame)
and frame clips (morph weights evaluated per frame), with point poses."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ... import anim, limits
from ...scene import FrameClip, SkeletalClip
from ..write.animation import CLIP_KIND
from .context import ReadContext
from .geometry import Geometry
from .nodes import animated_trs, animation_duration, trs_matrices, world_matrices
from .skeleton import Points, Rig


@dataclass(frozen=True)
class Clips:
    """The scene's clips, each kind in the order of the glTF animations."""

    skeletal: list[SkeletalClip]
    frame: list[FrameClip]


def read_clips(ctx: ReadContext, rig: Rig, geometry: Geometry, points: Points) -> Clips:
    """One skeletal and/or frame clip per glTF animation, on a frame grid."""
    clips = Clips([], [])
    affects_joint = np.zeros(len(ctx.nodes), dtype=bool)
    # A node affects joints when it is a joint or an ancestor of one.
    for j in set(rig.joint_nodes):
        p = j
        while p >= 0:
            affects_joint[p] = True
            p = ctx.parents[p]
    point_set = set(points.nodes)
    dropped_nodes: set[int] = set()
    scaled_any = False
    for ai, animation in enumerate(ctx.doc.items("animations")):
        extras = ctx.extras(animation)
        name = str(extras.get("name", animation.get("name", f"animation_{ai}")))
        targets = [(c.get("target", {}).get("node"), c.get("target", {}).get("path"))
                   for c in animation.get("channels", [])]
        trs_nodes = {n for n, p in targets if n is not None and p != "weights"}
        has_weights = any(p == "weights" for _n, p in targets)
        kind = extras.get(CLIP_KIND)
        skeletal = (kind == "skeletal") or (kind is None and any(
            affects_joint[n] for n in trs_nodes if 0 <= n < len(ctx.nodes)))
        framey = (kind == "frame") or (kind is None and has_weights)
        dropped_nodes |= {n for n in trs_nodes if not affects_joint[n] and n not in point_set}
        fps, count = _clip_grid(ctx, animation, extras)
        limits.current().check("max_samples", count * max(len(ctx.nodes), 1),
                               "frames × nodes to resample", file=ctx.doc.name,
                               section="animations")
        times = (np.arange(count) / fps if kind is not None else anim.inverse.resample_grid(
            animation_duration(ctx.doc, animation), fps)[1])
        if kind is not None:
            # Sample exactly at the float32 key times the writer stored.
            times = times.astype(np.float32).astype(np.float64)
        loop = bool(extras.get("effective_loop", extras.get("loop", False)))
        if skeletal and rig.joint_nodes:
            clip, scaled = _skeletal_clip(ctx, rig, animation, name, fps, count, times, loop)
            scaled_any |= scaled
            clips.skeletal.append(clip)
        if framey:
            clips.frame.append(_frame_clip(ctx, points, geometry, animation, extras, name,
                                           fps, count, times, loop))
    moved_meshes = dropped_nodes & set(_mesh_nodes(ctx))
    if dropped_nodes:
        ctx.report.warn("node-animation-dropped",
                        f"animation of {len(dropped_nodes)} node(s) that are neither "
                        "joints nor their ancestors dropped"
                        + (" (including mesh nodes: MM3D animates meshes only through "
                           "joints)" if moved_meshes else ""))
    if scaled_any:
        ctx.report.warn("animated-scale-dropped", "animated scale dropped (MM3D joints "
                        "only rotate and translate)")
    return clips


def _mesh_nodes(ctx: ReadContext) -> list[int]:
    return [i for i, n in enumerate(ctx.nodes) if "mesh" in n]


def _clip_grid(ctx: ReadContext, animation: dict[str, Any],
               extras: dict[str, Any]) -> tuple[float, int]:
    if "fps" in extras and "frame_count" in extras:
        limits.current().check("max_frames", float(extras["frame_count"]),
                               "the clip's frame count", file=ctx.doc.name,
                               section="animations")
        return float(extras["fps"]), int(extras["frame_count"])
    fps = float(ctx.options.fps)
    count, _times = anim.inverse.resample_grid(animation_duration(ctx.doc, animation), fps)
    return fps, count


def _skeletal_clip(ctx: ReadContext, rig: Rig, animation: dict[str, Any], name: str,
                   fps: float, count: int, times: np.ndarray,
                   loop: bool) -> tuple[SkeletalClip, bool]:
    """Joint keys at every frame: deltas of the posed local transform on the rest one."""
    trs, _weights, scaled_nodes = animated_trs(ctx.doc, animation, ctx.rest, times)
    scaled = any(np.any(np.abs(trs.scale[:, n] - 1.0) > 1e-4) for n in scaled_nodes)
    local = trs_matrices(trs.translation, trs.rotation, trs.scale)
    world = world_matrices(local, ctx.parents, ctx.order)
    t, q, _s = anim.decompose_matrix(world[:, rig.joint_nodes])
    fj = anim.compose_matrix(t, q)  # (n, J, 4, 4) rigid
    size = float(np.abs(rig.joint_rest_world[:, :3, 3]).max(initial=0.0))
    keys = anim.inverse.keys_from_world(fj, rig.joint_parent, rig.joint_rest_local,
                                        size=size)
    return SkeletalClip(name, fps=fps, frame_count=count, loop=loop, keys=keys), scaled


def _frame_clip(ctx: ReadContext, points: Points, geometry: Geometry,
                animation: dict[str, Any], extras: dict[str, Any], name: str, fps: float,
                count: int, times: np.ndarray, loop: bool) -> FrameClip:
    """Absolute vertex positions per frame from the morph weights, and point poses."""
    trs, weights, _scaled = animated_trs(ctx.doc, animation, ctx.rest, times)
    positions = np.repeat(geometry.positions[None].astype(np.float32), count, axis=0)
    offset = extras.get("target_offset")
    for inst in geometry.instances:
        if inst.deltas is None:
            continue
        k_targets = inst.deltas.shape[0]
        if offset is not None:
            w = np.zeros((count, k_targets))
            w[np.arange(count), int(offset) + np.arange(count)] = 1.0
        elif inst.node in weights:
            w = weights[inst.node].reshape(count, -1)[:, :k_targets]
        else:
            continue
        base = geometry.positions[inst.vertex_ids]
        posed = base[None] + np.einsum("fk,kvc->fvc", w, inst.deltas)
        positions[:, inst.vertex_ids] = posed.astype(np.float32)
    # Point poses per frame (absolute) from the animation's point channels.
    if points.nodes:
        local = trs_matrices(trs.translation, trs.rotation, trs.scale)
        world = world_matrices(local, ctx.parents, ctx.order)[:, points.nodes]
        p_rot = anim.matrix_to_euler_exact(world[..., :3, :3])
        p_pos = world[..., :3, 3].copy()
    else:
        p_rot = np.zeros((count, 0, 3))
        p_pos = np.zeros((count, 0, 3))
    return FrameClip(name, fps=fps, frame_count=count, loop=loop, positions=positions,
                     point_rotations=p_rot, point_positions=p_pos)
