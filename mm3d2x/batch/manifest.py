"""The manifest of an output folder: what each output was made from, so a later batch
skips the inputs whose outputs are still up to date.

An output is up to date when its entry records the same converter version and
options, the input's bytes still hash the same, every texture it resolved still hashes
the same (and every texture it could not find is still not found), and every file it
wrote still exists with its recorded hash. The file is rewritten atomically, so an
interrupted batch leaves the previous or the next version, never a torn one.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import __version__
from .task import sha256_file

MANIFEST_NAME = ".mm3d2x-manifest.json"
SCHEMA = 1


def options_digest(options: dict[str, Any]) -> str:
    """A stable hash of conversion options (paths as strings, keys sorted)."""
    text = json.dumps(options, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass
class Entry:
    """How one output (main file plus side files) was made."""

    input: str
    input_sha256: str
    options_sha256: str
    files: dict[str, str]
    textures: dict[str, str] = field(default_factory=dict)
    missing_textures: list[str] = field(default_factory=list)
    #: The warnings the conversion gave (repeated when the output is skipped, so
    #: ``strict`` judges an up-to-date output as it judged the conversion).
    warnings: list[dict[str, Any]] = field(default_factory=list)
    converter: str = __version__


class Manifest:
    """Entries keyed by an output's path relative to the output folder."""

    def __init__(self, out_dir: Path, entries: dict[str, Entry] | None = None) -> None:
        self.out_dir = Path(out_dir)
        self.entries: dict[str, Entry] = entries or {}
        self._hashes: dict[Path, str | None] = {}

    @property
    def path(self) -> Path:
        return self.out_dir / MANIFEST_NAME

    @classmethod
    def load(cls, out_dir: Path) -> Manifest:
        """The folder's manifest; an absent, unreadable or foreign one counts as empty
        (everything is redone)."""
        manifest = cls(out_dir)
        try:
            doc = json.loads(manifest.path.read_text(encoding="utf-8"))
            if doc.get("schema") == SCHEMA:
                for key, raw in doc.get("outputs", {}).items():
                    manifest.entries[key] = Entry(**raw)
        except (OSError, ValueError, TypeError, AttributeError):
            manifest.entries = {}
        return manifest

    def save(self) -> None:
        doc = {"schema": SCHEMA, "outputs": {
            key: vars(entry) for key, entry in sorted(self.entries.items())}}
        text = json.dumps(doc, indent=1, sort_keys=True) + "\n"
        fd, tmp = tempfile.mkstemp(prefix=".mm3d2x-manifest.", suffix=".tmp", dir=self.out_dir)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
            os.replace(tmp, self.path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def hash_of(self, path: Path) -> str | None:
        """SHA-256 of a file (``None`` when missing), computed once per batch."""
        if path not in self._hashes:
            try:
                self._hashes[path] = sha256_file(path) if path.is_file() else None
            except OSError:
                self._hashes[path] = None
        return self._hashes[path]

    def up_to_date(self, output: str, source: Path, options_sha256: str,
                   still_missing: Any = None) -> bool:
        """Whether ``output`` can be skipped (see the module docstring).
        ``still_missing(stored_path) -> bool`` checks a texture that was not found."""
        entry = self.entries.get(output)
        if entry is None or entry.converter != __version__:
            return False
        if entry.options_sha256 != options_sha256:
            return False
        if self.hash_of(Path(source)) != entry.input_sha256:
            return False
        if any(self.hash_of(Path(p)) != sha for p, sha in entry.textures.items()):
            return False
        if entry.missing_textures and (still_missing is None or not all(
                still_missing(p) for p in entry.missing_textures)):
            return False
        return all(self.hash_of(self.out_dir / rel) == sha for rel, sha in entry.files.items())

    def record(self, output: str, entry: Entry) -> None:
        self.entries[output] = entry
