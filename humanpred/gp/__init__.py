"""Gaussian processes over windows of past states: the kernel of eq. (1), the exact GP (eqs. 2, 3, 6) and the
sparse variational GP (Titsias 2009)."""

from __future__ import annotations

from humanpred.gp.exact import (  # noqa: F401
    GP_FORMAT,
    GP_FORMAT_VERSION,
    TrajectoryGP,
)
from humanpred.gp.sparse import (  # noqa: F401
    SPARSE_GP_FORMAT,
    SPARSE_GP_FORMAT_VERSION,
    SparseTrajectoryGP,
)

__all__ = [
    "GP_FORMAT",
    "GP_FORMAT_VERSION",
    "SPARSE_GP_FORMAT",
    "SPARSE_GP_FORMAT_VERSION",
    "SparseTrajectoryGP",
    "TrajectoryGP",
]
