"""What trajectory optimisation checks once, for the problem and the predictors alike: the variance weight,
the residual metric, and that the dynamics have what eq. (5) needs."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from humanpred.dynamics.base import DifferentiableDynamics
from humanpred.errors import InputError, UnknownNameError

__all__ = ["METRICS", "check_gamma", "check_metric", "check_differentiable"]

METRICS = ("normalized", "state")


def check_gamma(gamma: float) -> float:
    """gamma (the variance weight of eq. 5) as a float; InputError unless finite and >= 0."""
    try:
        g = float(gamma)
    except (TypeError, ValueError):
        raise InputError(f"gamma must be a number >= 0, got {gamma!r}") from None
    if not (np.isfinite(g) and g >= 0):
        raise InputError(f"gamma must be finite and >= 0, got {gamma}")
    return g


def check_metric(metric: str) -> str:
    """``metric`` if it is one of :data:`METRICS`, else UnknownNameError."""
    if metric not in METRICS:
        raise UnknownNameError("metric", metric, METRICS)
    return metric


def _protocol_members(protocol: type) -> list[str]:
    """The public members (methods, properties, attributes) a Protocol class and its parent protocols declare."""
    names: set[str] = set()
    for klass in protocol.__mro__[: protocol.__mro__.index(Protocol)]:
        names |= {n for n in (*vars(klass), *vars(klass).get("__annotations__", {})) if not n.startswith("_")}
    return sorted(names)


def check_differentiable(dynamics: object) -> None:
    """InputError naming what is missing unless ``dynamics`` is a :class:`DifferentiableDynamics` (eq. 5 needs
    the mean and variance with their derivatives; the LSTM has none)."""
    if isinstance(dynamics, DifferentiableDynamics):
        return
    missing = [n for n in _protocol_members(DifferentiableDynamics) if not hasattr(dynamics, n)]
    raise InputError(f"trajectory optimisation needs a DifferentiableDynamics (e.g. GPDynamics); "
                     f"{type(dynamics).__name__} lacks {', '.join(missing)}")
