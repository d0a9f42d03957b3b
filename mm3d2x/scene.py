"""The format-neutral scene graph every reader fills and every writer consumes.

Conventions (all readers and writers keep them):

- Column vectors, right-handed, +Y up, the model faces +Z; lengths in model units
  (:attr:`Scene.up_axis` and :attr:`Scene.meters_per_unit` say what the source
  declares where it declares otherwise).
- Rotations are Euler angles in radians meaning ``R = Rz(z) · Ry(y) · Rx(x)``
  (rotate about X, then Y, then Z, fixed axes); :mod:`mm3d2x.anim` converts them.
- Float arrays are ``float64`` holding the values exactly as read, except
  :attr:`FrameClip.positions`, kept ``float32`` to bound memory.
- Index arrays are ``int64``; ``-1`` means "none".
- Texture coordinates are per triangle corner with the origin at the lower left of
  the image (``t`` grows upwards).
- Names keep their original text (they may repeat or be empty); sanitising them is
  each backend's job.

Editor-only state (selection, hidden flags, projections, canvas images, opaque
sections) lives in :class:`EditorData`, which exporters may ignore.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from dataclasses import dataclass, field
from enum import Enum, IntEnum
from pathlib import Path
from typing import ClassVar, Literal

import numpy as np

ClipKind = Literal["skeletal", "frame"]

#: Angle limit (degrees) of corner-normal smoothing for a group with no stored angle.
DEFAULT_SMOOTH_ANGLE = 89
#: Number of influence slots per vertex or point.
MAX_INFLUENCES = 4


def _f64(shape: tuple[int, ...]) -> np.ndarray:
    return np.zeros(shape, dtype=np.float64)


def _i64(shape: tuple[int, ...]) -> np.ndarray:
    return np.zeros(shape, dtype=np.int64)


class MaterialShading(IntEnum):
    """How a material is lit; only ``TEXTURED`` materials bind an image."""

    TEXTURED = 0
    COLOR = 13
    GRADIENT = 14
    BLANK = 15


class InfluenceKind(IntEnum):
    """How an influence weight was decided (kept so it can be written back)."""

    CUSTOM = 0
    AUTOMATIC = 1
    REMAINDER = 2


@dataclass
class Texture:
    """An image a material uses.

    ``path`` is the text as stored by the source (MM3D: relative, ``\\`` separated);
    ``resolved`` is the file found on disk for it, or ``None`` when missing.
    ``data`` holds the image's bytes when the source carries the image inside itself
    (an embedded buffer, a data URI, a package) rather than as a file of its own.
    """

    path: str
    resolved: Path | None = None
    data: bytes | None = None


@dataclass
class Material:
    """Fixed-function material: colours are RGBA, ``shininess`` an OpenGL exponent."""

    name: str
    ambient: np.ndarray = field(default_factory=lambda: np.array([0.2, 0.2, 0.2, 1.0]))
    diffuse: np.ndarray = field(default_factory=lambda: np.array([0.8, 0.8, 0.8, 1.0]))
    specular: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    emissive: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    shininess: float = 0.0
    shading: MaterialShading = MaterialShading.BLANK
    #: Index into :attr:`Scene.textures`; ``None`` when untextured or unresolvable.
    texture: int | None = None
    clamp_s: bool = False
    clamp_t: bool = False
    #: Drawn by adding its colour to what is behind it (additive blending).
    additive: bool = False


def default_material() -> Material:
    """The grey material drawn for ungrouped faces and groups without material."""
    return Material(name="default")


@dataclass
class Group:
    """Triangles drawn with one material; ``triangles`` ascending and unique.

    ``smoothness`` 0 (flat) … 255 (fully smoothed) blends corner normals;
    ``smooth_angle`` (degrees) limits which neighbouring faces are averaged.
    """

    name: str
    triangles: np.ndarray = field(default_factory=lambda: _i64((0,)))
    material: int | None = None
    smoothness: int = 255
    smooth_angle: int = DEFAULT_SMOOTH_ANGLE


def _ones3() -> np.ndarray:
    return np.ones(3, dtype=np.float64)


@dataclass
class Joint:
    """A bone: rest transform relative to its parent (``parent`` -1 for a root).

    The rest local matrix is ``T(translation) · R(rotation) · S(scale)``.
    """

    name: str
    parent: int = -1
    rotation: np.ndarray = field(default_factory=lambda: _f64((3,)))
    translation: np.ndarray = field(default_factory=lambda: _f64((3,)))
    scale: np.ndarray = field(default_factory=_ones3)


@dataclass
class Point:
    """A named oriented marker (an attachment tag); transform in model space,
    ``T(position) · R(rotation) · S(scale)``."""

    name: str
    rotation: np.ndarray = field(default_factory=lambda: _f64((3,)))
    position: np.ndarray = field(default_factory=lambda: _f64((3,)))
    scale: np.ndarray = field(default_factory=_ones3)


@dataclass
class Influences:
    """Per-object joint influence lists, in stored order, at most 4 each.

    One row per vertex (or point). Empty slots have joint -1 and weight 0.
    ``weights`` are the resolved values (remainder rule applied) and are *not*
    normalised: skinning normalises them, ignoring weights <= 1e-5.
    """

    joints: np.ndarray  # (N, 4) int64
    kinds: np.ndarray  # (N, 4) int64, InfluenceKind values
    weights: np.ndarray  # (N, 4) float64

    @classmethod
    def empty(cls, count: int) -> Influences:
        return cls(
            joints=np.full((count, MAX_INFLUENCES), -1, dtype=np.int64),
            kinds=_i64((count, MAX_INFLUENCES)),
            weights=_f64((count, MAX_INFLUENCES)),
        )

    def __len__(self) -> int:
        return int(self.joints.shape[0])

    def count_per_object(self) -> np.ndarray:
        return (self.joints >= 0).sum(axis=1)


class Interpolation(IntEnum):
    """How a key is reached from the key before it (the later key of a segment decides)."""

    #: Hold the earlier key's value until this key's time.
    STEP = 2
    #: Blend from the earlier key (component-wise; rotations by slerp).
    LINEAR = 3


class Playback(Enum):
    """The rules a clip's keys are played by.

    ``NLERP_LOOP``: every key linear, rotations by normalised quaternion lerp, the rest
    pose before a track's first key, and a looping clip blends from its last key to its
    first across the loop point; frame clips show frame ``floor(t·fps)`` as stored.

    ``PER_KEY``: each key's :class:`Interpolation` (the later key of a segment decides),
    rotations by slerp; before the first key a non-looping clip ramps from the rest
    value at t = 0 when that key is linear (else holds the rest value) and a looping clip
    holds the first key; after the last key a looping clip blends to the first key over
    ``first + length − last``. Frame clips blend between their frames by the same rules,
    per vertex.
    """

    NLERP_LOOP = "nlerp-loop"
    PER_KEY = "per-key"


@dataclass
class KeyTrack:
    """Sparse keys of one channel: ``frames`` ascending unique frame indices of the
    clip, ``values`` (K, 3), ``interpolation`` (K,) :class:`Interpolation` values or
    ``None`` when every key is linear."""

    frames: np.ndarray = field(default_factory=lambda: _i64((0,)))
    values: np.ndarray = field(default_factory=lambda: _f64((0, 3)))
    interpolation: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.frames.shape[0])

    def modes(self) -> np.ndarray:
        """(K,) interpolation of every key (LINEAR where none is stored)."""
        if self.interpolation is None:
            return np.full(len(self), int(Interpolation.LINEAR), dtype=np.int8)
        return np.asarray(self.interpolation, dtype=np.int8)


@dataclass
class JointKeys:
    """Rotation (Euler delta, radians), translation (delta) and scale (factor) keys of
    one joint, or the absolute pose keys of one point.

    Joint keys are deltas on the joint's rest transform: ``local(t) = rest · key(t)``
    with ``key = T · R · S``; a channel without keys is the identity.
    """

    rotation: KeyTrack = field(default_factory=KeyTrack)
    translation: KeyTrack = field(default_factory=KeyTrack)
    scale: KeyTrack = field(default_factory=KeyTrack)


@dataclass
class SkeletalClip:
    """A skeletal animation: ``frame_count`` frames at ``fps`` (as stored: may be
    invalid, the evaluator substitutes), ``loop`` as stored, sparse keys per joint.

    Timing: frame ``i`` is at ``frame_times[i]`` (in frames; ``None`` means ``i``) and
    the clip lasts ``length`` frames (``None`` means ``frame_count``); seconds are
    frames / fps. ``morph``: vertex frames the clip also plays (morphed first, then
    skinned), with its own point keys; ``None`` for a purely skeletal clip.
    """

    name: str
    fps: float = 30.0
    frame_count: int = 0
    loop: bool = False
    keys: dict[int, JointKeys] = field(default_factory=dict)
    frame_times: np.ndarray | None = None
    length: float | None = None
    playback: Playback = Playback.NLERP_LOOP
    morph: FrameClip | None = None

    kind: ClassVar[ClipKind] = "skeletal"


@dataclass
class FrameClip:
    """A vertex animation: absolute positions of every vertex in every frame.

    ``positions`` (F, V, 3) float32; ``point_rotations`` / ``point_positions`` /
    ``point_scales`` (F, P, 3) give each point's absolute pose per frame (scales
    ``None``: 1). Timing as in :class:`SkeletalClip`.

    ``key_modes`` (F, V) int8, ``None`` for a clip whose every frame is a key of every
    vertex: 0 where frame f holds no key of vertex v (its position there is the value
    the keys around it give), else the :class:`Interpolation` the key is reached by.
    ``point_keys``: the points' sparse absolute keys (per point index) the per-frame
    poses were sampled from, when the source stores keys rather than frames.
    """

    name: str
    fps: float = 10.0
    frame_count: int = 0
    loop: bool = False
    positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3), np.float32))
    point_rotations: np.ndarray = field(default_factory=lambda: _f64((0, 0, 3)))
    point_positions: np.ndarray = field(default_factory=lambda: _f64((0, 0, 3)))
    point_scales: np.ndarray | None = None
    frame_times: np.ndarray | None = None
    length: float | None = None
    playback: Playback = Playback.NLERP_LOOP
    key_modes: np.ndarray | None = None
    point_keys: dict[int, JointKeys] | None = None

    kind: ClassVar[ClipKind] = "frame"


@dataclass
class UvTrack:
    """Keys of one texture-transform channel: ``times`` (K,) ascending, in frames;
    ``values`` (K, n); ``interpolation`` (K,) :class:`Interpolation` values."""

    times: np.ndarray = field(default_factory=lambda: _f64((0,)))
    values: np.ndarray = field(default_factory=lambda: _f64((0, 2)))
    interpolation: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int8))

    def __len__(self) -> int:
        return int(self.times.shape[0])


@dataclass
class UvAnimation:
    """An animated 2-D texture transform of some groups' texture coordinates.

    At time t the coordinates are rotated by ``rotation`` (radians), scaled by
    ``scale`` (su, sv) and translated by ``translation`` (tu, tv). It runs on the clip
    being played: t seconds → ``t · fps`` frames, wrapped by ``length`` frames when
    ``loop``.
    """

    name: str
    groups: np.ndarray = field(default_factory=lambda: _i64((0,)))
    fps: float = 30.0
    length: float = 0.0
    loop: bool = False
    rotation: UvTrack = field(default_factory=lambda: UvTrack(values=_f64((0, 1))))
    scale: UvTrack = field(default_factory=UvTrack)
    translation: UvTrack = field(default_factory=UvTrack)


Clip = SkeletalClip | FrameClip


@dataclass
class Projection:
    """A texture-projection tool (editor state; stored UVs already include it)."""

    name: str
    type: int
    position: np.ndarray = field(default_factory=lambda: _f64((3,)))
    up: np.ndarray = field(default_factory=lambda: _f64((3,)))
    seam: np.ndarray = field(default_factory=lambda: _f64((3,)))
    #: (u min, v min, u max, v max)
    range: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0, 1.0]))


@dataclass
class CanvasBackground:
    """A reference image shown behind one editor view (0 front … 5 bottom)."""

    view: int
    scale: float
    center: np.ndarray
    path: str


@dataclass
class RawSection:
    """An opaque section kept byte for byte (``type_word`` as in the source table)."""

    type_word: int
    data: bytes


@dataclass
class EditorData:
    """Editing state with no effect on the rendered model. Exporters may ignore it.

    Flag arrays use the source's bit meanings (bit 0 hidden, bit 1 selected,
    vertex bit 2 "free": keep even when unused).
    """

    model_flags: int = 0
    vertex_flags: np.ndarray = field(default_factory=lambda: _i64((0,)))
    triangle_flags: np.ndarray = field(default_factory=lambda: _i64((0,)))
    group_flags: np.ndarray = field(default_factory=lambda: _i64((0,)))
    joint_flags: np.ndarray = field(default_factory=lambda: _i64((0,)))
    point_flags: np.ndarray = field(default_factory=lambda: _i64((0,)))
    #: Reserved point "type" field (written uninitialised by the reference program).
    point_types: np.ndarray = field(default_factory=lambda: _i64((0,)))
    #: Deprecated per-point joint index as stored (-1 none); influences decide.
    point_joint_indices: np.ndarray = field(default_factory=lambda: _i64((0,)))
    #: Stored texture index of every material (meaningful only for textured ones).
    material_texture_indices: np.ndarray = field(default_factory=lambda: _i64((0,)))
    projections: list[Projection] = field(default_factory=list)
    #: Projection index per triangle, -1 for none.
    triangle_projections: np.ndarray = field(default_factory=lambda: _i64((0,)))
    canvas_backgrounds: list[CanvasBackground] = field(default_factory=list)
    unknown_sections: list[RawSection] = field(default_factory=list)
    #: Display colours of joints and points: (kind 1 joint / 2 point, index, RGBA).
    object_colors: list[tuple[int, int, np.ndarray]] = field(default_factory=list)


@dataclass
class SectionInfo:
    """One entry of the source's section table, for ``mm3d2x info``."""

    name: str
    type_word: int
    code: int
    offset: int
    count: int | None = None
    element_size: int | None = None
    size: int | None = None


@dataclass
class SourceInfo:
    """Where a scene came from: ``format`` is ``"mm3d"``, ``"gltf"`` or ``"usd"``."""

    format: str = ""
    version: str = ""
    #: The file's magic text where the format has several (MM3D: MISFIT3D, MM3D2020).
    magic: str = ""
    path: Path | None = None
    sections: list[SectionInfo] = field(default_factory=list)
    #: Element counts as the source's section headers state them.
    declared_counts: dict[str, int] = field(default_factory=dict)


@dataclass
class Scene:
    """A whole model: geometry, materials, skeleton, skin, clips, points, metadata."""

    name: str = "model"
    positions: np.ndarray = field(default_factory=lambda: _f64((0, 3)))
    triangles: np.ndarray = field(default_factory=lambda: _i64((0, 3)))
    #: (T, 3, 2) per-corner (s, t), origin lower-left.
    uvs: np.ndarray = field(default_factory=lambda: _f64((0, 3, 2)))
    groups: list[Group] = field(default_factory=list)
    materials: list[Material] = field(default_factory=list)
    textures: list[Texture] = field(default_factory=list)
    joints: list[Joint] = field(default_factory=list)
    points: list[Point] = field(default_factory=list)
    vertex_influences: Influences = field(default_factory=lambda: Influences.empty(0))
    point_influences: Influences = field(default_factory=lambda: Influences.empty(0))
    skeletal_clips: list[SkeletalClip] = field(default_factory=list)
    frame_clips: list[FrameClip] = field(default_factory=list)
    uv_animations: list[UvAnimation] = field(default_factory=list)
    #: (T, 3, 4) RGBA colour of every triangle corner, ``None`` when the source has none.
    corner_colors: np.ndarray | None = None
    #: Ordered key/value pairs; keys may repeat.
    metadata: list[tuple[str, str]] = field(default_factory=list)
    editor: EditorData = field(default_factory=EditorData)
    source: SourceInfo = field(default_factory=SourceInfo)
    #: The up axis the source declares. Coordinates stay as the file holds them: a
    #: ``"z"`` scene lies on its back until the conversion layer turns it (--up-axis).
    up_axis: Literal["y", "z"] = "y"
    #: Metres per model unit the source declares (USD ``metersPerUnit``; glTF is in
    #: metres), ``None`` when it declares none (MM3D).
    meters_per_unit: float | None = None

    # -- derived views -------------------------------------------------------------

    @property
    def vertex_count(self) -> int:
        return int(self.positions.shape[0])

    @property
    def triangle_count(self) -> int:
        return int(self.triangles.shape[0])

    def triangle_groups(self) -> np.ndarray:
        """Group index of each triangle (-1 ungrouped; the last group wins on overlap)."""
        out = np.full(self.triangle_count, -1, dtype=np.int64)
        for gi, g in enumerate(self.groups):
            tris = g.triangles[(g.triangles >= 0) & (g.triangles < self.triangle_count)]
            out[tris] = gi
        return out

    def clips(self) -> Iterator[tuple[str, Clip]]:
        """Every clip with its stable id (``skeletal_0``…, then ``frame_0``…)."""
        for i, c in enumerate(self.skeletal_clips):
            yield clip_id("skeletal", i), c
        for i, f in enumerate(self.frame_clips):
            yield clip_id("frame", i), f

    def clip_id_of(self, clip: Clip) -> str:
        for cid, c in self.clips():
            if c is clip:
                return cid
        raise KeyError("clip is not part of this scene")

    def find_clip(self, selector: str | Clip) -> tuple[str, Clip]:
        """Resolve a clip id, ``skeletal:NAME`` / ``frame:NAME``, a plain name (a name
        shared by a skeletal and a frame clip means the skeletal one) or a clip object."""
        if not isinstance(selector, str):
            return self.clip_id_of(selector), selector
        table = dict(self.clips())
        if selector in table:
            return selector, table[selector]
        kinds: tuple[ClipKind, ...] = ("skeletal", "frame")
        name = selector
        for k in kinds:
            if selector.startswith(k + ":"):
                kinds, name = (k,), selector[len(k) + 1 :]
                break
        for k in kinds:
            for cid, c in table.items():
                if c.kind == k and c.name == name:
                    return cid, c
        raise KeyError(f"no clip {selector!r} (the clips: {self.clip_listing()})")

    def clip_listing(self) -> str:
        """Every clip as ``id 'name'``, comma separated (``none`` without clips)."""
        return ", ".join(f"{cid} {c.name!r}" for cid, c in self.clips()) or "none"

    def select_clips(self, selectors: list[str] | None) -> list[tuple[str, Clip]]:
        """Clips chosen by a list of selectors (all clips when ``None``), in scene order."""
        if selectors is None:
            return list(self.clips())
        chosen = {self.find_clip(s)[0] for s in selectors}
        return [(cid, c) for cid, c in self.clips() if cid in chosen]


def scaled(scene: Scene, factor: float) -> Scene:
    """A copy of ``scene`` with every length multiplied by ``factor``: vertex and frame
    positions, joint translations and translation keys, point positions (per frame
    too), projection and canvas placements. Rotations, UVs and weights are unchanged."""
    out = copy.deepcopy(scene)
    f = float(factor)
    out.positions = out.positions * f
    for joint in out.joints:
        joint.translation = joint.translation * f
    for point in out.points:
        point.position = point.position * f
    frame_clips = list(out.frame_clips)
    for clip in out.skeletal_clips:
        for keys in clip.keys.values():
            keys.translation.values = keys.translation.values * f
        if clip.morph is not None:
            frame_clips.append(clip.morph)
    for fclip in frame_clips:
        fclip.positions = (fclip.positions.astype(np.float64) * f).astype(np.float32)
        fclip.point_positions = fclip.point_positions * f
        for keys in (fclip.point_keys or {}).values():
            keys.translation.values = keys.translation.values * f
    for proj in out.editor.projections:
        proj.position = proj.position * f
        proj.up = proj.up * f
        proj.seam = proj.seam * f
    for bg in out.editor.canvas_backgrounds:
        bg.scale = bg.scale * f
        bg.center = np.asarray(bg.center, dtype=np.float64) * f
    return out


def clip_id(kind: ClipKind, index: int) -> str:
    """Stable clip id: kind and index (names may repeat across kinds)."""
    return f"{kind}_{index}"

