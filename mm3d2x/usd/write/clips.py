"""Clips as time samples: skeletal clips in a SkelAnimation, frame clips as
time-sampled mesh points and normals, points' transforms for both.

Frame clips are written as time-sampled ``points`` (and ``normals``) on the mesh, not
as blend shapes: a frame stores absolute positions, so a sample is exactly the frame
(no offsets summed in float32), it needs no skeleton (models without joints keep their
vertex animation), and every USD consumer shows it, UsdSkel-aware or not. Blend shapes
would store the same F × V offsets plus a weight track and still step only by the
same duplicate samples.

Within one timeline (the whole stage, or one variant) nothing of a clip leaks outside
its range: the SkelAnimation holds rest samples at the start and end of every run of
consecutive frame clips, the mesh holds rest points (and normals) at the start and end
of every run of consecutive skeletal clips (two equal samples interpolate to rest in
between, so one pair covers a whole run), and points rest at the bounds of every clip.

USD has no per-attribute STEP interpolation, so stepped values (every frame of a frame
clip, and the bake's first-key jumps, which arrive as samples a fraction of a frame
before the key) are held by a duplicate sample just before the next frame when
``usd_step_hold`` is on (the default). Its cost: one extra sample per frame of every
stepped attribute, i.e. frame clips store their points and normals twice (usdc
deduplicates the identical arrays, usda does not); turning it off halves that but
makes frames blend linearly into each other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Sdf, Vt

from ... import anim
from ...options import WriteOptions
from ...report import Report
from ...scene import FrameClip, Playback, Scene, SkeletalClip
from .mesh import MeshNormals, MeshPrim, extent_of
from .names import prim_names
from .points import to_gf_matrix
from .skel import Rig
from .specs import UNIFORM, Attribute, Author, T
from .timeline import ClipPlacement, Timeline

#: Hold samples sit this fraction of a frame interval before the next frame.
HOLD_FRACTION = 1e-3
#: Name of the variant set of the variant layout.
VARIANT_SET = "clip"
#: Frames whose vertex normals are computed together (bounds their memory).
NORMAL_BATCH = 16


@dataclass
class Targets:
    """The prims clips animate."""

    mesh: MeshPrim | None
    point_ops: list[Attribute]
    rest_points: np.ndarray  # (V, 3)
    rest_point_matrices: np.ndarray  # (P, 4, 4) column-vector
    #: The mesh's normals (frame clips sample them too); None: the mesh has none.
    normals: MeshNormals | None = None


def _hold_offset(timeline: Timeline, p: ClipPlacement) -> float:
    return timeline.frame_interval(p) * HOLD_FRACTION


def _on_frame(times: np.ndarray, fps: float, duration: float) -> np.ndarray:
    frames = times * fps
    return (np.abs(frames - np.round(frames)) < 1e-6) | (np.abs(times - duration) < 1e-9)


class SkeletalSamples:
    """Collects SkelAnimation samples (time code → local TRS of the animated joints)."""

    def __init__(self, scene: Scene, joints: np.ndarray) -> None:
        self.joints = joints
        local = anim.rest_local_matrices(scene)[joints] if len(joints) else np.zeros((0, 4, 4))
        self.rest_t = local[:, :3, 3]
        self.rest_q = (anim.euler_to_quat(np.array([scene.joints[j].rotation for j in joints]))
                       if len(joints) else np.zeros((0, 4)))
        self.rest_s = (np.array([scene.joints[j].scale for j in joints], np.float64)
                       .reshape(-1, 3))
        self.scaled = bool((self.rest_s != 1.0).any())
        self.samples: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def add_rest(self, code: float) -> None:
        self.samples.setdefault(code, (self.rest_t, self.rest_q, self.rest_s))

    def add_bake(self, bake: anim.SkeletalBake, codes: np.ndarray, keep: np.ndarray) -> None:
        column = {int(j): c for c, j in enumerate(np.asarray(bake.joints).tolist())}
        pick = np.array([column.get(int(j), -1) for j in self.joints], np.int64)
        self.scaled |= bake.scales is not None
        rows = np.nonzero(keep)[0]
        have = np.flatnonzero(pick >= 0)
        # Every kept sample at once: the rest pose, the baked joints over it.
        t = np.repeat(self.rest_t[None], rows.size, axis=0)
        q = np.repeat(self.rest_q[None], rows.size, axis=0)
        s = np.repeat(self.rest_s[None], rows.size, axis=0)
        t[:, have] = np.asarray(bake.translations)[rows[:, None], pick[have]]
        q[:, have] = np.asarray(bake.rotations)[rows[:, None], pick[have]]
        if bake.scales is not None:
            s[:, have] = np.asarray(bake.scales)[rows[:, None], pick[have]]
        for n, i in enumerate(rows.tolist()):
            self.samples[float(codes[i])] = (t[n], q[n], s[n])

    def author(self, author: Author, animation: Sdf.Path) -> None:
        tr = author.attribute(animation, "translations", T.Float3Array)
        ro = author.attribute(animation, "rotations", T.QuatfArray)
        sc = author.attribute(animation, "scales", T.Half3Array)
        sc.set(Vt.Vec3hArray.FromNumpy(self.rest_s.astype(np.float16)))
        tr.set(Vt.Vec3fArray.FromNumpy(self.rest_t.astype(np.float32)))
        ro.set(Vt.QuatfArray.FromNumpy(self.rest_q.astype(np.float32)))
        for code in sorted(self.samples):
            t, q, s = self.samples[code]
            tr.set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(t, np.float32)), code)
            ro.set(Vt.QuatfArray.FromNumpy(np.ascontiguousarray(q, np.float32)), code)
            if self.scaled:  # half floats: scale keys of joint scale are sampled as is
                sc.set(Vt.Vec3hArray.FromNumpy(np.ascontiguousarray(s, np.float16)), code)


def rest_runs(placements: list[ClipPlacement], at_rest) -> list[tuple[float, float]]:  # type: ignore[no-untyped-def]
    """(first start, last end) of each run of time-consecutive placements for which
    ``at_rest(placement)`` holds."""
    runs: list[tuple[float, float]] = []
    current: tuple[float, float] | None = None
    for p in sorted(placements, key=lambda q: q.start):
        if at_rest(p):
            current = (current[0], float(p.end)) if current else (float(p.start), float(p.end))
        elif current is not None:
            runs.append(current)
            current = None
    if current is not None:
        runs.append(current)
    return runs


def author_clips(
    author: Author,
    scene: Scene,
    timeline: Timeline,
    placements: list[ClipPlacement],
    targets: Targets,
    *,
    rig: Rig | None,
    animation_path: Sdf.Path | None,
    options: WriteOptions,
    report: Report,
    rest_mesh_defaults: bool = False,
    rest_point_defaults: bool = False,
    skeleton_rest_at: tuple[float, ...] = (),
) -> Sdf.Path | None:
    """Author the samples of ``placements`` (one timeline) on the current edit target.
    ``rest_*_defaults`` also author the rest values as defaults there (inside a variant,
    where the mesh's own defaults are left out because they would be stronger than the
    variant's samples). ``skeleton_rest_at``: more time codes where the SkelAnimation
    holds the rest pose. Returns the SkelAnimation defined, if any."""
    if rest_mesh_defaults and targets.mesh is not None:
        targets.mesh.points.set(Vt.Vec3fArray.FromNumpy(targets.rest_points.astype(np.float32)))
        if targets.normals is not None:
            targets.normals.set_rest()
        assert targets.mesh.extent is not None
        targets.mesh.extent.set(extent_of(targets.rest_points))
    if rest_point_defaults:
        for pi, op in enumerate(targets.point_ops):
            op.set(to_gf_matrix(targets.rest_point_matrices[pi]))
    tcps = timeline.time_codes_per_second
    skeletal = [p for p in placements if isinstance(p.clip, SkeletalClip)]
    frames = [p for p in placements if isinstance(p.clip, FrameClip)]
    animated = np.asarray(anim.animated_joints(scene), np.int64) if scene.joints else np.zeros(0, np.int64)
    skel_samples = SkeletalSamples(scene, animated) if (
        rig is not None and skeletal and len(animated)) else None
    point_samples: dict[float, np.ndarray] = {}
    mesh_samples: dict[float, tuple[int, int]] = {}  # code → (frame clip slot, frame) or (-1, -1)

    # Vertex frames of clips that also skin: mesh points sampled on their placement
    # (UsdSkel skins the time-sampled points, so they morph first, then skin).
    sources: list[FrameClip] = [p.clip for p in frames]  # type: ignore[misc]
    morphing = [p for p in skeletal if getattr(p.clip, "morph", None) is not None]
    rest = anim.RestRig(scene) if skeletal and scene.joints else None  # shared by the bakes
    for p in skeletal:
        clip = p.clip
        assert isinstance(clip, SkeletalClip)
        if p.frame_count == 0:
            report.info("clip-empty", f"skeletal clip {clip.name!r} has no frames")
        bake = anim.bake_skeletal(scene, clip, legacy_loop=options.legacy_loop, report=report,
                                  rest=rest)
        times = np.asarray(bake.times, np.float64)
        codes = p.start + times * tcps
        keep = (np.ones(len(times), bool)
                if options.usd_step_hold or clip.playback is Playback.PER_KEY
                else _on_frame(times, p.fps, bake.duration))
        if skel_samples is not None:
            skel_samples.add_bake(bake, codes, keep)
        if targets.point_ops:
            mats = np.asarray(bake.point_matrices)
            for kept in np.nonzero(keep)[0]:
                point_samples[float(codes[kept])] = mats[kept]

    for slot, p in enumerate(frames):
        clip = p.clip
        assert isinstance(clip, FrameClip)
        if p.frame_count == 0 or clip.positions.shape[0] == 0:
            report.info("clip-empty", f"frame clip {clip.name!r} has no frames; written as rest")
            continue
        frame_bake = anim.bake_frame_clip(scene, clip, legacy_loop=options.legacy_loop,
                                          report=report)
        codes = p.start + np.asarray(frame_bake.times, np.float64) * tcps
        shown = np.asarray(frame_bake.frames, np.int64)
        hold = _hold_offset(timeline, p)
        frame_mats = np.asarray(frame_bake.point_matrices) if targets.point_ops else None
        for i, code in enumerate(codes.tolist()):
            mesh_samples[code] = (slot, int(shown[i]))
            if frame_mats is not None:
                point_samples[code] = frame_mats[i]
            # Per-key clips blend from frame to frame (their bake makes the steps).
            if options.usd_step_hold and not frame_bake.blend and i + 1 < len(codes):
                mesh_samples[codes[i + 1] - hold] = (slot, int(shown[i]))
                if frame_mats is not None:
                    point_samples[codes[i + 1] - hold] = frame_mats[i]

    for p in morphing:
        morph = p.clip.morph  # type: ignore[union-attr]
        assert morph is not None
        if targets.mesh is None or morph.positions.shape[0] == 0:
            continue
        slot = len(sources)
        sources.append(morph)
        morph_bake = anim.bake_frame_clip(scene, morph, legacy_loop=options.legacy_loop,
                                          report=report)
        codes = p.start + np.asarray(morph_bake.times, np.float64) * tcps
        for code, shown in zip(codes.tolist(), np.asarray(morph_bake.frames).tolist(),
                               strict=True):
            mesh_samples[code] = (slot, int(shown))

    # Rest samples bracket every run of consecutive clips that leave an attribute at
    # rest (linear interpolation between two equal samples is that value).
    moves_mesh = {id(p) for p in frames if p.frame_count and isinstance(p.clip, FrameClip)
                  and p.clip.positions.shape[0]}
    moves_mesh |= {id(p) for p in morphing if targets.mesh is not None}
    for start, end in rest_runs(placements, lambda p: id(p) not in moves_mesh):
        mesh_samples.setdefault(start, (-1, -1))
        mesh_samples.setdefault(end, (-1, -1))
    if skel_samples is not None:
        for start, end in rest_runs(placements, lambda p: not isinstance(p.clip, SkeletalClip)):
            skel_samples.add_rest(start)
            skel_samples.add_rest(end)
        for code in skeleton_rest_at:
            skel_samples.add_rest(code)

    # Points rest at the bounds of clips that do not move them.
    if targets.point_ops:
        for p in placements:
            for code in (float(p.start), float(p.end)):
                point_samples.setdefault(code, targets.rest_point_matrices)

    animation = None
    if skel_samples is not None and animation_path is not None and rig is not None:
        animation = animation_path
        author.define(animation, "SkelAnimation")
        author.attribute(animation, "joints", T.TokenArray, UNIFORM).set(
            Vt.TokenArray([rig.paths[int(rig.slot_of_joint[j])] for j in animated.tolist()]))
        skel_samples.author(author, animation)
    if sources and targets.mesh is not None:
        _author_mesh_samples(scene, sources, mesh_samples, targets)
    if targets.point_ops and point_samples:
        point_codes = sorted(point_samples)
        for pi, op in enumerate(targets.point_ops):
            for code in point_codes:
                op.set(to_gf_matrix(point_samples[code][pi]), code)
    return animation


def _author_mesh_samples(
    scene: Scene,
    frames: list[FrameClip],
    samples: dict[float, tuple[int, int]],
    targets: Targets,
) -> None:
    mesh = targets.mesh
    assert mesh is not None
    points_attr = mesh.points
    normals = targets.normals
    extent_attr = mesh.extent
    assert extent_attr is not None
    rest_points = Vt.Vec3fArray.FromNumpy(targets.rest_points.astype(np.float32))
    rest_extent = extent_of(targets.rest_points)
    cache: dict[tuple[int, int], tuple[Vt.Vec3fArray, np.ndarray | None, Vt.Vec3fArray]] = {}
    batch = _NormalBatch(scene, frames)
    for code in sorted(samples):
        key = samples[code]
        if key[0] < 0:
            points_attr.set(rest_points, code)
            if normals is not None:
                normals.set_rest(code)
            extent_attr.set(rest_extent, code)
            continue
        if key not in cache:
            clip = frames[key[0]]
            pos = np.asarray(clip.positions[key[1]], np.float64)
            nrm_value = batch.normals(*key) if normals is not None else None
            cache.clear()  # one frame at a time bounds memory; samples come in order
            cache[key] = (Vt.Vec3fArray.FromNumpy(pos.astype(np.float32)), nrm_value,
                          extent_of(pos))
        pts, nrm, ext = cache[key]
        points_attr.set(pts, code)
        if normals is not None and nrm is not None:
            normals.set_frame(nrm, code)
        extent_attr.set(ext, code)


class _NormalBatch:
    """Per-vertex normals of frames, computed :data:`NORMAL_BATCH` consecutive frames
    at a time (samples visit a clip's frames mostly in order)."""

    def __init__(self, scene: Scene, frames: list[FrameClip]) -> None:
        self.scene, self.frames = scene, frames
        self.slot, self.start = -1, 0
        self.values = np.zeros((0, 0, 3))

    def normals(self, slot: int, frame: int) -> np.ndarray:
        """(V, 3) normals of ``frame`` of clip ``frames[slot]``."""
        if slot != self.slot or not 0 <= frame - self.start < len(self.values):
            clip = self.frames[slot]
            stop = min(frame + NORMAL_BATCH, int(np.shape(clip.positions)[0]))
            self.values = np.asarray(anim.frame_range_vertex_normals(
                self.scene, clip, frame, max(stop, frame + 1)), np.float64)
            self.slot, self.start = slot, frame
        return self.values[frame - self.start]


def _author_per_prim(author: Author, scene: Scene, timeline: Timeline, targets: Targets, *,
                     rig: Rig | None, skeleton: Sdf.Path | None, options: WriteOptions,
                     report: Report) -> None:
    """Timeline layout, but each skeletal clip in its own SkelAnimation (its samples in
    its range, the rest pose at every other clip's bounds) named after the clip, under
    the Skeleton; the first one is bound, pipelines bind the others themselves."""
    author_clips(author, scene, timeline, timeline.placements, targets, rig=None,
                 animation_path=None, options=options, report=report)
    skeletal = [p for p in timeline.placements if isinstance(p.clip, SkeletalClip)]
    if skeleton is None or rig is None or not skeletal:
        return
    names = prim_names([p.clip.name or p.clip_id for p in skeletal])
    skeleton_only = Targets(None, [], targets.rest_points, targets.rest_point_matrices)
    first = None
    for p, name in zip(skeletal, names, strict=True):
        others = tuple(c for q in timeline.placements if q is not p for c in (q.start, q.end))
        path = skeleton.AppendChild(name)
        animation = author_clips(author, scene, timeline, [p], skeleton_only, rig=rig,
                                 animation_path=path, options=options, report=report,
                                 skeleton_rest_at=others)
        if animation is None:
            continue
        p.animation = str(path)
        first = first or animation
    _bind_animation(author, skeleton, first)


def _bind_animation(author: Author, skeleton: Sdf.Path | None,
                    animation: Sdf.Path | None) -> None:
    if animation is not None and skeleton is not None:
        author.relationship(skeleton, "skel:animationSource", [animation])


def author_timeline(
    author: Author,
    scene: Scene,
    timeline: Timeline,
    targets: Targets,
    *,
    rig: Rig | None,
    skeleton: Sdf.Path | None,
    owner: Sdf.Path,
    animation_path: Sdf.Path,
    options: WriteOptions,
    report: Report,
) -> None:
    """Author every placed clip: all on the stage timeline with one bound SkelAnimation,
    (per-prim layout) on the timeline with one SkelAnimation per skeletal clip under the
    Skeleton, or (variant layout) each in its own variant of the set ``clip`` on
    ``owner``."""
    if not timeline.placements:
        return
    if options.usd_clips == "per-prim":
        _author_per_prim(author, scene, timeline, targets, rig=rig, skeleton=skeleton,
                         options=options, report=report)
        return
    if options.usd_clips != "variants":
        animation = author_clips(author, scene, timeline, timeline.placements, targets, rig=rig,
                                 animation_path=animation_path, options=options, report=report)
        _bind_animation(author, skeleton, animation)
        return
    # Defaults authored on the prims themselves would override the variants' samples
    # (local opinions are stronger): the animated ones move into every variant.
    moves_mesh = targets.mesh is not None and any(
        p.clip.kind == "frame" or getattr(p.clip, "morph", None) is not None
        for p in timeline.placements)
    if moves_mesh:
        assert targets.mesh is not None
        targets.mesh.points.clear_default()
        if targets.mesh.extent is not None:
            targets.mesh.extent.clear_default()
        if targets.normals is not None:
            targets.normals.clear_default()
    for op in targets.point_ops:
        op.clear_default()
    owner_spec = author.prim(owner)
    vset = Sdf.VariantSetSpec(owner_spec, VARIANT_SET)
    owner_spec.variantSetNameList.Prepend(VARIANT_SET)
    for p in timeline.placements:
        assert p.variant is not None
        Sdf.VariantSpec(vset, p.variant)
        owner_spec.variantSelections[VARIANT_SET] = p.variant
        with author.variant(owner, VARIANT_SET, p.variant):
            animation = author_clips(author, scene, timeline, [p], targets, rig=rig,
                                     animation_path=animation_path, options=options,
                                     report=report, rest_mesh_defaults=moves_mesh,
                                     rest_point_defaults=True)
            _bind_animation(author, skeleton, animation)
    owner_spec.variantSelections[VARIANT_SET] = timeline.placements[0].variant
