"""Prim and joint names: USD identifiers, unique among siblings, originals kept."""

from __future__ import annotations

from collections.abc import Sequence

from ...naming import unique_names, usd_identifier


def prim_names(names: Sequence[str], *, reserved: Sequence[str] = ()) -> list[str]:
    """Valid, unique USD identifiers for ``names`` (in order), avoiding ``reserved``."""
    chosen = unique_names(list(reserved) + list(names), usd_identifier)
    return list(chosen[len(reserved):])


def prim_name(name: str) -> str:
    """One valid USD identifier for ``name``."""
    return usd_identifier(name)
