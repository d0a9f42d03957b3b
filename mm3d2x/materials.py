"""Fixed-function (MM3D) ↔ metallic-roughness (glTF, UsdPreviewSurface) material values,
once for every backend.

MM3D materials are OpenGL fixed-function: ambient, diffuse, specular and emissive
colours and a Blinn-Phong exponent ``shininess`` in the program's range 0–128. The
metallic-roughness side is dielectric (metallic 0), base colour = diffuse RGB, emissive
= emissive RGB, and roughness = ``sqrt(2 / (n + 2))`` (the usual Blinn-Phong ↔ GGX
convention), so shininess 0 is fully rough (1) and 128 is ``sqrt(2/130)`` ≈ 0.124.
Both directions clamp to that range, so ``shininess_from_roughness(roughness_from_
shininess(n))`` returns ``n`` (within 1e-9) for every n in 0–128. Writers also keep the
original values (glTF ``extras``, USD ``customData``); readers prefer them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .scene import Material

#: The program's (and OpenGL's) shininess range.
SHININESS_MIN, SHININESS_MAX = 0.0, 128.0
#: Roughness of the shiniest material (shininess 128).
ROUGHNESS_MIN = math.sqrt(2.0 / (SHININESS_MAX + 2.0))


def roughness_from_shininess(shininess: float) -> float:
    """Blinn-Phong exponent (clamped to 0–128; non-finite: 0) → roughness in
    [:data:`ROUGHNESS_MIN`, 1]."""
    n = float(shininess) if math.isfinite(shininess) else SHININESS_MIN
    n = min(max(n, SHININESS_MIN), SHININESS_MAX)
    return math.sqrt(2.0 / (n + 2.0))


def shininess_from_roughness(roughness: float) -> float:
    """Roughness (clamped to [:data:`ROUGHNESS_MIN`, 1]; non-finite: 1) → the exponent in
    0–128: the exact inverse of :func:`roughness_from_shininess`."""
    r = float(roughness) if math.isfinite(roughness) else 1.0
    r = min(max(r, ROUGHNESS_MIN), 1.0)
    return float(min(max(2.0 / (r * r) - 2.0, SHININESS_MIN), SHININESS_MAX))


def _rgb(values: np.ndarray) -> tuple[float, float, float]:
    v = np.nan_to_num(np.asarray(values, np.float64)[:3], nan=0.0, posinf=1.0, neginf=0.0)
    r, g, b = (float(min(max(x, 0.0), 1.0)) for x in v)
    return r, g, b


@dataclass(frozen=True)
class MetallicRoughness:
    """A material as the metallic-roughness formats hold it."""

    base_color: tuple[float, float, float]
    emissive: tuple[float, float, float]
    roughness: float
    metallic: float = 0.0


def to_metallic_roughness(material: Material) -> MetallicRoughness:
    """The metallic-roughness values of a fixed-function material (colours clamped to
    0–1, as both formats require)."""
    return MetallicRoughness(_rgb(material.diffuse), _rgb(material.emissive),
                             roughness_from_shininess(material.shininess))


def from_metallic_roughness(name: str, values: MetallicRoughness, *,
                            alpha: float = 1.0) -> Material:
    """A fixed-function material from metallic-roughness values (ambient and specular
    keep their defaults: the metallic-roughness side has no such colours)."""
    mat = Material(name=name)
    mat.diffuse = np.array([*values.base_color, alpha], np.float64)
    mat.emissive = np.array([*values.emissive, 1.0], np.float64)
    mat.shininess = shininess_from_roughness(values.roughness)
    return mat
