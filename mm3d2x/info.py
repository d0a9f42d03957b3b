"""``mm3d2x info``: what a model file holds, as text for people or JSON for scripts.

The JSON layout is versioned by :data:`INFO_SCHEMA`; README.md documents it. Fields are
only ever added within one schema version.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from . import anim
from .report import Report
from .scene import Interpolation, MaterialShading, Scene, SkeletalClip, Texture
from .textures import quoted

INFO_SCHEMA = 1

#: How the text listing names each ``format`` of the JSON document.
_FORMAT_NAMES = {"mm3d": "MM3D", "gltf": "glTF", "usd": "USD"}

_COUNT_KEYS = (
    "vertices",
    "triangles",
    "groups",
    "materials",
    "textures",
    "joints",
    "points",
    "skeletal_clips",
    "frame_clips",
)


def _finite(value: float) -> float | None:
    """JSON has no NaN/inf: such stored values are shown as null."""
    return float(value) if math.isfinite(value) else None


def _uniform_times(times: object) -> bool:
    """Whether frame i is at time i (always so when a clip stores no time table)."""
    if times is None:
        return True
    import numpy as np

    t = np.asarray(times, dtype=np.float64)
    return bool(np.array_equal(t, np.arange(t.size, dtype=np.float64)))


def _texture_state(texture: Texture) -> dict[str, Any]:
    """``path`` as stored, ``resolved`` (absolute) file, ``found``, ``embedded``: an image
    the source file carries inside itself is found without a file of its own."""
    resolved = os.path.abspath(texture.resolved) if texture.resolved is not None else None
    embedded = texture.data is not None
    return {"path": texture.path, "resolved": resolved,
            "found": resolved is not None or embedded, "embedded": embedded}


def _actual_counts(scene: Scene) -> dict[str, int]:
    return {
        "vertices": scene.vertex_count,
        "triangles": scene.triangle_count,
        "groups": len(scene.groups),
        "materials": len(scene.materials),
        "textures": len(scene.textures),
        "joints": len(scene.joints),
        "points": len(scene.points),
        "skeletal_clips": len(scene.skeletal_clips),
        "frame_clips": len(scene.frame_clips),
    }


def rest_bounding_box(scene: Scene) -> dict[str, list[float]] | None:
    """``min``, ``max`` and ``size`` of the rest-pose vertices (finite ones), in model
    units as the file holds them; ``None`` without vertices."""
    positions = np.asarray(scene.positions, dtype=np.float64).reshape(-1, 3)
    positions = positions[np.isfinite(positions).all(axis=1)]
    if not len(positions):
        return None
    lo, hi = positions.min(axis=0), positions.max(axis=0)
    return {"min": [float(v) for v in lo], "max": [float(v) for v in hi],
            "size": [float(v) for v in hi - lo]}


def describe(scene: Scene, report: Report, *, legacy_loop: bool = True) -> dict[str, Any]:
    """The ``--json`` document for a scene read with ``report``."""
    actual = _actual_counts(scene)
    declared = scene.source.declared_counts
    counts = {k: int(declared.get(k, actual[k])) if declared else actual[k] for k in _COUNT_KEYS}
    scratch = Report(file=report.file)  # evaluator notes (fps fallbacks...) for this listing
    parents: list[int] = (
        [int(p) for p in anim.joint_parents(scene, scratch)] if scene.joints else []
    )
    joints = [
        {
            "index": i,
            "name": j.name,
            "parent": int(j.parent),
            "effective_parent": int(parents[i]),
            "rotation": [float(v) for v in j.rotation],
            "translation": [float(v) for v in j.translation],
            "scale": [float(v) for v in j.scale],
        }
        for i, j in enumerate(scene.joints)
    ]
    clips = []
    for cid, clip in scene.clips():
        entry: dict[str, Any] = {
            "id": cid,
            "name": clip.name,
            "kind": clip.kind,
            "fps": _finite(clip.fps),
            "effective_fps": anim.clip_fps(clip, scratch),
            "frames": int(clip.frame_count),
            "duration": anim.clip_duration(clip, scratch),
            "loop": bool(clip.loop),
            "effective_loop": anim.effective_loop(scene, clip, legacy_loop=legacy_loop),
            "playback": clip.playback.value,
            "length": None if clip.length is None else _finite(clip.length),
            "uniform_frame_times": _uniform_times(clip.frame_times),
        }
        if isinstance(clip, SkeletalClip):
            entry["rotation_keys"] = sum(len(k.rotation) for k in clip.keys.values())
            entry["translation_keys"] = sum(len(k.translation) for k in clip.keys.values())
            entry["scale_keys"] = sum(len(k.scale) for k in clip.keys.values())
            entry["step_keys"] = sum(int((t.modes() == Interpolation.STEP).sum())
                                     for k in clip.keys.values()
                                     for t in (k.rotation, k.translation, k.scale))
            entry["animated_joints"] = sorted(int(j) for j in clip.keys)
            entry["vertex_frames"] = clip.morph is not None
        clips.append(entry)
    textures = [{"index": i, **_texture_state(t)} for i, t in enumerate(scene.textures)]
    materials = []
    for i, m in enumerate(scene.materials):
        tex = scene.textures[m.texture] if m.texture is not None else None
        materials.append(
            {
                "index": i,
                "name": m.name,
                "shading": MaterialShading(m.shading).name.lower(),
                "diffuse": [float(v) for v in m.diffuse],
                "shininess": _finite(m.shininess),
                "clamp_s": m.clamp_s,
                "clamp_t": m.clamp_t,
                "texture": None
                if tex is None
                else {"index": m.texture, **_texture_state(tex)},
            }
        )
    groups = [
        {
            "index": i,
            "name": g.name,
            "triangles": int(g.triangles.size),
            "material": g.material,
            "smoothness": g.smoothness,
            "smooth_angle": g.smooth_angle,
        }
        for i, g in enumerate(scene.groups)
    ]
    points = [
        {
            "index": i,
            "name": p.name,
            "position": [float(v) for v in p.position],
            "joints": [int(j) for j in scene.point_influences.joints[i] if j >= 0]
            if i < len(scene.point_influences)
            else [],
        }
        for i, p in enumerate(scene.points)
    ]
    sections = [
        {
            "name": s.name,
            "type": s.type_word,
            "code": s.code,
            "offset": s.offset,
            "count": s.count,
            "element_size": s.element_size,
            "size": s.size,
        }
        for s in scene.source.sections
    ]
    return {
        "schema": INFO_SCHEMA,
        "file": str(scene.source.path) if scene.source.path else report.file,
        "format": scene.source.format.lower(),
        "version": scene.source.version,
        "magic": scene.source.magic or None,
        "name": scene.name,
        "counts": counts,
        "bounding_box": rest_bounding_box(scene),
        "up_axis": scene.up_axis,
        "meters_per_unit": scene.meters_per_unit,
        "sections": sections,
        "joints": joints,
        "clips": clips,
        "groups": groups,
        "materials": materials,
        "textures": textures,
        "points": points,
        "metadata": [[k, v] for k, v in scene.metadata],
        "uv_animations": [
            {"name": u.name, "groups": [int(g) for g in u.groups], "fps": _finite(u.fps),
             "length": _finite(u.length), "loop": u.loop,
             "keys": len(u.rotation) + len(u.scale) + len(u.translation)}
            for u in scene.uv_animations
        ],
        "corner_colors": scene.corner_colors is not None,
        "additive_materials": [i for i, m in enumerate(scene.materials) if m.additive],
        "warnings": [
            {
                "severity": e.severity,
                "code": e.code,
                "message": e.message,
                "section": e.section,
                "offset": e.offset,
            }
            for e in list(report) + list(scratch)
            if e.severity != "info"
        ],
    }


def _joint_tree_lines(doc: dict[str, Any]) -> list[str]:
    children: dict[int, list[int]] = {}
    for j in doc["joints"]:
        children.setdefault(j["effective_parent"], []).append(j["index"])
    lines: list[str] = []

    def walk(index: int, depth: int) -> None:
        joint = doc["joints"][index]
        lines.append(f"    {'  ' * depth}{joint['name'] or '(unnamed)'} [{index}]")
        for child in children.get(index, []):
            walk(child, depth + 1)

    for root in children.get(-1, []):
        walk(root, 0)
    return lines


def format_text(doc: dict[str, Any]) -> str:
    """A readable summary of :func:`describe`'s document."""
    c = doc["counts"]
    magic = f" ({doc['magic']})" if doc.get("magic") else ""
    out = [
        f"{doc['file']}: {_FORMAT_NAMES.get(doc['format'], doc['format'])} {doc['version']}"
        f"{magic}",
        "  counts: " + ", ".join(f"{k.replace('_', ' ')} {c[k]}" for k in _COUNT_KEYS),
    ]
    box = doc.get("bounding_box")
    if box is not None:
        def triple(v: list[float]) -> str:
            return "(" + ", ".join(f"{x:.6g}" for x in v) + ")"

        units = (f", {doc['meters_per_unit']:g} m per unit" if doc.get("meters_per_unit")
                 else "")
        out.append(f"  rest bounding box: min {triple(box['min'])}, max {triple(box['max'])}, "
                   f"size {triple(box['size'])}; up axis {doc['up_axis'].upper()}{units}")
    if doc["sections"]:
        out.append("  sections:")
        for s in doc["sections"]:
            size = f", element size {s['element_size']}" if s["element_size"] is not None else ""
            count = f", count {s['count']}" if s["count"] is not None else ""
            out.append(
                f"    0x{s['type']:04X} {s['name']:<24} offset {s['offset']}{count}{size}"
            )
    if doc["joints"]:
        out.append("  joints:")
        out.extend(_joint_tree_lines(doc))
    if doc["clips"]:
        out.append("  clips:")
        for cl in doc["clips"]:
            loop = "loop" if cl["effective_loop"] else "once"
            stored = "" if cl["loop"] == cl["effective_loop"] else f" (stored loop={int(cl['loop'])})"
            keys = ""
            if cl["kind"] == "skeletal":
                keys = f", {cl['rotation_keys']} rotation + {cl['translation_keys']} translation keys"
                if cl["scale_keys"]:
                    keys += f" + {cl['scale_keys']} scale keys"
                if cl["step_keys"]:
                    keys += f" ({cl['step_keys']} stepped)"
                if cl["vertex_frames"]:
                    keys += ", with vertex frames"
            if cl["playback"] != "nlerp-loop":
                keys += f", per-key interpolation, length {cl['length']:g} frames"
                if not cl["uniform_frame_times"]:
                    keys += ", uneven frame times"
            fps = cl["fps"] if cl["fps"] is not None else "invalid"
            out.append(
                f"    {cl['id']:<12} {cl['kind']:<8} {cl['name']!r}: {cl['frames']} frames @ {fps} fps, "
                f"{cl['duration']:.3f} s, {loop}{stored}{keys}"
            )
    if doc["materials"]:
        out.append("  materials:")
        for m in doc["materials"]:
            tex = m["texture"]
            t = ""
            if tex is not None:
                state = "embedded" if tex["embedded"] else "found" if tex["found"] else "MISSING"
                t = f", texture {quoted(tex['path'])} {state}"
            out.append(f"    [{m['index']}] {m['name']!r} ({m['shading']}){t}")
    if doc["points"]:
        out.append("  points: " + ", ".join(repr(p["name"]) for p in doc["points"]))
    if doc["metadata"]:
        out.append("  metadata: " + ", ".join(f"{k}={v}" for k, v in doc["metadata"]))
    for u in doc.get("uv_animations", []):
        out.append(f"  uv animation {u['name']!r}: groups {u['groups']}, {u['keys']} keys, "
                   f"{u['length']} frames @ {u['fps']} fps")
    if doc.get("corner_colors"):
        out.append("  triangle corner colours: yes")
    if doc.get("additive_materials"):
        out.append(f"  additive materials: {doc['additive_materials']}")
    if doc["warnings"]:
        out.append(f"  warnings ({len(doc['warnings'])}):")
        for w in doc["warnings"]:
            where = f" [{w['section']} @ {w['offset']}]" if w["section"] else ""
            out.append(f"    {w['severity']}: {w['message']}{where} ({w['code']})")
    return "\n".join(out)
