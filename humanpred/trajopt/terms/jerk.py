"""Smoothness cost: the squared third difference (jerk) of the state sequence."""

from __future__ import annotations

import numpy as np

from humanpred.errors import InputError
from humanpred.trajopt.terms.base import CostTerm, CurvatureBlocks

__all__ = ["Jerk"]

_STENCIL = np.array([-1.0, 3.0, -3.0, 1.0])  # s_i, s_{i+1}, s_{i+2}, s_{i+3}


class Jerk(CostTerm):
    """Smoothness cost: weight * sum_i ||(s_{i+3} - 3 s_{i+2} + 3 s_{i+1} - s_i) / scale||^2.

    The sum runs over every third difference of S = (past window, X) that contains at least one decision
    state, so the observed past fixes the boundary. ``scale`` is the problem's metric scale (the GP's
    output scale in the default normalised metric), the same as the mean term's. Linear least squares:
    its Gauss-Newton curvature is exact.
    """

    name = "jerk"

    def __init__(self, weight: float = 1.0):
        if not (np.isfinite(weight) and weight >= 0):
            raise InputError(f"jerk weight must be finite and >= 0, got {weight}")
        self.weight = float(weight)

    def value_and_grad(self, S: np.ndarray, T: int, scale: np.ndarray) -> tuple[float, np.ndarray]:
        """S (T + D, d) -> cost and its gradient (T + D, d)."""
        g = np.zeros_like(S)
        if len(S) < 4:
            return 0.0, g
        J = S[3:] - 3 * S[2:-1] + 3 * S[1:-2] - S[:-3]  # (T + D - 3, d)
        start = max(T - 3, 0)  # rows before touch only the observed past
        J = J[start:] / scale
        val = self.weight * float(np.sum(J * J))
        Gj = 2.0 * self.weight * J / scale
        n = len(Gj)
        g[start + 3 : start + 3 + n] += Gj
        g[start + 2 : start + 2 + n] -= 3 * Gj
        g[start + 1 : start + 1 + n] += 3 * Gj
        g[start : start + n] -= Gj
        return val, g

    def curvature(self, S: np.ndarray, T: int, scale: np.ndarray) -> CurvatureBlocks | None:
        """Residual groups r_i = sqrt(weight) * third difference / scale (d,), each over S[i : i + 4]."""
        if len(S) < 4:
            return None
        d = S.shape[1]
        start = np.arange(max(T - 3, 0), len(S) - 3)
        blk = np.sqrt(self.weight) * _STENCIL[None, :, None] * np.eye(d)[:, None, :] / scale[:, None, None]
        return CurvatureBlocks(start, np.broadcast_to(blk, (len(start), d, 4, d)))

    @staticmethod
    def total(S: np.ndarray, T: int) -> float:
        """Unweighted sum of squared third differences (state units) over the same rows."""
        J = np.diff(S, n=3, axis=0)[max(T - 3, 0) :]
        return float(np.sum(J * J))
