"""SparseTrajectoryGP: the variational inducing-point GP of Titsias (2009) (collapsed bound, "SGPR" / VFE) with
the trajectory kernel of eq. (1), for tens of thousands of training windows.

M inducing windows Z (M, T, d) summarise the N training windows; the k output columns share the kernel.
Fitting maximises the collapsed bound (summed over the columns) instead of eq. (6); with Z = X it equals eq. (6).
Prediction: mean m(x*) = k*m gamma (M, k), latent variance v(x*) = a1 - k*m^T (Kmm^-1 - (Kmm + beta Kmn Knm)^-1)
k*m (the sparse counterpart of eq. 3). The numerical core is in :mod:`humanpred.gp.sparse_bound`, the choice of
inducing windows in :mod:`humanpred.gp.inducing`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

import humanpred.gp.kernel as gk
import humanpred.gp.sparse_bound as sb
from humanpred.errors import InputError, ModelFileError, NotFittedError
from humanpred.gp.boxmin import METHODS, at_bounds, minimize_in_box
from humanpred.gp.checks import require_current_factor
from humanpred.gp.exact import TrajectoryGP, _as_float, _check_hyper, check_training_data
from humanpred.gp.inducing import kmeans_pp

SPARSE_GP_FORMAT = "humanpred.sparse_trajectory_gp"
SPARSE_GP_FORMAT_VERSION = 1
_UNSET = {"alpha1": 1.0, "alpha2": 1.0, "beta": 1e4}  # the values None stands for with optimize=False
_CACHE_BYTES = 256 * 2**20  # keep the N x M kernel between the bound's two passes up to this size
_BOUND_KEYS = ("alpha1", "alpha2", "theta", "beta")
_SETTINGS = ("n_inducing", "optimizer", "max_iter", "bounds", "optimize_inducing", "n_subset", "kmeans_iter",
             "seed", "jitter", "max_jitter", "chunk_size", "verbose")


class SparseTrajectoryGP:
    """Sparse GP regression from windows (N, T, d) to outputs (N, k) with the kernel of eq. (1).

    Settings; ``fit`` sets ``alpha1``, ``alpha2``, ``theta``, ``beta`` and the learned state.

    Args:
        n_inducing: number M of inducing windows (k-means++ on the normalised training windows, seeded by
            ``seed``; all training windows if N <= M), unless ``fit(inducing=...)`` fixes them.
        alpha1, alpha2, theta (T, d), beta: hyperparameters of eq. (1) and the noise precision; None = not
            set: ``fit(optimize=True)`` starts unset ones from the data (alpha1 = mean column variance v of Y,
            alpha2 = 1, theta[t, j] = 1 / (T d var(x[:, t, j])), beta = 100 / v, as TrajectoryGP), and
            ``optimize=False`` uses 1, 1, ones, 1e4.
        optimizer: "lbfgsb" (L-BFGS-B with bounds) or "cg" (CG on the bound clipped into the box).
            Both minimise -bound / (n k) and keep the best point evaluated; ``fit_info_`` reports the run.
        max_iter: optimizer iterations.
        bounds: dict with any of "alpha1", "alpha2", "theta", "beta" -> (low, high); defaults relative to v:
            alpha1 [1e-4 v, 1e4 v], alpha2 [1e-4, 1e4], theta [1e-8, 1e8], beta [1e-2 / v, 1e8 / v].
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

    def __init__(
        self, n_inducing: int = 500, alpha1: float | None = None, alpha2: float | None = None,
        theta: np.ndarray | None = None, beta: float | None = None, optimizer: str = "lbfgsb",
        max_iter: int = 200, bounds: dict[str, tuple[float, float]] | None = None,
        optimize_inducing: bool = False, n_subset: int | None = 5000, kmeans_iter: int = 5, seed: int = 0,
        jitter: float = 1e-10, max_jitter: float = 1e-4, chunk_size: int = 4096, verbose: bool = False,
    ) -> None:
        if optimizer not in METHODS:
            raise InputError(f"unknown optimizer {optimizer!r}; valid: {', '.join(METHODS)}")
        if bounds is not None and (not isinstance(bounds, dict) or set(bounds) - set(_BOUND_KEYS)):
            raise InputError(f"bounds must be a dict with keys among {', '.join(_BOUND_KEYS)}")
        for name, val, low in (("n_inducing", n_inducing, 1), ("max_iter", max_iter, 0),
                               ("kmeans_iter", kmeans_iter, 0), ("chunk_size", chunk_size, 1),
                               ("n_subset", 2 if n_subset is None else n_subset, 2)):
            if isinstance(val, bool) or not isinstance(val, int | np.integer) or val < low:
                raise InputError(f"{name} = {val!r} must be an integer >= {low}")
        if theta is not None:
            theta = _as_float("theta", theta, 2, "(T, d)").copy()
        _check_hyper(a1=1.0 if alpha1 is None else alpha1, a2=1.0 if alpha2 is None else alpha2,
                     beta=1.0 if beta is None else beta, theta=theta)
        self.alpha1 = None if alpha1 is None else float(alpha1)
        self.alpha2 = None if alpha2 is None else float(alpha2)
        self.theta, self.beta = theta, None if beta is None else float(beta)
        self.n_inducing, self.optimizer, self.max_iter, self.bounds = int(n_inducing), optimizer, int(max_iter), bounds
        self.optimize_inducing, self.n_subset = bool(optimize_inducing), n_subset
        self.kmeans_iter, self.seed, self.chunk_size = int(kmeans_iter), int(seed), int(chunk_size)
        self.jitter, self.max_jitter, self.verbose = float(jitter), float(max_jitter), verbose
        self.is_fitted = False
        self.fit_info_: dict[str, Any] = {}

    # ------------------------------------------------------------------ hyperparameters
    @property
    def log_hyperparameters(self) -> np.ndarray:
        """[log a1, log a2, log Theta.ravel() (T*d, row-major over (t, j)), log beta]  (T*d + 3,); unset
        values count as 1, 1, ones, 1e4."""
        a1, a2, theta, beta = self._values()
        with np.errstate(divide="ignore"):
            return np.log(np.concatenate([[a1, a2], theta.ravel(), [beta]]))

    def set_log_hyperparameters(self, vec: np.ndarray) -> None:
        """Set alpha1, alpha2, theta, beta from a log vector (layout of ``log_hyperparameters``); if fitted,
        the posterior is recomputed."""
        T, d = self._shape()
        vec = _as_float("log-hyperparameter vector", vec, 1, f"({T * d + 3},)")
        if vec.size != T * d + 3:
            raise InputError(f"log-hyperparameter vector has {vec.size} entries; expected T*d + 3 = {T * d + 3}")
        e = np.exp(vec)
        self.alpha1, self.alpha2, self.beta, self.theta = float(e[0]), float(e[1]), float(e[-1]), e[2:-1].reshape(T, d)
        if self.is_fitted:
            self._factorize(warn=True)

    def _values(self) -> tuple[float, float, np.ndarray, float]:
        """(a1, a2, theta (T, d), beta) with unset values replaced by 1, 1, ones, 1e4."""
        pick = [_UNSET[n] if getattr(self, n) is None else getattr(self, n) for n in ("alpha1", "alpha2", "beta")]
        theta = self.theta if self.theta is not None else np.ones(self._shape())
        return pick[0], pick[1], theta, pick[2]

    def _shape(self) -> tuple[int, int]:
        if self.is_fitted:
            return self.history, self.dim
        if self.theta is not None:
            return self.theta.shape
        raise NotFittedError("the window shape (T, d) is unknown: call fit first or pass theta")

    def _key(self) -> tuple:
        a1, a2, theta, beta = self._values()
        return a1, a2, theta.tobytes(), beta  # the inducing windows change only inside fit

    # ------------------------------------------------------------------ fitting
    def fit(self, X: np.ndarray, Y: np.ndarray, optimize: bool = True, inducing: np.ndarray | None = None
            ) -> SparseTrajectoryGP:
        """Fit on windows X (N, T, d) and outputs Y (N, k) (or (N,)); returns self.

        inducing (M, T, d) fixes the inducing windows (else k-means++, see the class docstring); optimize=False
        uses the hyperparameters as they are (unset -> 1, 1, ones, 1e4); no normalisation is done here."""
        t0 = time.perf_counter()
        X, Y = check_training_data(X, Y, self.theta)
        N, T, d = X.shape
        if inducing is not None:
            inducing = _as_float("inducing", inducing, 3, f"(M, {T}, {d}): M inducing windows like X's")
            if inducing.shape[1:] != (T, d) or len(inducing) < 1:
                raise InputError(f"inducing has shape {inducing.shape}; expected (M, {T}, {d}) with M >= 1")
        Xf = X.reshape(N, T * d)
        mu = Xf.mean(axis=0)
        self.X_train_, self.Y_train_ = X.copy(), Y.copy()
        self.history, self.dim, self.n_outputs = T, d, Y.shape[1]
        self._mu, self._Xc = mu, Xf - mu
        if inducing is not None:
            Z, how = inducing.reshape(len(inducing), T * d) - mu, "given"
        elif N <= self.n_inducing:
            Z, how = self._Xc.copy(), "all training windows"
        else:
            Z, how = kmeans_pp(self._Xc, self.n_inducing, self.seed, self.kmeans_iter), "k-means++"
        self._Z = Z
        t_ind = time.perf_counter() - t0
        self.is_fitted, self._gammaZ_by_dtype, self.fit_info_ = True, {}, {}
        try:
            if optimize:
                self._optimize()
            else:
                a1, a2, theta, beta = self._values()
                self.alpha1, self.alpha2, self.theta, self.beta = a1, a2, theta.copy(), beta
            t_post = time.perf_counter()
            self._factorize(warn=True)
        except BaseException:
            self.is_fitted = False
            raise
        self.fit_info_.update({"inducing": how, "n_inducing": len(Z), "n_train": N, "bound": self.bound_,
                               "time_inducing_s": t_ind, "time_posterior_s": time.perf_counter() - t_post,
                               "time_total_s": time.perf_counter() - t0})
        return self

    def _auto_start(self, Y: np.ndarray) -> tuple[np.ndarray, dict[str, tuple[float, float]]]:
        """Start log vector and resolved bounds (the rules of the class docstring)."""
        F = self._Xc.shape[1]
        v = max(float(Y.var(axis=0).mean()), 1e-12)
        var_f = self._Xc.var(axis=0)
        informative = var_f > 1e-12 * max(float(var_f.max()), 1e-300)
        var_f = np.where(informative, var_f, np.median(var_f[informative]) if informative.any() else 1.0)
        a1 = v if self.alpha1 is None else self.alpha1
        a2 = 1.0 if self.alpha2 is None else self.alpha2
        theta = 1.0 / (F * var_f) if self.theta is None else self.theta.ravel()
        beta = 100.0 / v if self.beta is None else self.beta
        bounds = {"alpha1": (1e-4 * v, 1e4 * v), "alpha2": (1e-4, 1e4), "theta": (1e-8, 1e8),
                  "beta": (1e-2 / v, 1e8 / v)}
        bounds.update(self.bounds or {})
        with np.errstate(divide="ignore"):
            return np.log(np.concatenate([[a1, a2], theta, [beta]])), bounds

    def _optimize(self) -> None:
        t0 = time.perf_counter()
        N, F = self._Xc.shape
        X, Y = self._Xc, self.Y_train_
        if self.n_subset is not None and N > self.n_subset:
            idx = np.sort(np.random.default_rng(self.seed).choice(N, self.n_subset, replace=False))
            X, Y = X[idx], Y[idx]
        start, bounds = self._auto_start(Y)
        lo, hi = (np.log([bounds["alpha1"][i], bounds["alpha2"][i]] + [bounds["theta"][i]] * F + [bounds["beta"][i]])
                  for i in (0, 1))
        if np.any(lo > hi):
            raise InputError(f"bounds {bounds} have a low value above the high value")
        nz = self._Z.size if self.optimize_inducing else 0
        lo, hi = np.concatenate([lo, np.full(nz, -np.inf)]), np.concatenate([hi, np.full(nz, np.inf)])
        start = np.concatenate([start, self._Z.ravel()[:nz]])
        scale = 1.0 / (len(X) * self.n_outputs)  # per-value bound: gtol independent of N and k
        jittered = [0]

        def objective(q: np.ndarray) -> tuple[float, np.ndarray]:
            Z = q[F + 3:].reshape(self._Z.shape) if nz else self._Z
            val, g, gZ, eps = self._bound_and_grad(X, Y, Z, q[:F + 3], nz > 0, warn=False)
            jittered[0] += eps > 0
            return -val * scale, -scale * (np.concatenate([g, gZ.ravel()]) if nz else g)

        res = minimize_in_box(objective, start, lo, hi, self.optimizer, self.max_iter, "SparseTrajectoryGP",
                              self.verbose)
        best_p = res.x
        self.bounds_ = bounds
        if nz:
            self._Z = best_p[F + 3:].reshape(self._Z.shape).copy()
        e = np.exp(best_p[:F + 3])
        self.alpha1, self.alpha2, self.beta = float(e[0]), float(e[1]), float(e[-1])
        self.theta = e[2:-1].reshape(self.history, self.dim)
        self.fit_info_ = {
            "success": res.success, "message": res.message, "optimizer": res.method, "n_iter": res.n_iter,
            "n_eval": res.n_eval, "n_optimized_on": len(X), "optimize_inducing": self.optimize_inducing,
            "bound_initial": -res.fun_initial / scale, "bound_final": -res.fun / scale,
            "n_jittered_evals": int(jittered[0]),
            "at_bounds": at_bounds(best_p[:F + 3], lo[:F + 3], hi[:F + 3]),
            "time_optimize_s": time.perf_counter() - t0,
        }

    def _bound_and_grad(self, X: np.ndarray, Y: np.ndarray, Z: np.ndarray, vec: np.ndarray, wrt_inducing: bool,
                        warn: bool = True, eval_gradient: bool = True
                        ) -> tuple[float, np.ndarray | None, np.ndarray | None, float]:
        """(bound, gradient w.r.t. the log vector, gradient w.r.t. Z or None, jitter used)."""
        e = np.exp(vec)
        a1, w, beta = e[0], e[1] * e[2:-1], e[-1]
        cache = [] if eval_gradient and len(X) * len(Z) * 8 <= _CACHE_BYTES else None  # Knm for both passes
        fac = sb.factorize(X, Y, Z, a1, w, beta, self.jitter, self.max_jitter, self.chunk_size, warn, cache)
        if not eval_gradient:
            return fac.bound, None, None, fac.eps
        g, gZ = sb.bound_gradient(X, Y, Z, a1, w, beta, fac, self.chunk_size, wrt_inducing, cache)
        return fac.bound, g, gZ, fac.eps

    def _factorize(self, warn: bool) -> None:
        """Posterior on all training windows at the current hyperparameters: gamma_ (M, k), Cv_ (M, M)."""
        a1, a2, theta, beta = self._values()
        _check_hyper(a1=a1, a2=a2, beta=beta, theta=theta)
        fac = sb.factorize(self._Xc, self.Y_train_, self._Z, a1, a2 * theta.ravel(), beta, self.jitter,
                           self.max_jitter, self.chunk_size, warn=warn)
        self.gamma_, self.Cv_, self.bound_, self.jitter_ = fac.gamma, fac.Cv, fac.bound, fac.eps
        self._G = fac.G  # the variance's stable form (sparse_bound.predictive_variance)
        self._a1, self._sqrt_w = a1, np.sqrt(a2 * theta.ravel())  # the prediction fast path: scaled windows
        self._Zs = self._Z * self._sqrt_w
        self._zz = np.einsum("mf,mf->m", self._Zs, self._Zs)
        self._gammaZ_by_dtype: dict[np.dtype, np.ndarray] = {}
        self._factor_key = self._key()

    def _require_fit(self) -> None:
        require_current_factor(self)

    # ------------------------------------------------------------------ bound
    @property
    def inducing_(self) -> np.ndarray:
        """The inducing windows (M, T, d) in the units of the training windows."""
        if not self.is_fitted:
            raise NotFittedError("no inducing windows yet: call fit first")
        return (self._Z + self._mu).reshape(len(self._Z), self.history, self.dim)

    def log_marginal_likelihood(self, eval_gradient: bool = False, wrt_inducing: bool = False
                                ) -> float | tuple[float, np.ndarray] | tuple[float, np.ndarray, np.ndarray]:
        """The collapsed bound (Titsias 2009) summed over the k columns, on all training windows at the current
        hyperparameters (<= eq. (6); equal with inducing = the training windows); with eval_gradient also its
        gradient w.r.t. ``log_hyperparameters`` (T*d + 3,), and with wrt_inducing too the gradient w.r.t. the
        inducing windows (M, T, d)."""
        self._require_fit()
        if not eval_gradient:
            return self.bound_
        val, g, gZ, _ = self._bound_and_grad(self._Xc, self.Y_train_, self._Z, self.log_hyperparameters,
                                             wrt_inducing)
        return (val, g, gZ.reshape(len(self._Z), self.history, self.dim)) if wrt_inducing else (val, g)

    # ------------------------------------------------------------------ prediction
    def _flat(self, X: np.ndarray) -> np.ndarray:
        X = _as_float("X", X, 3, "(M, T, d): M windows of T states (one window: X[None])")
        if X.shape[1:] != (self.history, self.dim):
            raise InputError(f"X windows are {X.shape[1:]}, the GP was trained on {(self.history, self.dim)}; "
                             "pass windows of that shape")
        return X.reshape(len(X), -1) - self._mu

    def predict(self, X: np.ndarray, return_var: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Mean (M, k) of windows X (M, T, d); with return_var also the latent variance (M,) (the sparse
        eq. (3); add 1/beta for the noisy-observation variance)."""
        self._require_fit()
        Xs = self._flat(X)
        Ks = self._kstar(Xs)  # k*m (M, M_ind)
        mean = Ks @ self.gamma_
        if not return_var:
            return mean
        return mean, sb.predictive_variance(Ks, self._G, self._a1)[0]

    def predict_with_gradients(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Mean (M, k), var (M,), dmean (M, k, T, d) = d mean[m, c] / d X[m] and dvar (M, T, d) = d var[m] / d X[m]
        (TrajectoryGP's layout; where the variance is clipped at 0, dvar is that of the unclipped expression)."""
        self._require_fit()
        Xs = self._flat(X)
        M, T, d, k = len(Xs), self.history, self.dim, self.n_outputs
        Ks = self._kstar(Xs)
        mean, var, dmean, dvar = sb.predictive_gradients(Xs, Ks, self._Z, self.gamma_, self._G, self._a1,
                                                         self._sqrt_w**2, self._gamma_z(np.dtype(np.float64)))
        return mean, var, dmean.reshape(M, k, T, d), dvar.reshape(M, T, d)

    def predict_mean_jacobian(self, X: np.ndarray, dtype: type | str = "auto") -> tuple[np.ndarray, np.ndarray]:
        """Mean (M, k) and dmean (M, k, T, d) alone, the Jacobian's O(M M_ind k T d) product in ``dtype`` (see
        :meth:`humanpred.gp.TrajectoryGP.predict_mean_jacobian`)."""
        self._require_fit()
        Xs = self._flat(X)
        M, T, d, k = len(Xs), self.history, self.dim, self.n_outputs
        Ks = self._kstar(Xs)
        mean = Ks @ self.gamma_
        gz = self._gamma_z(gk.jacobian_dtype(dtype, self.gamma_))
        dmean = gk.mean_jacobian(Xs, Ks, self._Z, self.gamma_, mean, self._sqrt_w**2, gz)
        return mean, dmean.reshape(M, k, T, d)

    def _kstar(self, Xs: np.ndarray) -> np.ndarray:
        """k*m rows (M, M_ind) of centred flattened windows Xs (M, F) on the cached scaled inducing windows."""
        return sb.scaled_cross_kernel(Xs * self._sqrt_w, self._Zs, self._zz, self._a1)

    def _gamma_z(self, dtype: np.dtype) -> np.ndarray:
        """gamma (x) Z (M_ind, k F) for the mean's Jacobian, cached per dtype."""
        if dtype not in self._gammaZ_by_dtype:
            gz = (self.gamma_[:, :, None] * self._Z[:, None, :]).reshape(len(self._Z), -1)
            self._gammaZ_by_dtype[dtype] = gz.astype(dtype)
        return self._gammaZ_by_dtype[dtype]

    def ard_weights(self) -> np.ndarray:
        """The kernel's inverse squared lengthscales w_f = alpha2 theta_f of eq. (1), over the flattened window
        (T d,) (normalised input units)."""
        self._require_fit()
        return self._sqrt_w**2

    def predict_with_vjp(self, X: np.ndarray, cotangent: Callable[[np.ndarray, np.ndarray], np.ndarray]
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Mean (M, k), var (M,), sum_c rho[m, c] dmean[m, c] (M, T, d) and dvar (M, T, d), rho =
        cotangent(mean, var) (M, k): :meth:`predict_with_gradients` contracted with rho, without the Jacobian."""
        self._require_fit()
        Xs = self._flat(X)
        M, T, d = len(Xs), self.history, self.dim
        Ks = self._kstar(Xs)
        mean, var, dvar = sb.predictive_mean_var(Xs, Ks, self._Z, self.gamma_, self._G, self._a1, self._sqrt_w**2)
        rho = cotangent(mean, var)
        g = gk.mean_vjp(Xs, Ks, self._Z, self.gamma_, mean, self._sqrt_w**2, rho)
        return mean, var, g.reshape(M, T, d), dvar.reshape(M, T, d)

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """(JSON-serialisable dict, dict of arrays): settings, hyperparameters, training and inducing windows."""
        header: dict[str, Any] = {
            "format": SPARSE_GP_FORMAT, "format_version": SPARSE_GP_FORMAT_VERSION,
            "alpha1": self.alpha1, "alpha2": self.alpha2, "beta": self.beta, "has_theta": self.theta is not None,
            "settings": {n: getattr(self, n) for n in _SETTINGS}, "is_fitted": self.is_fitted,
            "fit_info": self.fit_info_,
        }
        header["settings"]["verbose"] = bool(self.verbose)
        arrays: dict[str, np.ndarray] = {}
        if self.theta is not None:
            arrays["theta"] = self.theta
        if self.is_fitted:
            arrays.update(X_train=self.X_train_, Y_train=self.Y_train_, inducing=self.inducing_)
        return header, arrays

    @classmethod
    def from_state_dict(cls, header: dict[str, Any], arrays: dict[str, np.ndarray]) -> SparseTrajectoryGP:
        """Rebuild a model from ``state_dict()``; a fitted one gets its posterior recomputed from the stored
        windows, so its predictions equal the original's."""
        try:
            if header.get("format") != SPARSE_GP_FORMAT:
                raise ValueError(f"format {header.get('format')!r} is not {SPARSE_GP_FORMAT!r}")
            s = dict(header["settings"])
            if set(s) != set(_SETTINGS):
                raise KeyError(f"settings {sorted(s)} differ from {sorted(_SETTINGS)}")
            s["bounds"] = {k: tuple(v) for k, v in s["bounds"].items()} if s["bounds"] else None
            theta = np.asarray(arrays["theta"], dtype=np.float64) if header["has_theta"] else None
            gp = cls(alpha1=header["alpha1"], alpha2=header["alpha2"], theta=theta, beta=header["beta"], **s)
            if header["is_fitted"]:
                gp.fit(np.asarray(arrays["X_train"]), np.asarray(arrays["Y_train"]), optimize=False,
                       inducing=np.asarray(arrays["inducing"]))
            gp.fit_info_ = dict(header.get("fit_info") or {})
        except (KeyError, TypeError, ValueError, AttributeError, InputError) as exc:
            raise ModelFileError(f"SparseTrajectoryGP state is incomplete or inconsistent ({type(exc).__name__}: "
                                 f"{exc}); re-save the model") from None
        return gp

    save = TrajectoryGP.save  # state_dict() as npz + JSON header, atomically (the format is in the header)

    load = classmethod(TrajectoryGP.load.__func__)  # read_npz_header with FORMAT / FORMAT_VERSION below
