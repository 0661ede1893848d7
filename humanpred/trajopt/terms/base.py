"""The plug-in points of trajectory optimisation: cost terms and constraint terms (pink's Task and mink's
Limit are the model: a term is data plus its value and derivatives; the solvers know nothing else about it).

Every term works on the decision states X (D, d) (the predicted states s_{t+1..t+D}, state units) or on the
full sequence S (T + D, d) = (observed past window, X):

- :class:`CostTerm`: a value and its gradient w.r.t. S, and optionally its Gauss-Newton curvature as
  :class:`CurvatureBlocks` (what the structured SQP solver assembles into its banded Hessian). The GP mean
  and variance of eq. (5) are cost terms too (:mod:`humanpred.trajopt.terms.dynamics`).
- :class:`ConstraintTerm`: a residual c(X) and its Jacobian (m, D, d); :class:`EqualityConstraint`
  (c = 0) and :class:`InequalityConstraint` (c >= 0) tell the solvers which kind it is.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from humanpred.kinematics.model import HumanModel

__all__ = ["CostTerm", "ConstraintTerm", "EqualityConstraint", "InequalityConstraint", "CurvatureBlocks",
           "CoordinateBlocks"]


@dataclass(frozen=True)
class CurvatureBlocks:
    """A PSD curvature sum_g 2 J_g^T J_g of residual groups that each touch ``width`` consecutive rows of S.

    Attributes:
        start: (G,) row of S of the first state each group touches.
        jacobian: (G, r, width, d) d(residuals of group g)/d(S[start_g : start_g + width]), state units.
    """

    start: np.ndarray
    jacobian: np.ndarray


@dataclass(frozen=True)
class CoordinateBlocks:
    """A PSD curvature that couples states in time but not coordinates: for each group g and coordinate j,
    H[(start_g + t1, j), (start_g + t2, j)] += blocks[g, j, t1, t2] (the Hessian itself, state units).

    Attributes:
        start: (G,) row of S of the first state each group touches.
        blocks: (G, d, width, width) symmetric PSD blocks.
    """

    start: np.ndarray
    blocks: np.ndarray


class CostTerm(ABC):
    """A cost added to eq. (5). Subclasses set ``name`` (the key in ``TrajOptResult.cost_terms``)."""

    name: str = "cost"
    #: the human model the term evaluates (None: works on the state coordinates)
    model: HumanModel | None = None

    @abstractmethod
    def value_and_grad(self, S: np.ndarray, T: int, scale: np.ndarray) -> tuple[float, np.ndarray]:
        """S (T + D, d) -> value and gradient (T + D, d); ``scale`` (d,) is the problem's metric scale."""

    def curvature(self, S: np.ndarray, T: int, scale: np.ndarray) -> CurvatureBlocks | None:
        """A positive semi-definite (Gauss-Newton) curvature of the term, or None (taken as zero)."""
        return None

    def validate(self, d: int) -> None:  # noqa: B027 (optional hook: most terms work on any d)
        """Raise InputError if the term cannot work on d-dimensional states."""


class ConstraintTerm(ABC):
    """A constraint on the decision states. Subclass :class:`EqualityConstraint` or
    :class:`InequalityConstraint`."""

    model: HumanModel | None = None

    @abstractmethod
    def residual(self, X: np.ndarray) -> np.ndarray:
        """X (D, d) -> (m,) residual (metres or state units)."""

    @abstractmethod
    def jacobian(self, X: np.ndarray) -> np.ndarray:
        """X (D, d) -> (m, D, d) d residual / d X."""

    def validate(self, d: int) -> None:  # noqa: B027 (optional hook: most terms work on any d)
        """Raise InputError if the term cannot work on d-dimensional states."""


class EqualityConstraint(ConstraintTerm):
    """residual(X) = 0."""


class InequalityConstraint(ConstraintTerm):
    """residual(X) >= 0."""
