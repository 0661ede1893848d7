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

import time
from collections.abc import Callable

import numpy as np

import humanpred.gp.kernel as gk
from humanpred._validation import as_float_array, check_integer
from humanpred.errors import InputError
from humanpred.gp.base import WindowGP
from humanpred.gp.boxmin import METHODS as OPTIMIZERS
from humanpred.gp.hyperparameters import Hyperparameters, resolve_bounds, split_log_vector
from humanpred.gp.optimize import fit_report, log_box, maximize, no_search

GP_FORMAT = "humanpred.trajectory_gp"
GP_FORMAT_VERSION = 2


class TrajectoryGP(WindowGP):
    """Exact GP regression from windows (N, T, d) to outputs (N, k) with the kernel of eq. (1).

    The constructor stores the settings; ``fit`` writes the learned state (``alpha1_``, ``alpha2_``, ``theta_``,
    ``beta_``, ``fit_info_``, ...: see :mod:`humanpred.gp.base`).

    Args:
        alpha1, alpha2, theta (T, d), beta: hyperparameters of eq. (1) and the noise precision; None (the
            default) means "not set". ``fit(optimize=True)`` starts from the values given here, every None
            replaced by the data-driven start of :meth:`~humanpred.gp.hyperparameters.Hyperparameters.data_start`
            (``init="auto"``: alpha1 = mean column variance v of Y, alpha2 = 1, theta[t, j] = 1 / (T d
            var(x[:, t, j])), beta = 100 / v). With ``optimize=False`` (or ``init="given"``) a None takes 1, 1,
            ones, 1e4. An explicit value is always honoured.
        optimizer: "cg" (scipy CG, as in the paper) or "lbfgsb" (L-BFGS-B with bounds). Both minimise
            -eq. (6) / (N k) (so scipy's gtol does not depend on the data size) and the best point evaluated
            is kept. Only a2 * Theta enters eq. (1): a2 is redundant with Theta's scale and is optimised anyway
            (the contract's vector layout); it costs nothing.
        max_iter: optimizer iterations.
        bounds: dict with any of "alpha1", "alpha2", "theta", "beta" -> (low, high); missing keys (or None)
            use data-relative defaults (:func:`~humanpred.gp.hyperparameters.resolve_bounds`). CG has no bounds,
            so its objective evaluates the LML at the point clipped into the bounds (gradient zero in clipped
            coordinates) and the result is clipped: the hyperparameters never leave the box, while the search
            inside it is plain CG (a sigmoid reparametrisation would distort the geometry CG sees).
        jitter, max_jitter: if the Cholesky of C fails, jitter * mean(diag C) is added to the diagonal,
            growing x10 up to max_jitter (with a warning); beyond that NumericalError.
        init: "auto" (see above) or "given" (a None takes the documented value 1, 1, ones, 1e4).
        verbose: a tqdm progress bar over optimizer iterations.
    """

    FORMAT = GP_FORMAT  # what save writes and load accepts
    FORMAT_VERSION = GP_FORMAT_VERSION
    OBJECTIVE = "log_marginal_likelihood"
    SETTINGS = ("optimizer", "max_iter", "bounds", "jitter", "max_jitter", "init", "verbose")
    MAX_WEIGHTED_CENTRES = 2e7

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
        self._store_hyperparameters(alpha1, alpha2, theta, beta, bounds)
        self.optimizer, self.max_iter = optimizer, check_integer("max_iter", max_iter, 0)
        self.jitter, self.max_jitter = float(jitter), float(max_jitter)
        self.init, self.verbose = init, verbose

    # ------------------------------------------------------------------ fitting
    def fit(self, X: np.ndarray, Y: np.ndarray, optimize: bool = True) -> TrajectoryGP:
        """Fit on windows X (N, T, d) and outputs Y (N, k) (or (N,), treated as (N, 1)); returns self.

        optimize=False uses alpha1, alpha2, theta, beta as they are (None -> 1, 1, ones, 1e4); optimize=True
        maximises the summed eq. (6) (see the class docstring). No normalisation is done here."""
        t0 = time.perf_counter()
        X, Y = self._set_training_data(X, Y)
        shape, given = self.window_shape_, self._given()
        self.bounds_ = resolve_bounds(self.bounds, Y)
        t_prep = time.perf_counter()
        if optimize:
            start = given.data_start(self._Xc, Y, shape) if self.init == "auto" else given.resolved(shape)
            best, search = maximize(
                lambda q: gk.lml_and_grad(self._Xc, Y, *split_log_vector(q), self.jitter, self.max_jitter, warn=False),
                start.log_vector(), *log_box(self.bounds_, self.n_features_in_), n_hyper=self.n_features_in_ + 3,
                n_values=Y.size, optimizer=self.optimizer, max_iter=self.max_iter, verbose=self.verbose,
                desc=f"TrajectoryGP {self.optimizer}")
            hyper = Hyperparameters.from_log_vector(best, shape)
            start = Hyperparameters.from_log_vector(search.pop("start"), shape)  # clipped into the box
        else:
            hyper = start = given.resolved(shape)
            search = no_search()
        t_post = time.perf_counter()
        self._factorize(hyper, warn=True)
        t1 = time.perf_counter()
        times = {"time_prepare_s": t_prep - t0, "time_optimize_s": search.pop("time_optimize_s"),
                 "time_posterior_s": t1 - t_post, "time_s": t1 - t0}
        self.fit_info_ = fit_report(self.OBJECTIVE, gk.lml_from_factor(self.L_, self.alpha_, Y), search,
                                    start.to_dict(), len(X), times)
        return self

    def _factorize(self, hyper: Hyperparameters, warn: bool) -> None:
        """Cholesky of C at ``hyper``, shared by all output columns: L_, alpha_ = C^-1 Y; then
        ``hyperparameters_ = hyper``."""
        a1, w, beta = hyper.alpha1, hyper.ard_weights(), hyper.beta
        K = gk.train_kernel(self._Xc, a1, w)
        K[np.diag_indices_from(K)] += 1.0 / beta  # C = K + (1/beta) I
        L, jitter = gk.cholesky_jitter(K, self.jitter, self.max_jitter, warn=warn)
        self.L_, self.jitter_ = L, jitter
        self.alpha_ = gk.cho_solve((L, True), self.Y_train_, check_finite=False)
        # prediction cache: training windows scaled by sqrt(w), and the per-window offset of the expanded
        # exponent of eq. (1), log a1 - 0.5 |z_i|^2, so that a k* row costs one (M, F) x (F, N) product
        self._w, self._sqrt_w = w, np.sqrt(w)
        self._Zs = self._Xc * self._sqrt_w
        self._log_a1 = float(np.log(a1))
        self._k_offset = self._log_a1 - 0.5 * np.einsum("nf,nf->n", self._Zs, self._Zs)
        self._weighted_by_dtype = {}
        self.hyperparameters_ = hyper

    def _centres(self) -> np.ndarray:
        return self._Xc

    def _posterior_weights(self) -> np.ndarray:
        return self.alpha_

    # ------------------------------------------------------------------ likelihood
    def _lml_and_grad(self, vec: np.ndarray, warn: bool = True) -> tuple[float, np.ndarray, float]:
        """Summed eq. (6) and its gradient w.r.t. the log vector ``vec``; the model state is not changed."""
        self._require_fit()
        a1, w, beta = split_log_vector(np.asarray(vec, dtype=np.float64))
        return gk.lml_and_grad(self._Xc, self.Y_train_, a1, w, beta, self.jitter, self.max_jitter, warn=warn)

    def log_marginal_likelihood(self, eval_gradient: bool = False) -> float | tuple[float, np.ndarray]:
        """eq. (6) summed over the k output columns at the fitted hyperparameters; with eval_gradient also
        its gradient w.r.t. ``log_hyperparameters`` (T*d + 3,)."""
        self._require_fit()
        lml = gk.lml_from_factor(self.L_, self.alpha_, self.Y_train_)
        if not eval_gradient:
            return lml
        a1, w = self.alpha1_, self._w
        K = gk.train_kernel(self._Xc, a1, w)
        return lml, gk.lml_gradient(self._Xc, K, self.L_, self.alpha_, a1, w, self.beta_)

    # ------------------------------------------------------------------ prediction
    def kernel(self, XA: np.ndarray, XB: np.ndarray) -> np.ndarray:
        """eq. (1) between windows XA (NA, T, d) and XB (NB, T, d) -> (NA, NB) (no noise term), at the fitted
        hyperparameters (before fit: the settings, None -> 1, 1, ones)."""
        XA = as_float_array("XA", XA, 3, "(NA, T, d)")
        XB = as_float_array("XB", XB, 3, "(NB, T, d)")
        if XA.shape[1:] != XB.shape[1:]:
            raise InputError(f"XA windows {XA.shape[1:]} and XB windows {XB.shape[1:]} differ")
        hyper = self.hyperparameters_ if self.is_fitted else self._given().resolved(XA.shape[1:])
        if hyper.theta.shape != XA.shape[1:]:
            raise InputError(f"windows are {XA.shape[1:]} but theta is {hyper.theta.shape}")
        F = hyper.theta.size
        mu = XA.reshape(len(XA), F).mean(axis=0)
        return gk.kernel_matrix(XA.reshape(-1, F) - mu, XB.reshape(-1, F) - mu, hyper.alpha1, hyper.ard_weights())

    def predict(self, X: np.ndarray, return_var: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Mean (M, k), eq. (2), of windows X (M, T, d); with return_var also the latent variance (M,),
        eq. (3) (add 1/beta for the noisy-observation variance)."""
        self._require_fit()
        Ks = self._kstar(self._flat(X))
        mean = Ks @ self.alpha_  # eq. (2)
        if not return_var:
            return mean
        V = gk.solve_triangular(self.L_, Ks.T, lower=True, check_finite=False)
        var = np.maximum(self.alpha1_ - np.einsum("nm,nm->m", V, V), 0.0)  # eq. (3), tiny negatives clipped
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

    def predict_with_gradients(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Mean (M, k), var (M,), dmean (M, k, T, d) = d mean[m, c] / d X[m] and dvar (M, T, d) =
        d var[m] / d X[m] for windows X (M, T, d): analytic derivatives of eq. (2) and (3), batched over
        the windows (where the variance is clipped at 0, dvar is that of the unclipped expression)."""
        self._require_fit()
        Xs = self._flat(X)
        M, (T, d), k = len(Xs), self.window_shape_, self.n_outputs_
        mean, var, dmean, dvar = gk.predictive_gradients(Xs, self._Xc, self.L_, self.alpha_, self.alpha1_, self._w,
                                                         self._weighted_centres(np.dtype(np.float64)))
        return mean, var, dmean.reshape(M, k, T, d), dvar.reshape(M, T, d)

    def predict_with_vjp(self, X: np.ndarray, cotangent: Callable[[np.ndarray, np.ndarray], np.ndarray]
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Mean (M, k), var (M,), sum_c rho[m, c] dmean[m, c] (M, T, d) and dvar (M, T, d) for windows X
        (M, T, d), rho = cotangent(mean, var) (M, k): :meth:`predict_with_gradients` contracted with rho, without
        the (M, k, T, d) Jacobian (the mean's part in ~1/k of its flops)."""
        self._require_fit()
        Xs = self._flat(X)
        M, (T, d) = len(Xs), self.window_shape_
        mean, var, g, dvar = gk.predictive_vjp(Xs, self._Xc, self.L_, self.alpha_, self.alpha1_, self._w, cotangent)
        return mean, var, g.reshape(M, T, d), dvar.reshape(M, T, d)
