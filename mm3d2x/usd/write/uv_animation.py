"""UV animations → an animated ``UsdTransform2d`` between each affected material's
``st`` reader and its texture (rotation in degrees, scale, translation), sampled on the
timeline wherever a key falls inside a clip, at the clip's bounds and in between."""

from __future__ import annotations

import numpy as np
from pxr import Gf, Sdf

from ... import anim
from ...report import Report
from ...scene import Scene, UvAnimation
from .materials import define_shader, shader_input, shader_output
from .specs import Author, T
from .timeline import Timeline

TRANSFORM_NAME = "UvTransform"


def author_uv_animations(author: Author, scene: Scene, materials: list[Sdf.Path],
                         timeline: Timeline, *, variants: bool, report: Report) -> None:
    if not scene.uv_animations:
        return
    if variants or not timeline.placements:
        report.warn("uv-animation-dropped", f"{len(scene.uv_animations)} UV animation(s) not "
                    "written: they run on the clips' clock, and this layout has no timeline")
        return
    claimed: dict[int, str] = {}
    for uv in scene.uv_animations:
        groups = [g for g in uv.groups.tolist() if 0 <= g < len(scene.groups)]
        for m in sorted({scene.groups[g].material for g in groups} - {None}):
            assert m is not None
            others = [i for i, g in enumerate(scene.groups)
                      if g.material == m and i not in groups]
            if m in claimed:
                report.warn("uv-animation-dropped", f"UV animation {uv.name!r}: material "
                            f"{m} is already animated by {claimed[m]!r}; not written twice")
                continue
            if others:
                report.info("uv-animation-shared-material", f"UV animation {uv.name!r} "
                            f"moves material {m}, which groups {others} share")
            if _author(author, materials[m], uv, timeline, scene):
                claimed[m] = uv.name
        if abs_scale_rotation := _scale_with_rotation(uv):
            report.info("uv-animation-approximated", f"UV animation {uv.name!r}: scale and "
                        f"rotation together ({abs_scale_rotation}); UsdTransform2d applies "
                        "scale then rotation, the source's matrix does not scale the "
                        "rotated u axis")


def _scale_with_rotation(uv: UvAnimation) -> str:
    if len(uv.rotation) and len(uv.scale) and np.any(np.asarray(uv.scale.values) != 1.0):
        return "both keyed"
    return ""


def _author(author: Author, material: Sdf.Path, uv: UvAnimation,
            timeline: Timeline, scene: Scene) -> bool:
    reader = material.AppendChild("StReader")
    texture = material.AppendChild("DiffuseTexture")
    if not author.layer.GetPrimAtPath(reader) or not author.layer.GetPrimAtPath(texture):
        return False  # an untextured material shows no coordinates
    xf = define_shader(author, material.AppendChild(TRANSFORM_NAME), "UsdTransform2d")
    shader_input(author, xf, "in", T.Float2).connect(reader.AppendProperty("outputs:result"))
    result = shader_output(author, xf, "result", T.Float2)
    shader_input(author, texture, "st", T.Float2).connect(result.path)
    rotation = shader_input(author, xf, "rotation", T.Float)
    scale = shader_input(author, xf, "scale", T.Float2)
    translation = shader_input(author, xf, "translation", T.Float2)
    tcps = timeline.time_codes_per_second
    for p in timeline.placements:
        duration = (p.end - p.start) / tcps
        times = _sample_times(uv, duration)
        angle, s, t = anim.uv_channels(uv, times)
        for k, time in enumerate(times.tolist()):
            code = p.start + time * tcps
            rotation.set(float(np.degrees(angle[k])), code)
            scale.set(Gf.Vec2f(float(s[k, 0]), float(s[k, 1])), code)
            translation.set(Gf.Vec2f(float(t[k, 0]), float(t[k, 1])), code)
    return True


def _sample_times(uv: UvAnimation, duration: float) -> np.ndarray:
    """Seconds within [0, duration]: the bounds, every key time in each period of the
    UV animation, and a sample δ before each key and before each period's end."""
    fps = float(uv.fps) if np.isfinite(uv.fps) and uv.fps > 0 else 0.0
    out = [0.0, duration]
    length = float(uv.length)
    if fps and np.isfinite(length) and length > 0:
        keys = np.unique(np.concatenate([np.asarray(tr.times, np.float64) for tr in
                                         (uv.rotation, uv.scale, uv.translation)] + [[0.0]]))
        period = length / fps
        n = int(np.ceil(duration / period)) + 1
        for k in range(n):
            base = k * period
            out.extend((base + keys / fps).tolist())
            out.extend((base + keys / fps - 1e-4 / fps).tolist())  # steps jump within δ
            out.append(base + period - 1e-4 / fps)
    t = np.unique(np.array(out))
    return t[(t >= 0) & (t <= duration)]
