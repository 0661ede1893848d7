"""The next-state map of a fitted GPDynamics and its derivatives w.r.t. the window (eqs. 2, 3 and what eq. 5
needs).

    s_{t+1} = m0(w) + r(w) + s (out_mean + out_scale f(x)),   x = (w - r(w) - in_mean) / in_scale

with f the GP's normalised mean, r(w) the window encoding's reference, m0 the prior mean and s the residual
weight of the calibration. Every map around f is affine in the window, so each derivative is the GP's chained
through constant matrices (the prior's A added). :class:`GPNextState` is the base class of
:class:`~humanpred.dynamics.gp.GPDynamics` that holds these methods; the fitting, rollouts and files are there.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from humanpred._validation import as_float_array
from humanpred.dynamics.calibration_value import Calibration
from humanpred.dynamics.encoding import WindowEncoding
from humanpred.dynamics.means import AffineMean
from humanpred.errors import InputError, NotFittedError

__all__ = ["GPNextState"]


class GPNextState:
    """One-step predictions of a fitted GPDynamics: mean, variance and their window derivatives.

    Uses the fitted state that :class:`~humanpred.dynamics.gp.GPDynamics` sets: ``history`` (T), ``dim_``
    (d), ``window_encoding``, ``gp_`` (the GP on normalised windows), ``encoding_``, ``prior_`` and
    ``calibration_``. Shapes: windows (B, T, d) in state units; means (B, d); variances (B,) in normalised
    output units.
    """

    history: int
    dim_: int | None
    window_encoding: str
    gp_: Any
    encoding_: WindowEncoding | None
    prior_: AffineMean | None
    calibration_: Calibration

    # normalisation arrays (d,) in state units, None before fit
    in_mean_ = property(lambda self: None if self.encoding_ is None else self.encoding_.in_mean_)
    in_scale_ = property(lambda self: None if self.encoding_ is None else self.encoding_.in_scale_)
    out_mean_ = property(lambda self: None if self.encoding_ is None else self.encoding_.out_mean_)
    out_scale_ = property(lambda self: None if self.encoding_ is None else self.encoding_.out_scale_)

    @property
    def is_fitted(self) -> bool:
        """True once ``fit`` has run (or the model was loaded)."""
        return self.gp_ is not None

    def _check(self, windows: np.ndarray) -> np.ndarray:
        """Past states (T', d) or (B, T', d), T' >= T, as float64 windows of their last T states (B, T, d)."""
        if self.gp_ is None:
            raise NotFittedError("this GPDynamics is not fitted yet; call fit(trajectories) first")
        want = f"(T, d) or (B, T, d) with T >= {self.history} and d = {self.dim_}"
        w = as_float_array("past states", windows, (2, 3), want)
        if w.ndim == 2:
            w = w[None]
        if w.shape[2] != self.dim_ or w.shape[1] < self.history:
            raise InputError(f"past states have shape {np.shape(windows)}; expected {want}")
        return w[:, -self.history :, :]

    # ---- the affine maps (encoding + prior + residual weight) ---------------------------------------
    def _offset(self, windows: np.ndarray) -> np.ndarray:
        """The prior relative to the encoding's reference, m0(w) - r(w): (B, d) (0 for mean="zero")."""
        if self.prior_ is None:
            return np.zeros((windows.shape[0], windows.shape[2]))
        return self.prior_(windows) - self.encoding_.reference(windows)

    def _encode(self, windows: np.ndarray) -> np.ndarray:
        return self.encoding_.encode(windows)

    def _decode(self, windows: np.ndarray, y: np.ndarray) -> np.ndarray:
        out = self.encoding_.decode(windows, self.calibration_.residual_weight * y)  # s weights the GP residual
        return out if self.prior_ is None else out + self._offset(windows)

    # ---- prediction ------------------------------------------------------------------------------
    def predict_next(self, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One step: windows (B, T, d) -> next-state mean (B, d) (eq. 2) and GP variance (B,) (eq. 3).

        The variance is the GP's latent variance in normalised output units (dimensionless, as in
        eq. 3); multiply by ``out_scale_**2`` for a per-dimension variance in state units.
        """
        w = self._check(windows)
        y, v = self.gp_.predict(self._encode(w), return_var=True)
        return self._decode(w, y), v

    def predict_next_mean(self, windows: np.ndarray) -> np.ndarray:
        """The next-state mean (B, d) of :meth:`predict_next` without the variance (and its triangular solve):
        windows (B, T, d) or (T, d) in state units."""
        w = self._check(windows)
        return self._decode(w, self.gp_.predict(self._encode(w)))

    def predict_next_with_gradients(
        self, windows: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Next-state mean and variance with their gradients w.r.t. the window.

        Args:
            windows: (B, T, d) in state units.

        Returns:
            mean (B, d); var (B,); dmean (B, d, T, d) with dmean[b, i, t, j] = d mean_i / d window[t, j];
            dvar (B, T, d).
        """
        w = self._check(windows)
        y, v, dy, dv = self.gp_.predict_with_gradients(self._encode(w))
        return self._decode(w, y), v, self._mean_gradient(dy), self.encoding_.input_gradient(dv)

    def predict_next_mean_jacobian(self, windows: np.ndarray, dtype: type | str = "auto"
                                   ) -> tuple[np.ndarray, np.ndarray]:
        """The next-state mean (B, d) and dmean (B, d, T, d) of :meth:`predict_next_with_gradients` alone, for
        a solver's curvature model: no variance, and the GP's O(B N d T d) product in ``dtype`` (np.float32:
        single-precision BLAS; np.float64: the same values; "auto": float32 where the GP's weights keep its
        rounding <= 1e-4 relative, see :meth:`humanpred.gp.TrajectoryGP.predict_mean_jacobian`)."""
        w = self._check(windows)
        y, dy = self.gp_.predict_mean_jacobian(self._encode(w), dtype)
        return self._decode(w, y), self._mean_gradient(dy)

    def _mean_gradient(self, dy: np.ndarray) -> np.ndarray:
        """d mean / d window (B, d, T, d) in state units from the GP's d y / d x (B, d, T, d)."""
        # through x(w) and r(w), with the residual weight s of _decode
        dmean = self.encoding_.output_gradient(self.calibration_.residual_weight * dy)
        if self.prior_ is not None:  # d(m0 - r)/dw: r's term cancels the one output_gradient added
            dmean += self.prior_.gradient(len(dy))
            if self.window_encoding == "relative":
                dmean[:, :, -1, :] -= np.eye(self.dim_)[None]
        return dmean

    def predict_next_vjp(self, windows: np.ndarray, cotangent: Callable[[np.ndarray, np.ndarray], np.ndarray]
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`predict_next_with_gradients` with the mean's gradient contracted: mean (B, d), var (B,),
        sum_i rho[b, i] dmean[b, i] (B, T, d) and dvar (B, T, d), where rho = cotangent(mean, var) (B, d) may
        depend on the prediction (eq. (5)'s residuals). Without the (B, d, T, d) Jacobian: O(B N (d + T d))
        instead of O(B N d T d) for N training (or inducing) windows."""
        w = self._check(windows)
        out: dict[str, np.ndarray] = {}
        s_out = self.calibration_.residual_weight * self.encoding_.out_scale_

        def rho_gp(y: np.ndarray, v: np.ndarray) -> np.ndarray:  # the cotangent of the GP's normalised mean
            out["mean"] = self._decode(w, y)
            out["rho"] = np.asarray(cotangent(out["mean"], v), dtype=np.float64)
            return out["rho"] * s_out

        _, v, gy, dv = self.gp_.predict_with_vjp(self._encode(w), rho_gp)
        g = self.encoding_.input_gradient(gy)
        rho, relative = out["rho"], self.window_encoding == "relative"
        if self.prior_ is not None:  # as predict_next_with_gradients: the prior's A, and r's term cancelled
            g += np.einsum("bi,iuj->buj", rho, self.prior_.A)
        elif relative:  # decode adds r(w) = w[-1]
            g[:, -1, :] += rho
        return out["mean"], v, g, self.encoding_.input_gradient(dv)

    def variance_curvature(self, var: np.ndarray) -> np.ndarray:
        """A PSD model of the latent variance's curvature in the window, per coordinate: (B, d, T, T) in
        state units, from the variances var (B,) the windows were predicted with.

        d^2 var / dx^2 = 2 diag(w) k*^T C^-1 k* - 2 sum_i P_i (w d_i)(w d_i)^T - 2 dk*^T C^-1 dk*  (x the
        normalised window, d_i = x - x_i, P = (C^-1 k*) k*); this is its first term, 2 w_f (a1 - var), the
        diagonal the kernel's own curvature gives (the other two cost O(N^2 T d) a window and are not PSD, the
        last one negative semidefinite, so the model keeps the first), chained through the encoding:
        E^T diag(h_j) E / in_scale_j^2 for coordinate j."""
        if self.gp_ is None:
            raise NotFittedError("this GPDynamics is not fitted yet; call fit(trajectories) first")
        T, d = self.history, self.dim_
        h = 2.0 * self.gp_.ard_weights().reshape(T, d)[None] * np.maximum(self.gp_.alpha1_ - var, 0.0)[:, None, None]
        h = h / self.encoding_.in_scale_**2  # (B, T, d)
        E = self.encoding_.time_matrix(T)
        EE = (E[:, :, None] * E[:, None, :]).reshape(T, T * T)  # EE[t, (u, v)] = E[t, u] E[t, v]
        return (h.transpose(0, 2, 1) @ EE).reshape(len(h), d, T, T)  # one BLAS product, not a 3-operand einsum
