"""SparseTrajectoryGP: the variational inducing-point GP of Titsias (2009) (collapsed bound, "SGPR" / VFE) with
the trajectory kernel of eq. (1), for tens of thousands of training windows.

M inducing windows Z (M, T, d) summarise the N training windows; the k output columns share the kernel.
Fitting maximises the collapsed bound (summed over the columns) instead of eq. (6); with Z = X it equals eq. (6).
Prediction: mean m(x*) = k*m gamma (M, k), latent variance v(x*) = a1 - k*m^T (Kmm^-1 - (Kmm + beta Kmn Knm)^-1)
k*m (the sparse counterpart of eq. 3). The numerical core is in :mod:`humanpred.gp.sparse_bound`, the choice of
inducing windows in :mod:`humanpred.gp.inducing`.

A saved model keeps what prediction needs and not its N training windows: the inducing windows (M, T, d), the
windows' mean (T d,), the predictive weights gamma (M, k) and the upper triangle of R (M, M), R^T R = Cv (the
variance's stable factor), so its file grows with M, not N. A loaded model predicts as the fitted one did; what
needs the training windows (the bound, new hyperparameters) needs a refit.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

import humanpred.gp.kernel as gk
import humanpred.gp.sparse_bound as sb
from humanpred._validation import check_integer
from humanpred.errors import InputError, NotFittedError
from humanpred.gp.base import WindowGP
from humanpred.gp.boxmin import METHODS
from humanpred.gp.checks import check_inducing, check_training_data
from humanpred.gp.hyperparameters import Hyperparameters, resolve_bounds, split_log_vector
from humanpred.gp.inducing import kmeans_pp
from humanpred.gp.optimize import fit_report, log_box, maximize, no_search

SPARSE_GP_FORMAT = "humanpred.sparse_trajectory_gp"
SPARSE_GP_FORMAT_VERSION = 3
_CACHE_BYTES = 256 * 2**20  # keep the N x M kernel between the bound's two passes up to this size


class SparseTrajectoryGP(WindowGP):
    """Sparse GP regression from windows (N, T, d) to outputs (N, k) with the kernel of eq. (1).

    The constructor stores the settings; ``fit`` writes the learned state (``alpha1_``, ``alpha2_``, ``theta_``,
    ``beta_``, ``fit_info_``, ...: see :mod:`humanpred.gp.base`), the inducing windows ``inducing_`` and how they
    were chosen, ``inducing_source_`` ("given", "all training windows" or "k-means++").

    Args:
        n_inducing: number M of inducing windows (k-means++ on the normalised training windows, seeded by
            ``seed``; all training windows if N <= M), unless ``fit(inducing=...)`` fixes them.
        alpha1, alpha2, theta (T, d), beta: hyperparameters of eq. (1) and the noise precision; None = not
            set: ``fit(optimize=True)`` starts unset ones from the data (as TrajectoryGP, on the optimisation
            subset's outputs), and ``optimize=False`` uses 1, 1, ones, 1e4.
        optimizer: "lbfgsb" (L-BFGS-B with bounds) or "cg" (CG on the bound clipped into the box).
            Both minimise -bound / (n k) and keep the best point evaluated.
        max_iter: optimizer iterations.
        bounds: dict with any of "alpha1", "alpha2", "theta", "beta" -> (low, high); defaults relative to the
            output variance, as TrajectoryGP's.
        optimize_inducing: also optimise the inducing windows (M T d more parameters, unbounded).
        n_subset: if N > n_subset, the hyperparameters (and inducing windows) are optimised on a seeded random
            subset of n_subset windows (one bound evaluation costs O(n_subset M^2) instead of O(N M^2)); the
            posterior is then computed on all N windows. None: optimise on all windows.
        kmeans_iter: Lloyd iterations after the k-means++ seeding.
        seed: seed of the k-means++ and subset draws.
        jitter, max_jitter: if the Cholesky of Kmm fails, jitter * a1 is added to its diagonal, growing x10
            up to max_jitter (with a warning); beyond that NumericalError.
        chunk_size: windows per block when streaming the N x M kernel (memory chunk_size * M * 8 bytes).
        verbose: a tqdm progress bar over optimizer iterations.
    """

    FORMAT = SPARSE_GP_FORMAT  # what save writes and load accepts
    FORMAT_VERSION = SPARSE_GP_FORMAT_VERSION
    OBJECTIVE = "evidence_lower_bound"
    SETTINGS = ("n_inducing", "optimizer", "max_iter", "bounds", "optimize_inducing", "n_subset", "kmeans_iter",
                "seed", "jitter", "max_jitter", "chunk_size", "verbose")

    def __init__(
        self, n_inducing: int = 500, alpha1: float | None = None, alpha2: float | None = None,
        theta: np.ndarray | None = None, beta: float | None = None, optimizer: str = "lbfgsb",
        max_iter: int = 200, bounds: dict[str, tuple[float, float]] | None = None,
        optimize_inducing: bool = False, n_subset: int | None = 5000, kmeans_iter: int = 5, seed: int = 0,
        jitter: float = 1e-10, max_jitter: float = 1e-4, chunk_size: int = 4096, verbose: bool = False,
    ) -> None:
        if optimizer not in METHODS:
            raise InputError(f"unknown optimizer {optimizer!r}; valid: {', '.join(METHODS)}")
        self._store_hyperparameters(alpha1, alpha2, theta, beta, bounds)
        self.n_inducing = check_integer("n_inducing", n_inducing, 1)
        self.max_iter = check_integer("max_iter", max_iter, 0)
        self.n_subset = None if n_subset is None else check_integer("n_subset", n_subset, 2)
        self.kmeans_iter, self.seed = check_integer("kmeans_iter", kmeans_iter, 0), int(seed)
        self.chunk_size = check_integer("chunk_size", chunk_size, 1)
        self.optimizer, self.optimize_inducing = optimizer, bool(optimize_inducing)
        self.jitter, self.max_jitter, self.verbose = float(jitter), float(max_jitter), verbose

    # ------------------------------------------------------------------ fitting
    def fit(self, X: np.ndarray, Y: np.ndarray, optimize: bool = True, inducing: np.ndarray | None = None
            ) -> SparseTrajectoryGP:
        """Fit on windows X (N, T, d) and outputs Y (N, k) (or (N,)); returns self.

        inducing (M, T, d) fixes the inducing windows (else k-means++, see the class docstring); optimize=False
        uses the hyperparameters as they are (unset -> 1, 1, ones, 1e4); no normalisation is done here."""
        t0 = time.perf_counter()
        X, Y = check_training_data(X, Y)
        inducing = None if inducing is None else check_inducing(inducing, X.shape[1:])  # before the state changes
        X, Y = self._set_training_data(X, Y)
        given = self._given()
        if inducing is not None:
            Z, how = inducing.reshape(len(inducing), -1) - self._mu, "given"
        elif len(X) <= self.n_inducing:
            Z, how = self._Xc.copy(), "all training windows"
        else:
            Z, how = kmeans_pp(self._Xc, self.n_inducing, self.seed, self.kmeans_iter), "k-means++"
        self._Z, self.inducing_source_ = Z, how
        t_prep = time.perf_counter()
        if optimize:
            hyper, search, start = self._search(given)
        else:
            hyper = start = given.resolved(self.window_shape_)
            search = no_search()
            self.bounds_ = resolve_bounds(self.bounds, Y)
        t_post = time.perf_counter()
        self._factorize(hyper, warn=True)
        t1 = time.perf_counter()
        times = {"time_prepare_s": t_prep - t0, "time_optimize_s": search.pop("time_optimize_s"),
                 "time_posterior_s": t1 - t_post, "time_s": t1 - t0}
        self.fit_info_ = fit_report(self.OBJECTIVE, self.bound_, search, start.to_dict(), len(X), times)
        return self

    def _search(self, given: Hyperparameters) -> tuple[Hyperparameters, dict[str, Any], Hyperparameters]:
        """Maximise the bound on the optimisation windows (all, or a seeded subset of n_subset) over the log
        hyperparameters (and the inducing windows with optimize_inducing): (result, the search's part of
        fit_info_, start)."""
        N, F = self._Xc.shape
        X, Y = self._Xc, self.Y_train_
        if self.n_subset is not None and N > self.n_subset:
            idx = np.sort(np.random.default_rng(self.seed).choice(N, self.n_subset, replace=False))
            X, Y = X[idx], Y[idx]
        start = given.data_start(self._Xc, Y, self.window_shape_)
        self.bounds_ = resolve_bounds(self.bounds, Y)
        lo, hi = log_box(self.bounds_, F)
        nz = self._Z.size if self.optimize_inducing else 0
        lo, hi = np.concatenate([lo, np.full(nz, -np.inf)]), np.concatenate([hi, np.full(nz, np.inf)])

        def objective(q: np.ndarray) -> tuple[float, np.ndarray, float]:
            Z = q[F + 3:].reshape(self._Z.shape) if nz else self._Z
            val, g, gZ, eps = self._bound_and_grad(X, Y, Z, q[:F + 3], nz > 0, warn=False)
            return val, (np.concatenate([g, gZ.ravel()]) if nz else g), eps

        best, search = maximize(objective, np.concatenate([start.log_vector(), self._Z.ravel()[:nz]]), lo, hi,
                                n_hyper=F + 3, n_values=len(X) * self.n_outputs_, optimizer=self.optimizer,
                                max_iter=self.max_iter, verbose=self.verbose, desc="SparseTrajectoryGP")
        if nz:
            self._Z = best[F + 3:].reshape(self._Z.shape).copy()
        start = Hyperparameters.from_log_vector(search.pop("start")[:F + 3], self.window_shape_)
        search["n_optimized_on"] = len(X)
        return Hyperparameters.from_log_vector(best[:F + 3], self.window_shape_), search, start

    def _bound_and_grad(self, X: np.ndarray, Y: np.ndarray, Z: np.ndarray, vec: np.ndarray, wrt_inducing: bool,
                        warn: bool = True, eval_gradient: bool = True
                        ) -> tuple[float, np.ndarray | None, np.ndarray | None, float]:
        """(bound, gradient w.r.t. the log vector, gradient w.r.t. Z or None, jitter used)."""
        a1, w, beta = split_log_vector(vec)
        cache = [] if eval_gradient and len(X) * len(Z) * 8 <= _CACHE_BYTES else None  # Knm for both passes
        fac = sb.factorize(X, Y, Z, a1, w, beta, self.jitter, self.max_jitter, self.chunk_size, warn, cache,
                           variance_factor=False)
        if not eval_gradient:
            return fac.bound, None, None, fac.eps
        g, gZ = sb.bound_gradient(X, Y, Z, a1, w, beta, fac, self.chunk_size, wrt_inducing, cache)
        return fac.bound, g, gZ, fac.eps

    def _factorize(self, hyper: Hyperparameters, warn: bool) -> None:
        """Posterior on all training windows at ``hyper``: gamma_ (M, k), Cv_ (M, M); then
        ``hyperparameters_ = hyper``."""
        self._require_training_data("a new posterior")
        a1, w = hyper.alpha1, hyper.ard_weights()
        fac = sb.factorize(self._Xc, self.Y_train_, self._Z, a1, w, hyper.beta, self.jitter, self.max_jitter,
                           self.chunk_size, warn=warn)
        # R (upper triangular) with R^T R = G^T G = Cv: the variance's stable factor, half of it stored
        self._set_posterior(hyper, fac.gamma, np.linalg.qr(fac.G, mode="r"), fac.bound, fac.eps)

    def _set_posterior(self, hyper: Hyperparameters, gamma: np.ndarray, R: np.ndarray, bound: float,
                       eps: float) -> None:
        """The fitted state from the posterior: gamma (M, k), R (M, M) upper triangular with R^T R = Cv."""
        a1, w = hyper.alpha1, hyper.ard_weights()
        self.gamma_, self.Cv_, self.bound_, self.jitter_ = gamma, R.T @ R, float(bound), float(eps)
        self._G = R  # the variance's stable form (sparse_bound.predictive_variance)
        self._a1, self._sqrt_w = a1, np.sqrt(w)  # the prediction fast path: scaled windows
        self._w = self._sqrt_w**2
        self._Zs = self._Z * self._sqrt_w
        self._zz = np.einsum("mf,mf->m", self._Zs, self._Zs)
        self._weighted_by_dtype = {}
        self.hyperparameters_ = hyper

    def _restore(self, hyper: Hyperparameters, arrays: dict[str, np.ndarray]) -> None:
        """The fitted state from the stored posterior (see the module docstring): no training windows."""
        Z = check_inducing(arrays["inducing"], hyper.theta.shape)
        M, F = len(Z), Z[0].size
        gamma = np.asarray(arrays["gamma"], dtype=np.float64)
        mu = np.asarray(arrays["window_mean"], dtype=np.float64)
        packed = np.asarray(arrays["variance_factor"], dtype=np.float64)
        scalars = np.asarray(arrays["posterior_scalars"], dtype=np.float64)
        if gamma.ndim != 2 or len(gamma) != M or mu.shape != (F,) or packed.shape != (M * (M + 1) // 2,) \
                or scalars.shape != (2,):
            raise ValueError(f"posterior arrays of shapes gamma {gamma.shape}, window_mean {mu.shape}, "
                             f"variance_factor {packed.shape}, posterior_scalars {scalars.shape} do not fit "
                             f"{M} inducing windows of {F} features")
        if not (np.all(np.isfinite(gamma)) and np.all(np.isfinite(mu)) and np.all(np.isfinite(packed))):
            raise ValueError("non-finite values (NaN or inf) in the stored posterior")
        R = np.zeros((M, M))
        R[np.triu_indices(M)] = packed
        self.__dict__.pop("hyperparameters_", None)
        self.X_train_ = self.Y_train_ = self._Xc = None
        self.window_shape_, self.n_features_in_, self.n_outputs_ = tuple(Z.shape[1:]), F, gamma.shape[1]
        self._mu = mu
        self._Z, self.inducing_source_ = Z.reshape(M, -1) - mu, "given"
        self._set_posterior(hyper, gamma, R, scalars[0], scalars[1])

    def _fitted_arrays(self) -> dict[str, np.ndarray]:
        M = len(self._Z)
        return {"inducing": self.inducing_, "window_mean": self._mu, "gamma": self.gamma_,
                "variance_factor": self._G[np.triu_indices(M)], "posterior_scalars": np.array([self.bound_,
                                                                                               self.jitter_])}

    def _require_training_data(self, what: str) -> None:
        if getattr(self, "_Xc", None) is None or self.Y_train_ is None:
            raise NotFittedError(f"{what} needs the training windows, which a saved SparseTrajectoryGP does not "
                                 "keep (its file holds the inducing windows and posterior): fit it again on its data")

    def _centres(self) -> np.ndarray:
        return self._Z

    def _posterior_weights(self) -> np.ndarray:
        return self.gamma_

    # ------------------------------------------------------------------ bound
    @property
    def inducing_(self) -> np.ndarray:
        """The inducing windows (M, T, d) in the units of the training windows."""
        if not self.is_fitted:
            raise NotFittedError("no inducing windows yet: call fit first")
        return (self._Z + self._mu).reshape(len(self._Z), *self.window_shape_)

    def log_marginal_likelihood(self, eval_gradient: bool = False, wrt_inducing: bool = False
                                ) -> float | tuple[float, np.ndarray] | tuple[float, np.ndarray, np.ndarray]:
        """The collapsed bound (Titsias 2009) summed over the k columns, on all training windows at the fitted
        hyperparameters (<= eq. (6); equal with inducing = the training windows); with eval_gradient also its
        gradient w.r.t. ``log_hyperparameters`` (T*d + 3,), and with wrt_inducing too the gradient w.r.t. the
        inducing windows (M, T, d)."""
        self._require_fit()
        if not eval_gradient:
            return self.bound_
        self._require_training_data("the bound's gradient")
        val, g, gZ, _ = self._bound_and_grad(self._Xc, self.Y_train_, self._Z, self.log_hyperparameters,
                                             wrt_inducing)
        return (val, g, gZ.reshape(len(self._Z), *self.window_shape_)) if wrt_inducing else (val, g)

    # ------------------------------------------------------------------ prediction
    def predict(self, X: np.ndarray, return_var: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Mean (M, k) of windows X (M, T, d); with return_var also the latent variance (M,) (the sparse
        eq. (3); add 1/beta for the noisy-observation variance)."""
        self._require_fit()
        Ks = self._kstar(self._flat(X))  # k*m (M, M_ind)
        mean = Ks @ self.gamma_
        if not return_var:
            return mean
        return mean, sb.predictive_variance(Ks, self._G, self._a1)[0]

    def predict_with_gradients(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Mean (M, k), var (M,), dmean (M, k, T, d) = d mean[m, c] / d X[m] and dvar (M, T, d) = d var[m] / d X[m]
        (TrajectoryGP's layout; where the variance is clipped at 0, dvar is that of the unclipped expression)."""
        self._require_fit()
        Xs = self._flat(X)
        M, (T, d), k = len(Xs), self.window_shape_, self.n_outputs_
        Ks = self._kstar(Xs)
        mean, var, dmean, dvar = sb.predictive_gradients(Xs, Ks, self._Z, self.gamma_, self._G, self._a1,
                                                         self._w, self._weighted_centres(np.dtype(np.float64)))
        return mean, var, dmean.reshape(M, k, T, d), dvar.reshape(M, T, d)

    def _kstar(self, Xs: np.ndarray) -> np.ndarray:
        """k*m rows (M, M_ind) of centred flattened windows Xs (M, F) on the cached scaled inducing windows."""
        return sb.scaled_cross_kernel(Xs * self._sqrt_w, self._Zs, self._zz, self._a1)

    def predict_with_vjp(self, X: np.ndarray, cotangent: Callable[[np.ndarray, np.ndarray], np.ndarray]
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Mean (M, k), var (M,), sum_c rho[m, c] dmean[m, c] (M, T, d) and dvar (M, T, d), rho =
        cotangent(mean, var) (M, k): :meth:`predict_with_gradients` contracted with rho, without the Jacobian."""
        self._require_fit()
        Xs = self._flat(X)
        M, (T, d) = len(Xs), self.window_shape_
        Ks = self._kstar(Xs)
        mean, var, dvar = sb.predictive_mean_var(Xs, Ks, self._Z, self.gamma_, self._G, self._a1, self._w)
        rho = cotangent(mean, var)
        g = gk.mean_vjp(Xs, Ks, self._Z, self.gamma_, mean, self._w, rho)
        return mean, var, g.reshape(M, T, d), dvar.reshape(M, T, d)
