"""Why a batch input failed: the failure record of its report entry.

The codes are declared in the report-code registry (:mod:`mm3d2x.codes`, the area
:data:`~mm3d2x.codes.FAILURE`); an :class:`~mm3d2x.report.MM3DError` names its own
as its class's ``code``, so a batch records the code a single-file error object carries.
"""

from __future__ import annotations

from typing import Any

from ..codes import failure_codes
from ..report import MM3DError


def failure(code: str, message: str, *, type: str = "MM3DError", file: str | None = None,
            section: str | None = None, offset: int | None = None) -> dict[str, Any]:
    """A failure record (``code``, ``type``, ``message``, ``file``, ``section``,
    ``offset``); ``code`` must be one of :func:`mm3d2x.codes.failure_codes`."""
    if code not in failure_codes():
        raise ValueError(f"undeclared batch failure code {code!r}")
    return {"code": code, "type": type, "message": message, "file": file,
            "section": section, "offset": offset}


def exception_code(exc: BaseException) -> str:
    """The failure code of an exception: its MM3DError class's ``code``, else
    ``internal`` (an exception outside the family is a defect of mm3d2x)."""
    return exc.code if isinstance(exc, MM3DError) else "internal"
