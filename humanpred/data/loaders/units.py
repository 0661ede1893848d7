"""Length units of mocap files: the one ``units=`` value every loader takes, and its parser.

A unit is a name of :data:`UNITS` (``"m"``, ``"cm"``, ``"mm"``, ``"inch"``, ``"cmu"``) or a positive number of
metres per file unit; ``None`` lets the loader detect it (from the file's own statement, as C3D's
``POINT:UNITS`` and ASF's ``:units length``, or from the body's size, as for BVH). On the command line the
same value is ``--units NAME|METRES_PER_UNIT``.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator
from contextlib import contextmanager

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


class DetectedUnitWarning(UserWarning):
    """A loader took a file's length unit from the body's size (the file does not state it)."""


def warn_detected_unit(path: object, unit: str, metres: float, reason: str) -> None:
    """Warn that ``path``'s unit was detected (:class:`DetectedUnitWarning`; one line per source under
    :func:`units_reported_once`)."""
    warnings.warn(DetectedUnitWarning(f"{path}: units taken as {UNITS[unit][0]} ({metres:.5g} m per unit): {reason}; "
                                      f"to override, give {CLI_OPTION} NAME|METRES_PER_UNIT (units= in Python)"),
                  stacklevel=3)


@contextmanager
def units_reported_once(source: object) -> Iterator[None]:
    """Inside, each file's :class:`DetectedUnitWarning` is held back; on leaving, one warning per detected unit
    says how many files of ``source`` it was taken for. Other warnings pass through unchanged."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    per_unit: dict[str, list[str]] = {}
    for w in caught:
        if issubclass(w.category, DetectedUnitWarning):
            text = str(w.message)
            rest = text.partition(": units taken as ")[2]
            per_unit.setdefault(rest.split(":", 1)[0], []).append(text)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    for texts in per_unit.values():
        first = texts[0].partition(": units taken as ")[2]
        files = f"{len(texts)} file(s)" if len(texts) > 1 else "1 file"
        warnings.warn(DetectedUnitWarning(f"{source} ({files}): units taken as {first}"), stacklevel=3)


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
