"""Length units of mocap files: the one ``units=`` value every loader takes, and its parser.

A unit is a name of :data:`UNITS` (``"m"``, ``"cm"``, ``"mm"``, ``"inch"``, ``"cmu"``) or a positive number of
metres per file unit; ``None`` lets the loader detect it (from the file's own statement, as C3D's
``POINT:UNITS`` and ASF's ``:units length``, or from the body's size, as for BVH). On the command line the
same value is ``--units NAME|METRES_PER_UNIT``.
"""

from __future__ import annotations

import math

from humanpred.errors import InputError

#: unit name -> (how messages write it, metres per unit)
UNITS: dict[str, tuple[str, float]] = {
    "m": ("metres", 1.0),
    "cm": ("centimetres", 0.01),
    "mm": ("millimetres", 0.001),
    "inch": ("inches", 0.0254),
    "cmu": ("CMU ASF units (1/0.45 inch)", 0.0254 / 0.45),
}

#: the command-line option of the same value, for messages that name the override
CLI_OPTION = "--units"

Units = str | float | None


def metres_per_unit(units: Units, what: str = "units") -> float | None:
    """``units`` as metres per file unit; None stays None (the loader detects the unit).

    Args:
        units: a name of :data:`UNITS`, a positive finite number of metres per unit, a string holding one
            (``"0.01"``, as the command line gives it), or None.
        what: how the message names the value (``"units"``, ``"--units"``).

    Raises:
        InputError: an unknown name or a number that is not positive and finite; the message lists the names.
    """
    if units is None:
        return None
    names = ", ".join(UNITS)
    if isinstance(units, str):
        key = units.strip().lower()
        if key in UNITS:
            return UNITS[key][1]
        try:
            value = float(key)
        except ValueError:
            raise InputError(f"{what}={units!r} is not a unit; give one of {names} or metres per unit "
                             "(e.g. 0.01 for centimetres)") from None
    elif isinstance(units, (int, float)) and not isinstance(units, bool):
        value = float(units)
    else:
        raise InputError(f"{what} must be a unit name ({names}) or metres per unit, got {type(units).__name__}")
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"{what}={units!r}: metres per unit must be a positive finite number (or one of {names})")
    return value
