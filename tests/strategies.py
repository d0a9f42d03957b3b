"""Shared test helpers: random valid scenes (hypothesis) and a field-by-field scene
comparison.

``scenes()`` draws scenes that an MM3D file written by the reference program could
hold, in the canonical form the MM3D reader returns them (every float exactly a
float32, group triangles ascending, textures listed once in first-use order, editor
arrays one value per object, influence weights resolved as spec §6.1 describes), so
``read(write(scene)) == scene`` exactly. Backends that cannot carry some of the data
compare with ``assert_scenes_equal(..., ignore=...)`` and a tolerance.
"""

from __future__ import annotations

import dataclasses
import numbers
from collections.abc import Iterable
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import strategies as st

from mm3d2x.scene import (
    MAX_INFLUENCES,
    CanvasBackground,
    EditorData,
    FrameClip,
    Group,
    InfluenceKind,
    Influences,
    Joint,
    JointKeys,
    KeyTrack,
    Material,
    MaterialShading,
    Point,
    Projection,
    RawSection,
    Scene,
    SkeletalClip,
    Texture,
)

__all__ = ["assert_scenes_equal", "f32_values", "resolve_influences", "scene_differences",
           "scenes", "texts"]

# -- scene comparison -----------------------------------------------------------------


def scene_differences(a: Any, b: Any, *, atol: float = 0.0, rtol: float = 0.0,
                      ignore: Iterable[str] = ("source",), check_dtype: bool = True,
                      limit: int = 30) -> list[str]:
    """Every difference between two scenes (or any nested dataclass values), as
    ``"path: detail"`` lines.

    Dataclasses are compared field by field, lists and dicts element by element,
    arrays by shape, dtype (``check_dtype``) and value, floats exactly unless
    ``atol``/``rtol`` are given (NaN equals NaN). ``ignore`` names fields by their
    dotted path without indices, e.g. ``"source"``, ``"editor"``,
    ``"textures.resolved"``, ``"materials.ambient"``.
    """
    skip = set(ignore)
    out: list[str] = []

    def close(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        if atol == 0.0 and rtol == 0.0:
            return (x == y) | (np.isnan(x) & np.isnan(y))
        return np.isclose(x, y, atol=atol, rtol=rtol, equal_nan=True)

    def walk(x: Any, y: Any, path: str, key: str) -> None:
        if len(out) >= limit or key in skip:
            return
        if dataclasses.is_dataclass(x) and not isinstance(x, type):
            if type(x) is not type(y):
                out.append(f"{path}: {type(x).__name__} vs {type(y).__name__}")
                return
            for f in dataclasses.fields(x):
                sub = f"{key}.{f.name}" if key else f.name
                walk(getattr(x, f.name), getattr(y, f.name), f"{path}.{f.name}" if path else f.name, sub)
            return
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            xa, ya = np.asarray(x), np.asarray(y)
            if xa.shape != ya.shape:
                out.append(f"{path}: shape {xa.shape} vs {ya.shape}")
                return
            if check_dtype and xa.dtype != ya.dtype:
                out.append(f"{path}: dtype {xa.dtype} vs {ya.dtype}")
                return
            if xa.dtype.kind == "f" or ya.dtype.kind == "f":
                bad = ~close(xa.astype(np.float64), ya.astype(np.float64))
            else:
                bad = xa != ya
            if np.any(bad):
                where = tuple(int(i) for i in np.argwhere(bad)[0]) if bad.ndim else ()
                out.append(f"{path}: {int(np.sum(bad))} values differ, first at {where}: "
                           f"{xa[where]!r} vs {ya[where]!r}")
            return
        if isinstance(x, (list, tuple)):
            if not isinstance(y, (list, tuple)) or len(x) != len(y):
                out.append(f"{path}: length {len(x)} vs {len(y) if hasattr(y, '__len__') else y!r}")
                return
            for i, (xi, yi) in enumerate(zip(x, y, strict=True)):
                walk(xi, yi, f"{path}[{i}]", key)
            return
        if isinstance(x, dict):
            if not isinstance(y, dict) or sorted(x) != sorted(y):
                out.append(f"{path}: keys {sorted(x)} vs {sorted(y) if isinstance(y, dict) else y!r}")
                return
            for k in sorted(x):
                walk(x[k], y[k], f"{path}[{k!r}]", key)
            return
        if isinstance(x, Enum) or isinstance(y, Enum):
            if x != y:
                out.append(f"{path}: {x!r} vs {y!r}")
            return
        if isinstance(x, numbers.Real) and isinstance(y, numbers.Real):
            # Numbers by value (a numpy scalar equals the same Python number).
            if isinstance(x, (bool, np.bool_)) != isinstance(y, (bool, np.bool_)):
                out.append(f"{path}: {x!r} vs {y!r}")
            elif not close(np.array(float(x)), np.array(float(y))):
                out.append(f"{path}: {x!r} vs {y!r}")
            return
        if isinstance(x, Path) or isinstance(y, Path):
            if (x is None) != (y is None) or (x is not None and Path(x) != Path(y)):
                out.append(f"{path}: {x!r} vs {y!r}")
            return
        if type(x) is not type(y) or x != y:
            out.append(f"{path}: {x!r} vs {y!r}")

    walk(a, b, "", "")
    return out


def assert_scenes_equal(a: Scene, b: Scene, *, atol: float = 0.0, rtol: float = 0.0,
                        ignore: Iterable[str] = ("source",), check_dtype: bool = True) -> None:
    """Fail with a list of every differing field unless ``a`` and ``b`` are equal.

    Compares every field, editor data included; exact float equality by default (as
    an MM3D → MM3D round trip must give). See :func:`scene_differences` for
    ``ignore`` and the tolerances.
    """
    diffs = scene_differences(a, b, atol=atol, rtol=rtol, ignore=ignore,
                              check_dtype=check_dtype)
    if diffs:
        raise AssertionError("scenes differ:\n  " + "\n  ".join(diffs))


# -- influence resolution (spec §6.1), used to draw canonical weights -----------------


def resolve_influences(records: list[tuple[int, int, int]]) -> list[tuple[int, int, float]]:
    """The (joint, kind, weight) list of one object after loading ``records``
    (joint, kind, signed percent byte) in file order: at most 4 entries, a repeated
    joint overwrites, remainder weights recomputed after every add."""
    entries: list[list[Any]] = []
    for joint, kind, byte in records:
        weight = byte / 100.0
        same = [e for e in entries if e[0] == joint]
        if same:
            same[0][1], same[0][2] = kind, weight
        elif len(entries) < MAX_INFLUENCES:
            entries.append([joint, kind, weight])
        else:
            continue
        remaining, n = 1.0, 0
        for e in entries:
            if not remaining > 0:
                break
            if e[1] == InfluenceKind.REMAINDER:
                n += 1
            else:
                remaining -= e[2]
        if n > 0 and remaining > 0:
            for e in entries:
                if e[1] == InfluenceKind.REMAINDER:
                    e[2] = remaining / n
    return [(int(j), int(k), float(w)) for j, k, w in entries]


def _primary(joints: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Highest weight per row, ties to the higher joint, -1 when none (≥ -1.0 only)."""
    out = np.full(joints.shape[0], -1, np.int64)
    for i in range(joints.shape[0]):
        best = (-1.0, -1)
        for j, w in zip(joints[i], weights[i], strict=True):
            if j >= 0 and (w, j) > best:
                best = (w, int(j))
        out[i] = best[1]
    return out


# -- strategies -------------------------------------------------------------------------

_CHARS = st.characters(blacklist_categories=("Cs",), blacklist_characters="\0")


def texts(max_size: int = 12) -> st.SearchStrategy[str]:
    """Names: any characters but NUL and lone surrogates."""
    return st.text(_CHARS, max_size=max_size)


def f32_values(shape: tuple[int, ...], bound: float = 1000.0) -> st.SearchStrategy[np.ndarray]:
    """float64 arrays whose values are exactly float32 numbers in ±bound."""
    size = int(np.prod(shape)) if shape else 1
    elements = st.floats(-bound, bound, width=32, allow_nan=False, allow_infinity=False)
    return st.lists(elements, min_size=size, max_size=size).map(
        lambda xs: np.array(xs, dtype=np.float32).astype(np.float64).reshape(shape))


def _maybe(flag: bool | None) -> st.SearchStrategy[bool]:
    return st.booleans() if flag is None else st.just(flag)


@st.composite
def _influences(draw: st.DrawFn, count: int, joint_count: int) -> Influences:
    infl = Influences.empty(count)
    if joint_count == 0:
        return infl
    for i in range(count):
        k = draw(st.integers(0, min(MAX_INFLUENCES, joint_count)))
        joints = draw(st.permutations(range(joint_count)))[:k]
        records = [(j, draw(st.sampled_from(list(InfluenceKind))), draw(st.integers(0, 100)))
                   for j in joints]
        for slot, (j, kind, w) in enumerate(resolve_influences(records)):
            infl.joints[i, slot], infl.kinds[i, slot], infl.weights[i, slot] = j, kind, w
    return infl


@st.composite
def _track(draw: st.DrawFn, frame_count: int) -> KeyTrack:
    frames = sorted(draw(st.sets(st.integers(0, max(frame_count - 1, 0)), max_size=3))) \
        if frame_count else []
    return KeyTrack(frames=np.array(frames, dtype=np.int64),
                    values=draw(f32_values((len(frames), 3), 4.0)))


@st.composite
def _skeletal_clip(draw: st.DrawFn, joint_count: int, allow_empty: bool) -> SkeletalClip:
    n = draw(st.integers(0 if allow_empty else 1, 6))
    clip = SkeletalClip(name=draw(texts()), fps=draw(st.floats(0.5, 120, width=32)),
                        frame_count=n, loop=draw(st.booleans()))
    for j in draw(st.sets(st.integers(0, joint_count - 1), max_size=joint_count)):
        keys = JointKeys(rotation=draw(_track(n)), translation=draw(_track(n)))
        if len(keys.rotation) or len(keys.translation):
            clip.keys[j] = keys
    clip.keys = dict(sorted(clip.keys.items()))
    return clip


@st.composite
def scenes(draw: st.DrawFn, *, with_skeleton: bool | None = None,
           with_frame_clips: bool | None = None, with_points: bool | None = None,
           with_materials: bool | None = None, with_editor: bool = True,
           allow_empty_clips: bool = True, max_vertices: int = 10,
           max_triangles: int = 12) -> Scene:
    """A random valid scene (see the module docstring for its canonical form).

    Each ``with_*`` option forces that part on (``True``) or off (``False``);
    ``None`` lets hypothesis choose. ``with_skeleton`` adds joints, vertex and point
    influences and skeletal clips; ``with_frame_clips`` frame clips (with point poses
    when there are points); ``with_points`` points; ``with_materials`` materials,
    textures and group materials. ``with_editor`` fills the editor-only data
    (flags, point types, projections, canvas images, an opaque section); without it
    the editor data is what a reader gives for a file without those sections.
    ``allow_empty_clips=False`` gives every clip at least one frame.
    """
    skeleton = draw(_maybe(with_skeleton))
    frame_clips = draw(_maybe(with_frame_clips))
    has_points = draw(_maybe(with_points))
    has_materials = draw(_maybe(with_materials))

    v = draw(st.integers(3, max_vertices))
    t = draw(st.integers(0, max_triangles))
    positions = draw(f32_values((v, 3), 100.0))
    tris = np.array([draw(st.permutations(range(v)))[:3] for _ in range(t)],
                    dtype=np.int64).reshape(t, 3)
    scene = Scene(positions=positions, triangles=tris, uvs=draw(f32_values((t, 3, 2), 4.0)))
    scene.metadata = draw(st.lists(st.tuples(texts(), texts()), max_size=3))

    if has_materials:
        pool = [f".\\tex{i}.png" for i in range(3)]
        for _ in range(draw(st.integers(1, 3))):
            mat = Material(name=draw(texts()), ambient=draw(f32_values((4,), 1.0)),
                           diffuse=draw(f32_values((4,), 1.0)),
                           specular=draw(f32_values((4,), 1.0)),
                           emissive=draw(f32_values((4,), 1.0)),
                           shininess=draw(st.floats(0, 128, width=32)),
                           shading=draw(st.sampled_from(list(MaterialShading))),
                           clamp_s=draw(st.booleans()), clamp_t=draw(st.booleans()))
            if mat.shading == MaterialShading.TEXTURED:
                path = draw(st.sampled_from(pool))
                if path not in [x.path for x in scene.textures]:
                    scene.textures.append(Texture(path=path))
                mat.texture = [x.path for x in scene.textures].index(path)
            scene.materials.append(mat)
        scene.editor.material_texture_indices = np.array(
            [m.texture if m.texture is not None else 0 for m in scene.materials], np.int64)

    for _ in range(draw(st.integers(0, 3))):
        members = draw(st.sets(st.integers(0, t - 1), max_size=t)) if t else set()
        material = draw(st.none() | st.integers(0, len(scene.materials) - 1)) \
            if scene.materials else None
        scene.groups.append(Group(name=draw(texts()),
                                  triangles=np.array(sorted(members), dtype=np.int64),
                                  material=material, smoothness=draw(st.integers(0, 255)),
                                  smooth_angle=draw(st.integers(0, 180))))

    if skeleton:
        for j in range(draw(st.integers(1, 4))):
            scene.joints.append(Joint(name=draw(texts(9)), parent=draw(st.integers(-1, j - 1)),
                                      rotation=draw(f32_values((3,), 4.0)),
                                      translation=draw(f32_values((3,), 50.0))))
    if has_points:
        for _ in range(draw(st.integers(1, 2))):
            scene.points.append(Point(name=draw(texts(9)), rotation=draw(f32_values((3,), 4.0)),
                                      position=draw(f32_values((3,), 50.0))))
    joint_count, p = len(scene.joints), len(scene.points)
    scene.vertex_influences = draw(_influences(v, joint_count))
    scene.point_influences = draw(_influences(p, joint_count))
    if skeleton:
        scene.skeletal_clips = draw(st.lists(_skeletal_clip(joint_count, allow_empty_clips),
                                             max_size=2))
    if frame_clips:
        for _ in range(draw(st.integers(1, 2))):
            n = draw(st.integers(0 if allow_empty_clips else 1, 3))
            scene.frame_clips.append(FrameClip(
                name=draw(texts()), fps=draw(st.floats(0.5, 60, width=32)), frame_count=n,
                loop=draw(st.booleans()),
                positions=draw(f32_values((n, v, 3), 100.0)).astype(np.float32),
                point_rotations=draw(f32_values((n, p, 3), 4.0)),
                point_positions=draw(f32_values((n, p, 3), 50.0))))

    editor = scene.editor
    editor.triangle_projections = np.full(t, -1, np.int64)
    if p:
        editor.point_flags = np.zeros(p, np.int64)
        editor.point_types = np.zeros(p, np.int64)
        editor.point_joint_indices = _primary(scene.point_influences.joints,
                                              scene.point_influences.weights)
    if with_editor:
        _draw_editor(draw, scene)
    else:
        editor.vertex_flags = np.zeros(v, np.int64) if v else editor.vertex_flags
        editor.triangle_flags = np.zeros(t, np.int64) if t else editor.triangle_flags
        editor.group_flags = np.zeros(len(scene.groups), np.int64)
        editor.joint_flags = np.zeros(joint_count, np.int64)
    return scene


def _draw_editor(draw: st.DrawFn, scene: Scene) -> None:
    editor: EditorData = scene.editor
    v, t, p = scene.vertex_count, scene.triangle_count, len(scene.points)

    def flag_array(n: int, top: int) -> np.ndarray:
        return np.array(draw(st.lists(st.integers(0, top), min_size=n, max_size=n)), np.int64)

    editor.vertex_flags = flag_array(v, 7)
    editor.triangle_flags = flag_array(t, 3)
    editor.group_flags = flag_array(len(scene.groups), 3)
    editor.joint_flags = flag_array(len(scene.joints), 3)
    if p:
        editor.point_flags = flag_array(p, 3)
        editor.point_types = np.array(draw(st.lists(st.integers(-(2**31), 2**31 - 1),
                                                    min_size=p, max_size=p)), np.int64)
    for _ in range(draw(st.integers(0, 2))):
        editor.projections.append(Projection(
            name=draw(texts(9)), type=draw(st.integers(0, 3)),
            position=draw(f32_values((3,), 50.0)), up=draw(f32_values((3,), 5.0)),
            seam=draw(f32_values((3,), 5.0)), range=draw(f32_values((4,), 2.0))))
    if editor.projections and t:
        editor.triangle_projections = np.array(
            draw(st.lists(st.integers(-1, len(editor.projections) - 1), min_size=t,
                          max_size=t)), np.int64)
    for view in sorted(draw(st.sets(st.integers(0, 5), max_size=2))):
        editor.canvas_backgrounds.append(CanvasBackground(
            view=view, scale=draw(st.floats(0.5, 100, width=32)),
            center=draw(f32_values((3,), 50.0)), path=f".\\bg{view}.png"))
    if draw(st.booleans()):
        editor.unknown_sections.append(RawSection(
            type_word=0x4000 | draw(st.integers(0x2000, 0x2FFF)),
            data=draw(st.binary(max_size=16))))
