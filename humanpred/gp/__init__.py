"""Gaussian processes over windows of past states: the kernel of eq. (1) and the exact GP (eqs. 2, 3, 6)."""

from __future__ import annotations

from humanpred.gp.exact import (  # noqa: F401
    GP_FORMAT,
    GP_FORMAT_VERSION,
    TrajectoryGP,
)

__all__ = [
    "GP_FORMAT",
    "GP_FORMAT_VERSION",
    "TrajectoryGP",
]
