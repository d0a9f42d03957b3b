"""Clips → glTF animations: skeletal clips as joint/point TRS channels, frame clips as
one-hot morph weights plus point channels (spec 5.8, 6.4, 7)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ... import anim
from ...anim.rotations import rigid_inverse
from ...options import WriteOptions
from ...report import Report
from ...scene import (
    FrameClip,
    Interpolation,
    JointKeys,
    KeyTrack,
    Playback,
    Scene,
    SkeletalClip,
)
from .buffer import GltfBuilder, one_hot_sparse_is_smaller
from .skin import NodeLayout, unit_quats

#: Animation extras key holding the clip kind ("skeletal" / "frame").
CLIP_KIND = "mm3d_clip"


@dataclass
class MorphPlan:
    """Which morph targets a frame clip owns: targets ``offset … offset+count-1``."""

    clip_id: str
    clip: FrameClip
    offset: int
    count: int


def float32_times(times: np.ndarray) -> np.ndarray:
    """Key times in float32, never later than the exact time: a player evaluating at
    exactly f/fps must already see frame f (a stepped key rounded up would show f − 1)."""
    exact = np.asarray(times, np.float64)
    t32 = exact.astype(np.float32)
    late = t32.astype(np.float64) > exact
    t32[late] = np.nextafter(t32[late], np.float32(-np.inf))
    return t32


def strictly_increasing_times(times: np.ndarray, report: Report, name: str) -> np.ndarray:
    """Sample indices whose float32 times strictly increase (drops collapsed ones)."""
    t32 = float32_times(times)
    if t32.size == 0:
        return np.zeros(0, dtype=np.int64)
    # A sample is kept when it exceeds every earlier one (dropped ones never raise
    # the running maximum).
    keep = np.concatenate([[True], t32[1:] > np.maximum.accumulate(t32)[:-1]])
    if not keep.all():
        report.warn("sample-times-collapsed",
                    f"clip {name!r}: {int((~keep).sum())} sample(s) collapse in float32 "
                    "and were dropped")
    return np.flatnonzero(keep)


class AnimationWriter:
    """Adds one glTF animation per exported clip."""

    def __init__(self, b: GltfBuilder, scene: Scene, layout: NodeLayout, options: WriteOptions,
                 report: Report) -> None:
        self.b = b
        self.scene = scene
        self.layout = layout
        self.options = options
        self.report = report
        self._attach = layout.point_parent_joint
        #: Clip id → animation name, unique within the file (:func:`~mm3d2x.naming.unique_clip_names`).
        self.names: dict[str, str] = {}
        #: What the sub-frame checks of the scene's skeletal bakes share (made on first use).
        self._rest: anim.RestRig | None = None

    # -- helpers ----------------------------------------------------------------------

    def _channels(self, samplers: list[dict[str, Any]], channels: list[dict[str, Any]],
                  input_acc: int, node: int, translations: np.ndarray,
                  rotations: np.ndarray, interpolation: str,
                  scales: np.ndarray | None = None) -> None:
        self._node_channels(samplers, channels, input_acc, [node], translations[:, None],
                            rotations[:, None], interpolation,
                            None if scales is None else np.asarray(scales)[:, None])

    def _node_channels(self, samplers: list[dict[str, Any]], channels: list[dict[str, Any]],
                       input_acc: int, nodes: list[int], translations: np.ndarray,
                       rotations: np.ndarray, interpolation: str,
                       scales: np.ndarray | None = None) -> None:
        """TRS channels of several nodes over one input: (n, K, 3|4) samples of the
        K ``nodes``, converted together and written as one run of accessors."""
        paths = [("translation", np.asarray(translations).astype(np.float32)),
                 ("rotation", unit_quats(rotations))]
        if scales is not None:
            paths.append(("scale", np.asarray(scales, np.float64).astype(np.float32)))
        outputs = iter(self.b.add_accessor_sequence(
            [values[:, k] for k in range(len(nodes)) for _, values in paths]))
        for node in nodes:
            for path, _ in paths:
                samplers.append({"input": input_acc, "output": next(outputs),
                                 "interpolation": interpolation})
                channels.append({"sampler": len(samplers) - 1,
                                 "target": {"node": node, "path": path}})

    def _point_local(self, world: np.ndarray) -> np.ndarray:
        """(n, P, 4, 4) model-space point transforms → node-local ones
        (attached points are relative to their joint's rest transform)."""
        out = world.copy()
        attached = np.flatnonzero(self._attach >= 0)
        if attached.size:
            inv = rigid_inverse(self.layout.rest_world[self._attach[attached]])
            out[:, attached] = inv[None] @ world[:, attached]
        return out

    def _extras(self, clip_id: str, clip: SkeletalClip | FrameClip, fps: float,
                frames: int, loop: bool) -> dict[str, Any]:
        return {CLIP_KIND: clip.kind, "clip_id": clip_id, "name": clip.name,
                "fps": float(fps), "stored_fps": float(clip.fps) if np.isfinite(clip.fps)
                else None, "frame_count": int(frames), "loop": bool(clip.loop),
                "effective_loop": bool(loop)}

    # -- skeletal ---------------------------------------------------------------------

    def skeletal(self, clip_id: str, clip: SkeletalClip, animated_points: np.ndarray,
                 morph: MorphPlan | None = None, mesh_node: int | None = None,
                 target_count: int = 0) -> None:
        """One animation from the clip's dense bake: every baked joint, plus the
        points that follow several joints, plus the morph weights of a clip that also
        plays vertex frames (``morph``: glTF morphs before it skins, as the source)."""
        if clip.frame_count <= 0:
            self.report.info("clip-empty",
                             f"skeletal clip {clip.name!r} has no frames; not written")
            return
        if self._rest is None:
            self._rest = anim.RestRig(self.scene)
        bake = anim.bake_skeletal(self.scene, clip, legacy_loop=self.options.legacy_loop,
                                  report=self.report, rest=self._rest)
        keep = strictly_increasing_times(bake.times, self.report, clip.name)
        times = float32_times(np.asarray(bake.times, np.float64)[keep])
        samplers: list[dict[str, Any]] = []
        channels: list[dict[str, Any]] = []
        input_acc = self.b.add_accessor(times, min_max=True)
        scales = None if bake.scales is None else np.asarray(bake.scales)[keep]
        stepped = _StepInputs(self.b, clip, np.asarray(bake.times, np.float64)[keep], times,
                              bake.fps)
        baked = np.asarray(bake.joints, np.int64)
        if clip.playback is Playback.PER_KEY:
            for k, j in enumerate(baked):
                stepped.channels(samplers, channels, input_acc, self.layout.joint_nodes[j],
                                 int(j), bake.translations[keep, k], bake.rotations[keep, k],
                                 None if scales is None else scales[:, k])
        elif baked.size:
            self._node_channels(samplers, channels, input_acc,
                                [self.layout.joint_nodes[j] for j in baked],
                                np.asarray(bake.translations)[keep],
                                np.asarray(bake.rotations)[keep], "LINEAR", scales)
        if animated_points.size:
            world = np.asarray(bake.point_matrices)[keep]
            self._point_channels(samplers, channels, input_acc, world, animated_points,
                                 "LINEAR")
        if morph is not None and mesh_node is not None and target_count:
            frame_bake = anim.bake_frame_clip(self.scene, morph.clip,
                                              legacy_loop=self.options.legacy_loop,
                                              report=self.report)
            self._weights_channel(samplers, channels, morph, frame_bake, mesh_node,
                                  target_count, "LINEAR" if frame_bake.blend else "STEP")
        if not channels and self.layout.joint_nodes:
            # A clip keying nothing still exists (and lasts T): hold the first joint
            # at rest, since a glTF animation needs a channel.
            joint = self.scene.joints[0]
            n = times.shape[0]
            rest_t = np.repeat(np.asarray(joint.translation, np.float64)[None], n, 0)
            rest_q = np.repeat(anim.euler_to_quat(np.asarray(joint.rotation, np.float64))[None],
                               n, 0)
            self._channels(samplers, channels, input_acc, self.layout.joint_nodes[0], rest_t,
                           rest_q, "LINEAR")
        if not channels:
            self.report.info("clip-empty",
                             f"skeletal clip {clip.name!r} animates nothing (no joints); "
                             "not written")
            return
        extras = self._extras(clip_id, clip, bake.fps, bake.frame_count, bake.loop)
        if morph is not None:
            extras["target_offset"] = morph.offset
            extras["target_count"] = morph.count
        self.b.add("animations", {
            "name": self.names.get(clip_id, clip.name), "samplers": samplers, "channels": channels,
            "extras": extras})

    def _point_channels(self, samplers: list[dict[str, Any]], channels: list[dict[str, Any]],
                        input_acc: int, world: np.ndarray, points: np.ndarray,
                        interpolation: str) -> None:
        local = self._point_local(world)[:, points]
        t, q, _s = anim.decompose_matrix(local)
        if len(points):
            self._node_channels(samplers, channels, input_acc,
                                [self.layout.point_nodes[p] for p in points], t, q,
                                interpolation)

    # -- frame clips ------------------------------------------------------------------

    def frame(self, plan: MorphPlan, mesh_node: int | None, target_count: int) -> None:
        """One animation: one-hot weights over all targets at f/fps plus the end at T
        (STEP, or LINEAR with ``vertex_anim="linear"``), and the points' stored poses."""
        clip = plan.clip
        bake = anim.bake_frame_clip(self.scene, clip, legacy_loop=self.options.legacy_loop,
                                    report=self.report)
        keep = strictly_increasing_times(bake.times, self.report, clip.name)
        times = float32_times(np.asarray(bake.times, np.float64)[keep])
        # Per-key clips blend from frame to frame (their bake has δ-jumps for steps).
        interpolation = ("LINEAR" if self.options.vertex_anim == "linear" or bake.blend
                         else "STEP")
        samplers: list[dict[str, Any]] = []
        channels: list[dict[str, Any]] = []
        input_acc = self.b.add_accessor(times, min_max=True)
        if mesh_node is not None and target_count:
            self._weights_channel(samplers, channels, plan, bake, mesh_node, target_count,
                                  interpolation, input_acc=input_acc, keep=keep)
        if len(self.scene.points):
            world = np.asarray(bake.point_matrices)[keep]
            self._point_channels(samplers, channels, input_acc, world,
                                 np.arange(len(self.scene.points)), interpolation)
        if not channels:
            self.report.info("clip-empty",
                             f"frame clip {clip.name!r} animates nothing (no mesh, no points); "
                             "not written")
            return
        extras = self._extras(plan.clip_id, clip, bake.fps, bake.frame_count, bake.loop)
        extras["target_offset"] = plan.offset
        extras["target_count"] = plan.count
        self.b.add("animations", {"name": self.names.get(plan.clip_id, clip.name),
                                  "samplers": samplers,
                                  "channels": channels, "extras": extras})


    def _weights_channel(self, samplers: list[dict[str, Any]], channels: list[dict[str, Any]],
                         plan: MorphPlan, bake: anim.FrameBake, mesh_node: int,
                         target_count: int, interpolation: str, *,
                         input_acc: int | None = None, keep: np.ndarray | None = None) -> None:
        """One-hot weights over all targets: the plan's target of the frame shown at
        each of the bake's times."""
        if keep is None:
            keep = strictly_increasing_times(bake.times, self.report, plan.clip.name)
        if input_acc is None:
            times = float32_times(np.asarray(bake.times, np.float64)[keep])
            input_acc = self.b.add_accessor(times, min_max=True)
        frames = np.asarray(bake.frames, np.int64)[keep]
        # One weight of 1 per sample: its flat index (rising) is all a sparse store needs.
        hot = (np.arange(frames.shape[0]) * target_count + plan.offset
               + np.clip(frames, 0, plan.count - 1))
        if one_hot_sparse_is_smaller(hot.size, frames.shape[0] * target_count):
            out = self.b.add_one_hot_sparse_accessor(hot, frames.shape[0] * target_count)
        else:
            weights = np.zeros(frames.shape[0] * target_count, np.float32)
            weights[hot] = 1
            out = self.b.add_accessor(weights)
        samplers.append({"input": input_acc, "output": out, "interpolation": interpolation})
        channels.append({"sampler": len(samplers) - 1,
                         "target": {"node": mesh_node, "path": "weights"}})


class _StepInputs:
    """Per-key clips: a channel whose every key steps gets a STEP sampler over its own
    key times (and 0); the others are LINEAR over all samples (steps there are
    δ-jumps of the bake)."""

    def __init__(self, b: GltfBuilder, clip: SkeletalClip, exact: np.ndarray,
                 times32: np.ndarray, fps: float) -> None:
        self.b = b
        self.clip = clip
        self.exact = exact
        self.times32 = times32
        self.fps = fps
        self.frame_times = anim.frame_times_of(clip.frame_times, int(clip.frame_count))
        self.inputs: dict[bytes, int] = {}

    def _step_rows(self, track: KeyTrack) -> np.ndarray | None:
        if not len(track) or not bool((track.modes() == Interpolation.STEP).all()):
            return None
        frames = np.asarray(track.frames, np.int64)
        key_times = np.append(self.frame_times[frames[frames < self.frame_times.size]], 0.0)
        key_times = key_times / self.fps
        rows = np.flatnonzero(np.isclose(self.exact[:, None], key_times[None, :], rtol=0,
                                         atol=1e-9).any(axis=1))
        return rows if rows.size else None

    def channels(self, samplers: list[dict[str, Any]], channels: list[dict[str, Any]],
                 input_acc: int, node: int, joint: int, translations: np.ndarray,
                 rotations: np.ndarray, scales: np.ndarray | None) -> None:
        keys = self.clip.keys.get(joint, JointKeys())
        paths: list[tuple[str, np.ndarray, KeyTrack]] = [
            ("translation", translations.astype(np.float32), keys.translation),
            ("rotation", unit_quats(rotations), keys.rotation)]
        if scales is not None:
            paths.append(("scale", np.asarray(scales, np.float64).astype(np.float32),
                          keys.scale))
        for path, values, track in paths:
            rows = self._step_rows(track)
            if rows is None:
                source, data, interpolation = input_acc, values, "LINEAR"
            else:
                tag = rows.tobytes()
                if tag not in self.inputs:
                    self.inputs[tag] = self.b.add_accessor(self.times32[rows], min_max=True)
                source, data, interpolation = self.inputs[tag], values[rows], "STEP"
            out = self.b.add_accessor(np.ascontiguousarray(data))
            samplers.append({"input": source, "output": out, "interpolation": interpolation})
            channels.append({"sampler": len(samplers) - 1,
                             "target": {"node": node, "path": path}})


