"""The conversion layer: the pipeline (:mod:`.pipeline`), the scene transforms
(:mod:`.transforms`), the scene checks (:mod:`.checks`) and which option applies to
which format (:mod:`.applicability`)."""

from __future__ import annotations

from .applicability import ineffective_options, report_ineffective_options
from .checks import check_scene
from .pipeline import BACKENDS, backend_for, prepare_scene, read_scene, write_scene
from .transforms import TRANSFORMS, apply_transforms

__all__ = [
    "BACKENDS",
    "TRANSFORMS",
    "apply_transforms",
    "backend_for",
    "check_scene",
    "ineffective_options",
    "prepare_scene",
    "read_scene",
    "report_ineffective_options",
    "write_scene",
]
