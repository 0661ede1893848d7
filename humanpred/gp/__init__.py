"""Gaussian processes over windows of past states: the kernel of eq. (1), the exact GP (eqs. 2, 3, 6) and the
sparse variational GP (Titsias 2009), sharing one estimator contract (:mod:`humanpred.gp.base`) and one
hyperparameter object (:class:`Hyperparameters`)."""

from __future__ import annotations

from humanpred.gp.base import WindowGP
from humanpred.gp.exact import GP_FORMAT, GP_FORMAT_VERSION, TrajectoryGP
from humanpred.gp.hyperparameters import Hyperparameters
from humanpred.gp.optimize import FIT_INFO_KEYS
from humanpred.gp.sparse import SPARSE_GP_FORMAT, SPARSE_GP_FORMAT_VERSION, SparseTrajectoryGP

__all__ = [
    "FIT_INFO_KEYS",
    "GP_FORMAT",
    "GP_FORMAT_VERSION",
    "SPARSE_GP_FORMAT",
    "SPARSE_GP_FORMAT_VERSION",
    "Hyperparameters",
    "SparseTrajectoryGP",
    "TrajectoryGP",
    "WindowGP",
]
