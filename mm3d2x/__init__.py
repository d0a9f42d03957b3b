"""mm3d2x: Maverick / Misfit Model 3D (.mm3d) to glTF 2.0 and OpenUSD, and back.

>>> import mm3d2x
>>> scene, report = mm3d2x.read("model.mm3d")          # doctest: +SKIP
>>> mm3d2x.convert("model.mm3d", "model.glb")          # doctest: +SKIP
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .api import convert, read, write
from .options import Options
from .report import (
    BadMagicError,
    CorruptDataError,
    FormatError,
    InputError,
    MM3DError,
    OutputError,
    Report,
    ReportEntry,
    TruncatedError,
    UnsupportedVersionError,
    UsageError,
)
from .scene import Scene

__version__ = "0.1.0"

__all__ = [
    "BadMagicError",
    "CorruptDataError",
    "FormatError",
    "InputError",
    "MM3DError",
    "OutputError",
    "TruncatedError",
    "UnsupportedVersionError",
    "UsageError",
    "Options",
    "Report",
    "ReportEntry",
    "Scene",
    "__version__",
    "convert",
    "read",
    "vertex_positions",
    "write",
]

if TYPE_CHECKING:
    from .anim import vertex_positions


def __getattr__(name: str) -> Any:
    # The animation evaluator loads on first use: reading, writing and `info` of
    # models without clips never need it.
    if name == "vertex_positions":
        from .anim import vertex_positions

        return vertex_positions
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
