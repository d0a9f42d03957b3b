"""Why a batch input failed: every failure code of the batch report, declared once.

These name the *failure* of an input (the error field of its report entry); the
diagnostics a conversion records along the way are report codes (:mod:`mm3d2x.codes`).
"""

from __future__ import annotations

from typing import Any

#: Failure code → what it means.
FAILURE_CODES: dict[str, str] = {
    "bad-magic": "the file does not start with its format's signature",
    "unsupported-version": "a format version or variant this reader cannot decode",
    "truncated": "data runs past the end of the file or of its section",
    "corrupt-data": "values that cannot be interpreted (offsets, indices, sizes)",
    "bad-format": "the file is not a valid file of its format",
    "bad-image": "a texture image that cannot be decoded",
    "unreadable-input": "the input cannot be read (missing, permissions, limits)",
    "bad-input": "the input was refused for another reason the message gives",
    "usage": "an option does not fit this input (an unknown clip, for example)",
    "unwritable-output": "an output file cannot be written",
    "output-collision": "an output file another input of the batch wrote; not replaced",
    "time-limit": "the conversion took longer than --timeout; its worker was replaced",
    "memory-limit": "the conversion needed more memory than --max-memory",
    "worker-crashed": "the worker process died (a crash in native code, typically)",
    "worker-lost": "the worker (or Dask) gave up on the task",
    "strict": "the conversion gave warnings and --strict counts them as failures",
    "internal": "an unexpected error in mm3d2x itself (please report it)",
}

#: Exception class name → failure code (the nearest base class decides).
EXCEPTION_CODES: dict[str, str] = {
    "BadMagicError": "bad-magic",
    "UnsupportedVersionError": "unsupported-version",
    "TruncatedError": "truncated",
    "CorruptDataError": "corrupt-data",
    "ImageError": "bad-image",
    "FormatError": "bad-format",
    "InputError": "unreadable-input",
    "UsageError": "usage",
    "OutputError": "unwritable-output",
    "ChildTimeoutError": "time-limit",
    "ChildMemoryError": "memory-limit",
    "ChildCrashedError": "worker-crashed",
    "MM3DError": "bad-input",
}


def failure(code: str, message: str, *, type: str = "MM3DError", file: str | None = None,
            section: str | None = None, offset: int | None = None) -> dict[str, Any]:
    """A failure record (``code``, ``type``, ``message``, ``file``, ``section``,
    ``offset``); ``code`` must be one of :data:`FAILURE_CODES`."""
    if code not in FAILURE_CODES:
        raise ValueError(f"undeclared batch failure code {code!r}")
    return {"code": code, "type": type, "message": message, "file": file,
            "section": section, "offset": offset}


def exception_code(exc: BaseException) -> str:
    """The failure code of an exception: its own class's, else its nearest base's."""
    for cls in type(exc).__mro__:
        if cls.__name__ in EXCEPTION_CODES:
            return EXCEPTION_CODES[cls.__name__]
    return "internal"
