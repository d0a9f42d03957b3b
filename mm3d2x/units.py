"""Length units: what one model unit is, in metres (``--units``)."""

from __future__ import annotations

import math

from .report import UsageError

#: Unit names ``--units`` accepts → metres per unit.
UNIT_METERS: dict[str, float] = {
    "m": 1.0,
    "cm": 0.01,
    "mm": 0.001,
    "in": 0.0254,
    "ft": 0.3048,
}


def meters_per_unit(value: str | float) -> float:
    """Metres per model unit for a unit name (``m``, ``cm``, ``mm``, ``in``, ``ft``) or
    a positive number of metres."""
    if isinstance(value, str):
        key = value.strip().lower()
        if key in UNIT_METERS:
            return UNIT_METERS[key]
        try:
            number = float(key)
        except ValueError:
            names = ", ".join(UNIT_METERS)
            raise UsageError(f"units must be one of {names} or a number of metres per unit, "
                             f"not {value!r}") from None
    else:
        number = float(value)
    if not (math.isfinite(number) and number > 0.0):
        raise UsageError(f"units must be a positive number of metres per unit, not {value!r}")
    return number
