"""The GP terms of eq. (5): the mean residual ||(s_{t+k+1} - m(w_k)) / u||^2 and the variance gamma v(w_k).

Both are :class:`DynamicsTerm` s: costs f(X, m, v) of the decision states X = S[T:] and the dynamics' prediction
(mean m_k (d,), latent variance v_k) of each window w_k = S[k : k + T]. Their gradient w.r.t. S follows by
the chain rule from three partial derivatives (w.r.t. X, m and v); :func:`dynamics_value_and_grad` makes one
dynamics call for all the terms of a problem (the mean's vector-Jacobian product, ``predict_next_vjp``, with
the sum of the terms' mean cotangents) and scatters each window's gradient onto the T states it contains.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from humanpred.trajopt.checks import check_gamma
from humanpred.trajopt.terms.base import CoordinateBlocks, CostTerm, CurvatureBlocks

if TYPE_CHECKING:
    from humanpred.dynamics.base import DifferentiableDynamics

__all__ = ["DynamicsTerm", "GPMean", "GPVariance", "windows_of", "dynamics_value_and_grad", "dynamics_curvature"]


def windows_of(S: np.ndarray, T: int) -> np.ndarray:
    """The D windows (D, T, d) of S (T + D, d): w_k = S[k : k + T] predicts S[T + k] = X[k]."""
    idx = np.arange(len(S) - T)[:, None] + np.arange(T)[None, :]
    return S[idx]


class DynamicsTerm(CostTerm):
    """A cost f(X, m, v) on the decision states X (D, d) and the dynamics' next-state means m (D, d) and
    latent variances v (D,) of the D windows. ``scale`` (d,) is the problem's metric scale u.

    Subclasses give the value and its partial derivatives; None stands for a zero partial."""

    def __init__(self, dynamics: DifferentiableDynamics):
        self.dynamics = dynamics

    @abstractmethod
    def value(self, X: np.ndarray, mean: np.ndarray, var: np.ndarray, scale: np.ndarray) -> float:
        """f(X, m, v)."""

    def grad_states(self, X: np.ndarray, mean: np.ndarray, scale: np.ndarray) -> np.ndarray | None:
        """df/dX (D, d) at fixed m, v."""
        return None

    def grad_mean(self, X: np.ndarray, mean: np.ndarray, scale: np.ndarray) -> np.ndarray | None:
        """df/dm (D, d), the cotangent of the dynamics' mean."""
        return None

    def grad_variance(self) -> float | None:
        """df/dv_k, the same for every window."""
        return None

    def curvature_from(self, dmean: np.ndarray, var: np.ndarray, T: int, scale: np.ndarray, weight: float
                       ) -> CurvatureBlocks | CoordinateBlocks | None:
        """A PSD curvature from the mean's Jacobian dmean (D, d, T, d) and the variances var (D,); ``weight``
        scales a curvature *model* (a term whose exact curvature is not PSD), 0 turns it off."""
        return None

    def value_and_grad(self, S: np.ndarray, T: int, scale: np.ndarray) -> tuple[float, np.ndarray]:
        val, gS, _, _ = dynamics_value_and_grad((self,), self.dynamics, S, T, scale)
        return val, gS

    def curvature(self, S: np.ndarray, T: int, scale: np.ndarray) -> CurvatureBlocks | CoordinateBlocks | None:
        """:meth:`curvature_from` at S (weight 1), from the dynamics' variances and mean Jacobian there."""
        W = windows_of(S, T)
        _, var = self.dynamics.predict_next(W)
        return self.curvature_from(self.dynamics.predict_next_mean_jacobian(W)[1], var, T, scale, 1.0)


class GPMean(DynamicsTerm):
    """Eq. (5)'s mean term sum_k ||(s_{t+k+1} - m(w_k)) / u||^2: the predicted states follow the dynamics'
    mean. Its Gauss-Newton curvature (each residual over the T + 1 states S[k : k + T + 1]) is PSD."""

    name = "mean"

    def value(self, X: np.ndarray, mean: np.ndarray, var: np.ndarray, scale: np.ndarray) -> float:
        R = (X - mean) / scale
        return float(np.sum(R * R))

    def grad_states(self, X: np.ndarray, mean: np.ndarray, scale: np.ndarray) -> np.ndarray:
        return 2.0 * ((X - mean) / scale / scale)

    def grad_mean(self, X: np.ndarray, mean: np.ndarray, scale: np.ndarray) -> np.ndarray:
        return -2.0 * (X - mean) / scale**2

    def curvature_from(self, dmean: np.ndarray, var: np.ndarray, T: int, scale: np.ndarray, weight: float
                       ) -> CurvatureBlocks:
        """Residual k = (S[T + k] - m(S[k : k + T])) / u over S[k : k + T + 1]; exact Jacobian, any weight."""
        D, d = dmean.shape[0], dmean.shape[1]
        Jm = np.empty((D, d, T + 1, d))
        Jm[:, :, :T, :] = -dmean / scale[None, :, None, None]
        Jm[:, :, T, :] = np.eye(d) / scale[:, None]
        return CurvatureBlocks(np.arange(D), Jm)


class GPVariance(DynamicsTerm):
    """Eq. (5)'s variance term gamma sum_k v(w_k) (normalised units, eq. 3): a preference for windows the
    dynamics know well. Its exact curvature is not PSD in general; :meth:`curvature_from` gives ``weight``
    times the dynamics' PSD model of it (``variance_curvature``)."""

    name = "variance"

    def __init__(self, dynamics: DifferentiableDynamics, gamma: float):
        super().__init__(dynamics)
        self.gamma = check_gamma(gamma)

    def value(self, X: np.ndarray, mean: np.ndarray, var: np.ndarray, scale: np.ndarray) -> float:
        return float(self.gamma * var.sum())

    def grad_variance(self) -> float:
        return self.gamma

    def curvature_from(self, dmean: np.ndarray, var: np.ndarray, T: int, scale: np.ndarray, weight: float
                       ) -> CoordinateBlocks | None:
        if not (self.gamma > 0 and weight > 0):
            return None
        return CoordinateBlocks(np.arange(len(var)), weight * self.gamma * self.dynamics.variance_curvature(var))


def dynamics_value_and_grad(terms: Sequence[DynamicsTerm], dynamics: DifferentiableDynamics, S: np.ndarray,
                            T: int, scale: np.ndarray, jacobian: bool = False
                            ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray | None]:
    """The terms' total value, its gradient w.r.t. S (T + D, d), the variances (D,) of the windows and, with
    ``jacobian``, the mean's Jacobian (D, d, T, d), from one dynamics call: the mean's vector-Jacobian product
    with the terms' summed cotangent (``predict_next_vjp``; no Jacobian: None), or the full Jacobians
    (``predict_next_with_gradients``)."""
    X, W = S[T:], windows_of(S, T)
    D = len(X)

    def cotangent(m: np.ndarray, v: np.ndarray) -> np.ndarray:
        parts = [g for g in (t.grad_mean(X, m, scale) for t in terms) if g is not None]
        return sum(parts[1:], parts[0]) if parts else np.zeros_like(m)

    dmean = None
    if jacobian:
        mean, var, dmean, dvar = dynamics.predict_next_with_gradients(W)
        GW = np.einsum("ki,kitj->ktj", cotangent(mean, var), dmean)
    else:
        mean, var, GW, dvar = dynamics.predict_next_vjp(W, cotangent)
    val = 0.0
    gS = np.zeros_like(S)
    for t in terms:
        val += t.value(X, mean, var, scale)
        gx = t.grad_states(X, mean, scale)
        if gx is not None:
            gS[T:] += gx
        gv = t.grad_variance()
        if gv is not None:
            GW = GW + gv * dvar
    for j in range(T):  # w_k[j] = S[k + j]: d/dw_k onto the states it contains
        gS[j : j + D] += GW[:, j]
    return val, gS, var, dmean


def dynamics_curvature(terms: Sequence[DynamicsTerm], dmean: np.ndarray, var: np.ndarray, T: int,
                       scale: np.ndarray, weight: float) -> list[CurvatureBlocks | CoordinateBlocks]:
    """The terms' curvature blocks from the mean's Jacobian dmean (D, d, T, d) and the variances var (D,) of
    the D windows; ``weight`` scales the curvature models (:meth:`DynamicsTerm.curvature_from`)."""
    return [c for c in (t.curvature_from(dmean, var, T, scale, weight) for t in terms) if c is not None]
