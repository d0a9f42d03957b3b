"""Batch conversion of whole model libraries: ``mm3d2x batch`` and :func:`convert_many`.

>>> from mm3d2x.batch import convert_many
>>> report = convert_many(["assets/"], "out", ["glb", "usdc"], jobs=2)   # doctest: +SKIP
>>> report.exit_code, [r.reason for r in report.failed]                  # doctest: +SKIP
"""

from __future__ import annotations

from .engine import BatchInterrupted, Progress, convert_many
from .executors import DaskExecutor, Executor, InlineExecutor
from .results import BatchReport, InputReport

__all__ = [
    "BatchInterrupted",
    "BatchReport",
    "DaskExecutor",
    "Executor",
    "InlineExecutor",
    "InputReport",
    "Progress",
    "convert_many",
]
