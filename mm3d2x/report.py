"""Diagnostics: the exception family and the report returned with every result.

Errors stop a read or write; everything recoverable becomes a :class:`ReportEntry`
in a :class:`Report`. Nothing in the package prints.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Literal

Severity = Literal["error", "warning", "info"]


class MM3DError(Exception):
    """Base of every error mm3d2x raises on bad input or unusable output.

    ``file``, ``section`` and ``offset`` locate the problem when known; the message
    names all three so a one-line print is enough for a user.
    """

    exit_code = 1
    #: Why the input failed, as the error object and a batch report name it (one of
    #: :func:`mm3d2x.codes.failure_codes`); a subclass without its own inherits its base's.
    code = "bad-input"

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        section: str | None = None,
        offset: int | None = None,
    ) -> None:
        self.reason = message
        self.file = file
        self.section = section
        self.offset = offset
        super().__init__(self._compose())

    def _compose(self) -> str:
        where = []
        if self.file:
            where.append(str(self.file))
        if self.section:
            where.append(f"section {self.section}")
        if self.offset is not None:
            where.append(f"offset {self.offset}")
        return (": ".join([", ".join(where), self.reason])) if where else self.reason

    def with_file(self, file: str) -> MM3DError:
        """Fill in the file name when the raiser did not know it."""
        if not self.file:
            self.file = file
            self.args = (self._compose(),)
        return self


class FormatError(MM3DError):
    """The input is not a valid file of its format (bad magic, corrupt data...)."""

    code = "bad-format"


class BadMagicError(FormatError):
    """The file does not start with a known MM3D magic."""

    code = "bad-magic"


class UnsupportedVersionError(FormatError):
    """A major version (or a format variant) this reader cannot decode."""

    code = "unsupported-version"


class TruncatedError(FormatError):
    """Data runs past the end of the file or of its section."""

    code = "truncated"


class CorruptDataError(FormatError):
    """Values that cannot be interpreted (bad offsets, indices, sizes)."""

    code = "corrupt-data"


class InputError(MM3DError):
    """The input cannot be read at all (missing file, permissions)."""

    code = "unreadable-input"


class UsageError(MM3DError):
    """Bad options or arguments from the caller."""

    exit_code = 2
    code = "usage"


class OutputError(MM3DError):
    """The output cannot be written (folder missing, permissions, disk full)."""

    exit_code = 3
    code = "unwritable-output"


@dataclass(frozen=True)
class ReportEntry:
    """One diagnostic: what happened and where."""

    severity: Severity
    code: str
    message: str
    file: str | None = None
    section: str | None = None
    offset: int | None = None

    def __str__(self) -> str:
        where = []
        if self.file:
            where.append(self.file)
        if self.section:
            where.append(f"section {self.section}")
        if self.offset is not None:
            where.append(f"offset {self.offset}")
        prefix = ", ".join(where)
        return f"{self.severity}: {prefix + ': ' if prefix else ''}{self.message} [{self.code}]"


@dataclass
class Report:
    """Ordered diagnostics of one read, write or conversion.

    ``file`` is used for entries that do not name their own file.
    """

    file: str | None = None
    entries: list[ReportEntry] = field(default_factory=list)

    def add(
        self,
        severity: Severity,
        code: str,
        message: str,
        *,
        section: str | None = None,
        offset: int | None = None,
        file: str | None = None,
    ) -> None:
        self.entries.append(
            ReportEntry(severity, code, message, file or self.file, section, offset)
        )

    def warn(self, code: str, message: str, **where: Any) -> None:
        """Record a recoverable oddity."""
        self.add("warning", code, message, **where)

    def info(self, code: str, message: str, **where: Any) -> None:
        """Record a fact worth knowing (a choice made, something dropped on purpose)."""
        self.add("info", code, message, **where)

    def error(self, code: str, message: str, **where: Any) -> None:
        """Record a serious problem that did not stop the work."""
        self.add("error", code, message, **where)

    def extend(self, other: Report) -> None:
        self.entries.extend(other.entries)

    @property
    def warnings(self) -> list[ReportEntry]:
        return [e for e in self.entries if e.severity == "warning"]

    @property
    def errors(self) -> list[ReportEntry]:
        return [e for e in self.entries if e.severity == "error"]

    def codes(self) -> list[str]:
        return [e.code for e in self.entries]

    def has(self, code: str) -> bool:
        return any(e.code == code for e in self.entries)

    def to_dict(self) -> dict[str, Any]:
        return {"file": self.file, "entries": [asdict(e) for e in self.entries]}

    def __iter__(self):  # type: ignore[no-untyped-def]
        return iter(self.entries)

    def __len__(self) -> int:
        return len(self.entries)
