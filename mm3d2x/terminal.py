"""Text for a terminal: names inside a model must not reach it as control sequences.

A joint called ``"\\x1b]0;pwned\\x07"`` printed raw retitles the terminal (or worse);
every character that is not printable — C0 and C1 controls, DEL, bidirectional
overrides — is shown escaped instead.
"""

from __future__ import annotations

import unicodedata


def _escape(ch: str) -> str:
    code = ord(ch)
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"


def _unsafe(ch: str) -> bool:
    return unicodedata.category(ch) in ("Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp")


def printable(text: str, *, keep_newlines: bool = False) -> str:
    """``text`` with every control or invisible formatting character escaped
    (``\\n`` and ``\\t`` kept when ``keep_newlines``)."""
    kept = "\n\t" if keep_newlines else ""
    return "".join(_escape(ch) if _unsafe(ch) and ch not in kept else ch for ch in text)


def json_printable(text: str) -> str:
    """JSON text (as ``json.dumps(..., ensure_ascii=False)`` makes it) with the
    characters JSON leaves raw (DEL, C1 controls, bidirectional overrides) written as
    ``\\uXXXX`` escapes: the same JSON value, safe on a terminal."""
    return "".join(f"\\u{ord(ch):04x}" if _unsafe(ch) and ch not in "\n" else ch
                   for ch in text)
