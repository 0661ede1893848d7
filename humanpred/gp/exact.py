"""TrajectoryGP: the Gaussian process over state windows of Kratzer, Toussaint & Mainprice (Humanoids 2018).

A training input is a window x (T, d) of the last T states, the output y (k,) is (usually) the next state.

- eq. (1) kernel: c(x, x') = a1 * exp(-0.5 * a2 * sum_{t,j} Theta[t, j] * (x[t, j] - x'[t, j])^2)
- C = K + (1/beta) I over the N training windows; one Cholesky L of C serves all k output columns.
- eq. (2) mean m(x*) = k*^T C^-1 Y  (M, k);  eq. (3) variance v(x*) = c(x*, x*) - k*^T C^-1 k*  (M,)
  (latent: no noise term).
- eq. (6) ln p(Y) = sum over columns of -0.5 ln|C| - 0.5 y^T C^-1 y - N/2 ln(2 pi), maximised over the
  log-hyperparameters [log a1, log a2, log Theta (T*d, row-major over (t, j)), log beta].

The numerical core (trace-form LML gradient, input gradients) is in :mod:`humanpred.gp.kernel`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import humanpred.gp.kernel as gk
from humanpred.data.dataset import atomic_savez, read_npz_header
from humanpred.errors import InputError, ModelFileError, NotFittedError
from humanpred.gp.boxmin import METHODS as OPTIMIZERS
from humanpred.gp.checks import (  # noqa: F401
    _as_float,
    _check_hyper,
    _with_defaults,
    check_training_data,
    require_current_factor,
)
from humanpred.gp.optimize import minimize_negative_lml

GP_FORMAT = "humanpred.trajectory_gp"
GP_FORMAT_VERSION = 1
_BOUND_KEYS = ("alpha1", "alpha2", "theta", "beta")


class TrajectoryGP:
    """Exact GP regression from windows (N, T, d) to outputs (N, k) with the kernel of eq. (1).

    Settings; after ``fit`` the attributes ``alpha1``, ``alpha2``, ``theta``, ``beta`` hold the fitted values and
    the starting values are in ``fit_info_["start"]``.

    Args:
        alpha1, alpha2, theta (T, d), beta: hyperparameters of eq. (1) and the noise precision; None (the
            default) means "not set". ``fit(optimize=True)`` starts from the values given here, every None
            replaced by a data-driven start (``init="auto"``): alpha1 = mean column variance v of Y,
            alpha2 = 1, theta[t, j] = 1 / (T d var(x[:, t, j])) (so that the expected exponent sum of eq. (1)
            between two random training windows is -1), beta = 100 / v (noise variance 1 % of the signal).
            With ``optimize=False`` (or ``init="given"``) a None takes 1, 1, ones, 1e4. An explicit value is
            always honoured, and fitting twice starts from the same values (not from the previous optimum),
            so the same data gives the same model; values set by hand on the attributes after a fit are
            used as the next fit's start.
        optimizer: "cg" (scipy CG, as in the paper) or "lbfgsb" (L-BFGS-B with bounds). Both minimise
            -eq. (6) / (N k) (so scipy's gtol does not depend on the data size) and the best point evaluated
            is kept; ``fit_info_`` reports the run. Only a2 * Theta enters eq. (1): a2 is redundant with
            Theta's scale and is optimised anyway (the contract's vector layout); it costs nothing.
        max_iter: optimizer iterations.
        bounds: dict with any of "alpha1", "alpha2", "theta", "beta" -> (low, high); missing keys (or None)
            use data-relative defaults: alpha1 in [1e-4 v, 1e4 v], alpha2 in [1e-4, 1e4],
            theta in [1e-8, 1e8], beta in [1e-2 / v, 1e8 / v]. CG has no bounds, so its objective
            evaluates the LML at the point clipped into the bounds (gradient zero in clipped coordinates)
            and the result is clipped: the hyperparameters never leave the box, while the search inside
            it is plain CG (a sigmoid reparametrisation would distort the geometry CG sees).
        jitter, max_jitter: if the Cholesky of C fails, jitter * mean(diag C) is added to the diagonal,
            growing x10 up to max_jitter (with a warning); beyond that NumericalError.
        init: "auto" (see above) or "given" (a None takes the documented value 1, 1, ones, 1e4).
        verbose: a tqdm progress bar over optimizer iterations.
    """

    FORMAT = GP_FORMAT  # what save writes and load accepts
    FORMAT_VERSION = GP_FORMAT_VERSION

    def __init__(
        self,
        alpha1: float | None = None,
        alpha2: float | None = None,
        theta: np.ndarray | None = None,
        beta: float | None = None,
        optimizer: str = "cg",
        max_iter: int = 200,
        bounds: dict[str, tuple[float, float]] | None = None,
        jitter: float = 1e-10,
        max_jitter: float = 1e-5,
        init: str = "auto",
        verbose: bool = False,
    ) -> None:
        if optimizer not in OPTIMIZERS:
            raise InputError(f"unknown optimizer {optimizer!r}; valid: {', '.join(OPTIMIZERS)}")
        if init not in ("auto", "given"):
            raise InputError(f"init must be 'auto' or 'given', not {init!r}")
        if bounds is not None and (not isinstance(bounds, dict) or set(bounds) - set(_BOUND_KEYS)):
            raise InputError(f"bounds must be a dict with keys among {', '.join(_BOUND_KEYS)}")
        if theta is not None:
            theta = _as_float("theta", theta, 2, "(T, d)").copy()
        _check_hyper(*_with_defaults(alpha1, alpha2, beta), theta)
        self.alpha1 = None if alpha1 is None else float(alpha1)
        self.alpha2 = None if alpha2 is None else float(alpha2)
        self.theta, self.beta = theta, None if beta is None else float(beta)
        self._given = self._current()  # the constructor's values: every fit starts from these
        self._fitted: tuple | None = None  # the values the last fit left, to tell hand-set values apart
        self.optimizer, self.max_iter, self.bounds = optimizer, int(max_iter), bounds
        self.jitter, self.max_jitter = float(jitter), float(max_jitter)
        self.init, self.verbose = init, verbose
        self.is_fitted = False
        self.fit_info_: dict[str, Any] = {}

    # ------------------------------------------------------------------ hyperparameters
    def _current(self) -> tuple[float | None, float | None, np.ndarray | None, float | None]:
        """(alpha1, alpha2, theta copy, beta) as the attributes hold them now (None = not set)."""
        return self.alpha1, self.alpha2, None if self.theta is None else self.theta.copy(), self.beta

    @staticmethod
    def _same(a: tuple, b: tuple) -> bool:
        ta, tb = a[2], b[2]
        same_theta = (ta is None and tb is None) or (ta is not None and tb is not None and ta.shape == tb.shape
                                                     and np.array_equal(ta, tb))
        return a[0] == b[0] and a[1] == b[1] and a[3] == b[3] and same_theta

    @property
    def log_hyperparameters(self) -> np.ndarray:
        """[log a1, log a2, log Theta.ravel() (T*d, row-major over (t, j)), log beta]  (T*d + 3,)."""
        theta = self._theta_or_ones()
        a1, a2, beta = _with_defaults(self.alpha1, self.alpha2, self.beta)
        with np.errstate(divide="ignore"):
            return np.concatenate([[np.log(a1), np.log(a2)], np.log(theta.ravel()), [np.log(beta)]])

    def set_log_hyperparameters(self, vec: np.ndarray) -> None:
        """Set alpha1, alpha2, theta, beta from a log vector (layout of ``log_hyperparameters``); if fitted,
        the Cholesky is recomputed."""
        T, d = self._shape()
        vec = _as_float("log-hyperparameter vector", vec, 1, f"({T * d + 3},)")
        if vec.size != T * d + 3:
            raise InputError(f"log-hyperparameter vector has {vec.size} entries; expected T*d + 3 = "
                             f"{T * d + 3}")
        e = np.exp(vec)
        self.alpha1, self.alpha2, self.beta = float(e[0]), float(e[1]), float(e[-1])
        self.theta = e[2:-1].reshape(T, d)
        if self.is_fitted:
            self._factorize(warn=True)

    def _theta_or_ones(self) -> np.ndarray:
        return self.theta if self.theta is not None else np.ones(self._shape())

    def _shape(self) -> tuple[int, int]:
        if self.is_fitted:
            return self.history, self.dim
        if self.theta is not None:
            return self.theta.shape
        raise NotFittedError("the window shape (T, d) is unknown: call fit first or pass theta")

    def _weights(self, vec: np.ndarray) -> tuple[float, np.ndarray, float]:
        """(a1, w = a2 * theta.ravel(), beta) from a log vector."""
        e = np.exp(vec)
        return e[0], e[1] * e[2:-1], e[-1]

    def _key(self) -> tuple:
        return (self.alpha1, self.alpha2, self._theta_or_ones().tobytes(), self.beta)

    # ------------------------------------------------------------------ fitting
    def _check_windows(self, X: Any, name: str = "X") -> np.ndarray:
        X = _as_float(name, X, 3, "(N, T, d): N windows of T states of dimension d (one window: X[None])")
        if self.is_fitted and X.shape[1:] != (self.history, self.dim):
            raise InputError(f"{name} windows are {X.shape[1:]}, the GP was trained on "
                             f"{(self.history, self.dim)}; pass windows of that shape")
        return X

    def fit(self, X: np.ndarray, Y: np.ndarray, optimize: bool = True) -> TrajectoryGP:
        """Fit on windows X (N, T, d) and outputs Y (N, k) (or (N,), treated as (N, 1)); returns self.

        optimize=False uses alpha1, alpha2, theta (None -> ones), beta as they are; optimize=True maximises
        the summed eq. (6) (see the class docstring). No normalisation is done here.
        """
        X, Y = check_training_data(X, Y, self.theta)
        N, T, d = X.shape
        start = self._current()
        if self._fitted is not None and self._same(start, self._fitted):
            start = self._given  # untouched since the last fit: start where that fit started, not at its optimum
        if start[2] is not None and start[2].shape != (T, d):
            raise InputError(f"theta has shape {start[2].shape} but the windows are {(T, d)}; "
                             "pass theta of shape (T, d) or theta=None")
        _check_hyper(*_with_defaults(start[0], start[1], start[3]), start[2])
        self.alpha1, self.alpha2, self.beta = start[0], start[1], start[3]
        self.theta = None if start[2] is None else start[2].copy()
        self.X_train_, self.Y_train_ = X.copy(), Y.copy()
        self.history, self.dim, self.n_outputs = T, d, Y.shape[1]
        Xf = X.reshape(N, T * d)
        self._mu = Xf.mean(axis=0)
        self._Xc = Xf - self._mu
        self.is_fitted, self._alphaX_by_dtype, self.fit_info_ = True, {}, {}
        try:
            if optimize:
                self._optimize()
            else:
                self.alpha1, self.alpha2, self.beta = _with_defaults(self.alpha1, self.alpha2, self.beta)
                self.fit_info_ = {"start": self._start_info(self.log_hyperparameters), "optimized": False}
            self._factorize(warn=True)
        except BaseException:
            self.is_fitted = False
            self.alpha1, self.alpha2, self.beta = start[0], start[1], start[3]
            self.theta = start[2]
            raise
        self._fitted = self._current()
        return self

    def _start_info(self, vec: np.ndarray) -> dict[str, Any]:
        """The starting hyperparameters of a log vector, JSON-serialisable."""
        e = np.exp(vec)
        return {"alpha1": float(e[0]), "alpha2": float(e[1]), "theta": e[2:-1].reshape(self.history, self.dim)
                .tolist(), "beta": float(e[-1])}

    def _auto_start(self) -> tuple[np.ndarray, dict[str, tuple[float, float]]]:
        """Start log vector and resolved bounds (see the class docstring for the rules)."""
        N, F = self._Xc.shape
        v = max(float(self.Y_train_.var(axis=0).mean()), 1e-12)
        var_f = self._Xc.var(axis=0)
        informative = var_f > 1e-12 * max(float(var_f.max()), 1e-300)
        # constant features (e.g. the last step of a "relative" window, always 0) carry no information and
        # get no gradient: start them at the typical variance instead of 1/0, so Theta stays readable
        var_f = np.where(informative, var_f, np.median(var_f[informative]) if informative.any() else 1.0)
        auto = self.init == "auto"
        a1d, a2, betad = _with_defaults(self.alpha1, self.alpha2, self.beta)
        a1 = v if auto and self.alpha1 is None else a1d
        theta = 1.0 / (F * var_f) if auto and self.theta is None else self._theta_or_ones().ravel()
        beta = 100.0 / v if auto and self.beta is None else betad
        bounds = {"alpha1": (1e-4 * v, 1e4 * v), "alpha2": (1e-4, 1e4), "theta": (1e-8, 1e8),
                  "beta": (1e-2 / v, 1e8 / v)}
        bounds.update(self.bounds or {})
        with np.errstate(divide="ignore"):
            start = np.log(np.concatenate([[a1, a2], theta, [beta]]))
        return start, bounds

    def _optimize(self) -> None:
        start, bounds = self._auto_start()
        result = minimize_negative_lml(lambda q: self._lml_and_grad(q, warn=False), start, bounds,
                                       n_features=self._Xc.shape[1], n_values=self._Xc.shape[0] * self.n_outputs,
                                       optimizer=self.optimizer, max_iter=self.max_iter,
                                       verbose=self.verbose, desc=f"TrajectoryGP {self.optimizer}")
        best_p, self.fit_info_ = result
        self.bounds_ = bounds
        self.set_log_hyperparameters(best_p)
        self.fit_info_.update(start=self._start_info(self.fit_info_.pop("start_vector")), optimized=True)

    def _factorize(self, warn: bool) -> None:
        """Cholesky of C at the current hyperparameters, shared by all output columns: L_, alpha_ = C^-1 Y."""
        _check_hyper(self.alpha1, self.alpha2, self.beta, self.theta)
        a1, w, beta = self.alpha1, self.alpha2 * self._theta_or_ones().ravel(), self.beta
        K = gk.train_kernel(self._Xc, a1, w)
        K[np.diag_indices_from(K)] += 1.0 / beta  # C = K + (1/beta) I
        self.L_, self.jitter_ = gk.cholesky_jitter(K, self.jitter, self.max_jitter, warn=warn)
        self.alpha_ = gk.cho_solve((self.L_, True), self.Y_train_, check_finite=False)
        # prediction cache: training windows scaled by sqrt(w), and the per-window offset of the expanded
        # exponent of eq. (1), log a1 - 0.5 |z_i|^2, so that a k* row costs one (M, F) x (F, N) product
        self._sqrt_w = np.sqrt(w)
        self._Zs = self._Xc * self._sqrt_w
        self._log_a1 = float(np.log(a1))
        self._k_offset = self._log_a1 - 0.5 * np.einsum("nf,nf->n", self._Zs, self._Zs)
        self._alphaX_by_dtype: dict[np.dtype, np.ndarray] = {}
        self._factor_key = self._key()

    def _require_fit(self) -> None:
        require_current_factor(self)

    # ------------------------------------------------------------------ likelihood
    def _lml_and_grad(self, vec: np.ndarray, warn: bool = True) -> tuple[float, np.ndarray, float]:
        """Summed eq. (6) and its gradient w.r.t. the log vector ``vec``; the model state is not changed."""
        if not self.is_fitted:
            raise NotFittedError("no training data: call fit first")
        a1, w, beta = self._weights(np.asarray(vec, dtype=np.float64))
        return gk.lml_and_grad(self._Xc, self.Y_train_, a1, w, beta, self.jitter, self.max_jitter, warn=warn)

    def log_marginal_likelihood(self, eval_gradient: bool = False) -> float | tuple[float, np.ndarray]:
        """eq. (6) summed over the k output columns at the current hyperparameters; with eval_gradient also
        its gradient w.r.t. ``log_hyperparameters`` (T*d + 3,)."""
        self._require_fit()
        lml = gk.lml_from_factor(self.L_, self.alpha_, self.Y_train_)
        if not eval_gradient:
            return lml
        a1, w = self.alpha1, self.alpha2 * self._theta_or_ones().ravel()
        K = gk.train_kernel(self._Xc, a1, w)
        return lml, gk.lml_gradient(self._Xc, K, self.L_, self.alpha_, a1, w, self.beta)

    # ------------------------------------------------------------------ prediction
    def kernel(self, XA: np.ndarray, XB: np.ndarray) -> np.ndarray:
        """eq. (1) between windows XA (NA, T, d) and XB (NB, T, d) -> (NA, NB) (no noise term)."""
        XA, XB = _as_float("XA", XA, 3, "(NA, T, d)"), _as_float("XB", XB, 3, "(NB, T, d)")
        if XA.shape[1:] != XB.shape[1:]:
            raise InputError(f"XA windows {XA.shape[1:]} and XB windows {XB.shape[1:]} differ")
        theta = self.theta if self.theta is not None else np.ones(XA.shape[1:])
        if theta.shape != XA.shape[1:]:
            raise InputError(f"windows are {XA.shape[1:]} but theta is {theta.shape}")
        F = theta.size
        mu = XA.reshape(len(XA), F).mean(axis=0)
        a1, a2, _ = _with_defaults(self.alpha1, self.alpha2, self.beta)
        return gk.kernel_matrix(XA.reshape(-1, F) - mu, XB.reshape(-1, F) - mu, a1, a2 * theta.ravel())

    def _flat(self, X: np.ndarray) -> np.ndarray:
        X = self._check_windows(X)
        return X.reshape(len(X), -1) - self._mu

    def predict(self, X: np.ndarray, return_var: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Mean (M, k), eq. (2), of windows X (M, T, d); with return_var also the latent variance (M,),
        eq. (3) (add 1/beta for the noisy-observation variance)."""
        self._require_fit()
        Ks = self._kstar(self._flat(X))
        a1 = self.alpha1
        mean = Ks @ self.alpha_  # eq. (2)
        if not return_var:
            return mean
        V = gk.solve_triangular(self.L_, Ks.T, lower=True, check_finite=False)
        var = np.maximum(a1 - np.einsum("nm,nm->m", V, V), 0.0)  # eq. (3), tiny negatives clipped
        return mean, var

    def _kstar(self, Xs: np.ndarray) -> np.ndarray:
        """k* rows (M, N) of centred flattened windows Xs (M, F), eq. (1) expanded on the cached scaled
        training windows: log k_i = log a1 - 0.5 |z_i|^2 - 0.5 |z*|^2 + z*.z_i (<= log a1, clipped there)."""
        Zq = Xs * self._sqrt_w
        Ks = Zq @ self._Zs.T
        Ks += self._k_offset
        Ks += (-0.5 * np.einsum("mf,mf->m", Zq, Zq))[:, None]
        np.minimum(Ks, self._log_a1, out=Ks)
        return np.exp(Ks, out=Ks)

    def mean_unchecked(self, X: np.ndarray) -> np.ndarray:
        """eq. (2) for windows X (M, T, d) already checked by the caller (finite float64 of the trained shape):
        the inner loop of rollouts, without :meth:`predict`'s input checks. Call ``predict`` once first."""
        return self._kstar(X.reshape(len(X), -1) - self._mu) @ self.alpha_

    def predict_with_gradients(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Mean (M, k), var (M,), dmean (M, k, T, d) = d mean[m, c] / d X[m] and dvar (M, T, d) =
        d var[m] / d X[m] for windows X (M, T, d): analytic derivatives of eq. (2) and (3), batched over
        the windows (where the variance is clipped at 0, dvar is that of the unclipped expression)."""
        self._require_fit()
        Xs = self._flat(X)
        M, T, d, k = len(Xs), self.history, self.dim, self.n_outputs
        a1, w = self.alpha1, self.alpha2 * self._theta_or_ones().ravel()
        mean, var, dmean, dvar = gk.predictive_gradients(Xs, self._Xc, self.L_, self.alpha_, a1, w,
                                                         self._alpha_x(np.dtype(np.float64)))
        return mean, var, dmean.reshape(M, k, T, d), dvar.reshape(M, T, d)

    def predict_mean_jacobian(self, X: np.ndarray, dtype: type | str = "auto") -> tuple[np.ndarray, np.ndarray]:
        """Mean (M, k) and dmean (M, k, T, d) of :meth:`predict_with_gradients` alone (no variance): what a
        solver's curvature model needs. The Jacobian's O(M N k T d) product is made in ``dtype``: np.float32
        takes about half the time, with a relative rounding of ~2 eps32 max|alpha_| (the weights cancel in the
        sum); np.float64 gives the values of :meth:`predict_with_gradients` (to ~1e-12: the kernel rows come
        from the expanded fast path of :meth:`predict`); "auto" (the default) takes float32 where that
        rounding is at most :data:`humanpred.gp.kernel.F32_JACOBIAN_TOL`. The mean is float64."""
        self._require_fit()
        Xs = self._flat(X)
        M, T, d, k = len(Xs), self.history, self.dim, self.n_outputs
        Ks = self._kstar(Xs)
        mean = Ks @ self.alpha_
        aX = self._alpha_x(gk.jacobian_dtype(dtype, self.alpha_))
        return mean, gk.mean_jacobian(Xs, Ks, self._Xc, self.alpha_, mean, self.ard_weights(), aX).reshape(M, k, T, d)

    def _alpha_x(self, dtype: np.dtype) -> np.ndarray | None:
        """alpha (x) X (N, k F) for the mean's Jacobian, cached per dtype (None when it would exceed 2e7 entries)."""
        if self._Xc.size * self.n_outputs > 2e7:
            return None
        cache = self._alphaX_by_dtype
        if dtype not in cache:
            cache[dtype] = (self.alpha_[:, :, None] * self._Xc[:, None, :]).reshape(len(self._Xc), -1).astype(dtype)
        return cache[dtype]

    def ard_weights(self) -> np.ndarray:
        """The kernel's inverse squared lengthscales w_f = alpha2 theta_f of eq. (1), over the flattened window
        (T d,) (normalised input units)."""
        return self.alpha2 * self._theta_or_ones().ravel()

    def predict_with_vjp(self, X: np.ndarray, cotangent: Callable[[np.ndarray, np.ndarray], np.ndarray]
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Mean (M, k), var (M,), sum_c rho[m, c] dmean[m, c] (M, T, d) and dvar (M, T, d) for windows X
        (M, T, d), rho = cotangent(mean, var) (M, k): :meth:`predict_with_gradients` contracted with rho, without
        the (M, k, T, d) Jacobian (the mean's part in ~1/k of its flops; a whole evaluation measured ~1/3)."""
        self._require_fit()
        Xs = self._flat(X)
        M, T, d = len(Xs), self.history, self.dim
        w = self.alpha2 * self._theta_or_ones().ravel()
        mean, var, g, dvar = gk.predictive_vjp(Xs, self._Xc, self.L_, self.alpha_, self.alpha1, w, cotangent)
        return mean, var, g.reshape(M, T, d), dvar.reshape(M, T, d)

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """(JSON-serialisable dict, dict of arrays) holding settings, hyperparameters and training data."""
        header: dict[str, Any] = {
            "format": GP_FORMAT, "format_version": GP_FORMAT_VERSION,
            "alpha1": self.alpha1, "alpha2": self.alpha2, "beta": self.beta,
            "has_theta": self.theta is not None,
            "settings": {"optimizer": self.optimizer, "max_iter": self.max_iter, "bounds": self.bounds,
                         "jitter": self.jitter, "max_jitter": self.max_jitter, "init": self.init,
                         "verbose": bool(self.verbose)},
            "is_fitted": self.is_fitted, "fit_info": self.fit_info_,
            "given": {"alpha1": self._given[0], "alpha2": self._given[1], "beta": self._given[3],
                      "has_theta": self._given[2] is not None},
        }
        arrays: dict[str, np.ndarray] = {}
        if self._given[2] is not None:
            arrays["theta_given"] = self._given[2]
        if self.theta is not None:
            arrays["theta"] = self.theta
        if self.is_fitted:
            arrays["X_train"], arrays["Y_train"] = self.X_train_, self.Y_train_
        return header, arrays

    @classmethod
    def from_state_dict(cls, header: dict[str, Any], arrays: dict[str, np.ndarray]) -> TrajectoryGP:
        """Rebuild a model from ``state_dict()``; a fitted one gets its Cholesky recomputed, so its
        predictions equal the original's exactly."""
        try:
            s = dict(header["settings"])
            bounds = {k: tuple(v) for k, v in s["bounds"].items()} if s["bounds"] else None
            theta = np.asarray(arrays["theta"], dtype=np.float64) if header["has_theta"] else None
            gp = cls(header["alpha1"], header["alpha2"], theta, header["beta"], optimizer=s["optimizer"],
                     max_iter=s["max_iter"], bounds=bounds, jitter=s["jitter"], max_jitter=s["max_jitter"],
                     init=s["init"], verbose=s["verbose"])
            if header["is_fitted"]:
                gp.fit(np.asarray(arrays["X_train"]), np.asarray(arrays["Y_train"]), optimize=False)
            gp.fit_info_ = dict(header.get("fit_info") or {})
            given = header.get("given")  # files before the None defaults have none: the fitted values stand
            if given is not None:
                tg = np.asarray(arrays["theta_given"], dtype=np.float64) if given["has_theta"] else None
                gp._given = (given["alpha1"], given["alpha2"], tg, given["beta"])
        except (KeyError, TypeError, ValueError, InputError) as exc:
            raise ModelFileError(f"TrajectoryGP state is incomplete or inconsistent ({type(exc).__name__}: "
                                 f"{exc}); re-save the model") from None
        return gp

    def save(self, path: str | Path) -> Path:
        """Write the model to ``path`` (npz + JSON header, no pickle), atomically; returns the path."""
        import json

        header, arrays = self.state_dict()
        path = Path(path)
        atomic_savez(path, {"header": np.array(json.dumps(header)), **arrays})
        return path

    @classmethod
    def load(cls, path: str | Path) -> TrajectoryGP:
        """Read a model written by ``save`` (the format named by the class's FORMAT / FORMAT_VERSION).

        Raises ModelFileError for a missing, corrupted, foreign or newer file."""
        path = Path(path)
        header, z = read_npz_header(path, cls.FORMAT, cls.FORMAT_VERSION)
        with z:
            try:
                arrays = {name: z[name] for name in z.files if name != "header"}
            except Exception as exc:  # noqa: BLE001 - a damaged member means a bad file
                raise ModelFileError(f"{path}: unreadable array ({type(exc).__name__}: {exc})") from None
        try:
            return cls.from_state_dict(header, arrays)
        except ModelFileError as exc:
            raise ModelFileError(f"{path}: {exc}") from None
