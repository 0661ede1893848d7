"""Numerical core of :class:`humanpred.gp.TrajectoryGP`: the trajectory kernel (eq. 1), the Cholesky of
C = K + (1/beta) I with jitter, the log marginal likelihood (eq. 6) and its gradient, and the gradients of
the predictive mean (eq. 2) and variance (eq. 3) w.r.t. the input window.

All functions work on *flattened, centred* windows: a window x (T, d) becomes a feature vector of length
F = T * d (row-major over (t, j), so feature f = t * d + j), and the training mean of every feature is
subtracted (the kernel depends on differences only, so centring changes nothing mathematically but keeps
the expanded squared distance ``|a|^2 + |b|^2 - 2 a.b`` accurate). The per-feature weight of eq. (1) is
w = a2 * Theta.ravel() (F,).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable

import numpy as np
from scipy.linalg import LinAlgError, cho_solve, cholesky, lapack, solve_triangular

from humanpred.errors import NumericalError, UnknownNameError

LOG_2PI = math.log(2.0 * math.pi)


def sq_dist(ZA: np.ndarray, ZB: np.ndarray) -> np.ndarray:
    """Squared Euclidean distances between rows of ZA (NA, F) and ZB (NB, F) -> (NA, NB), clipped >= 0."""
    D = np.einsum("af,af->a", ZA, ZA)[:, None] + np.einsum("bf,bf->b", ZB, ZB)[None, :] - 2.0 * (ZA @ ZB.T)
    return np.maximum(D, 0.0, out=D)


def kernel_matrix(XA: np.ndarray, XB: np.ndarray, a1: float, w: np.ndarray) -> np.ndarray:
    """eq. (1): a1 * exp(-0.5 * sum_f w_f (xa_f - xb_f)^2) for flattened windows XA (NA, F), XB (NB, F)."""
    s = np.sqrt(w)
    K = sq_dist(XA * s, XB * s)
    K *= -0.5
    np.exp(K, out=K)
    K *= a1
    return K


def train_kernel(X: np.ndarray, a1: float, w: np.ndarray) -> np.ndarray:
    """K (N, N) over the training windows X (N, F): eq. (1), exactly symmetric with diagonal a1."""
    K = kernel_matrix(X, X, a1, w)
    K = 0.5 * (K + K.T)
    np.fill_diagonal(K, a1)
    return K


def cholesky_jitter(
    C: np.ndarray, jitter: float, max_jitter: float, warn: bool = True
) -> tuple[np.ndarray, float]:
    """Lower Cholesky factor of C (N, N), adding jitter * mean(diag C) * I (x10 per try) if C is not
    numerically positive definite. Returns (L, relative jitter used, 0.0 if none).

    Raises NumericalError when even max_jitter does not help.
    """
    try:
        return cholesky(C, lower=True, check_finite=False), 0.0
    except LinAlgError:
        pass
    scale = float(np.mean(np.diag(C)))
    eps = jitter
    while eps <= max_jitter * (1 + 1e-9):
        try:
            L = cholesky(C + (eps * scale) * np.eye(C.shape[0]), lower=True, check_finite=False)
        except LinAlgError:
            eps *= 10.0
            continue
        if warn:
            warnings.warn(
                f"C = K + I/beta is not numerically positive definite; added jitter {eps:.1e} * mean(diag C) "
                "to its diagonal (raise the noise floor: a smaller beta or a lower upper bound on beta)",
                RuntimeWarning,
                stacklevel=3,
            )
        return L, eps
    raise NumericalError(
        f"Cholesky of C = K + I/beta failed even with jitter {max_jitter:.1e} * mean(diag C): the training "
        "windows are (near) duplicates for these hyperparameters. Increase beta's floor of the noise, i.e. "
        "use a smaller beta or lower the upper bound on beta in `bounds`, raise max_jitter, or remove "
        "duplicate windows"
    )


def lml_from_factor(L: np.ndarray, alpha: np.ndarray, Y: np.ndarray) -> float:
    """eq. (6) summed over the k columns of Y (N, k), given L = chol(C) and alpha = C^-1 Y (N, k)."""
    N, k = Y.shape
    return float(-0.5 * np.einsum("nk,nk->", Y, alpha) - k * np.log(np.diag(L)).sum() - 0.5 * N * k * LOG_2PI)


def _cho_inverse(L: np.ndarray) -> np.ndarray:
    """C^-1 (N, N) from its lower Cholesky factor L (LAPACK potri: about half the work of solving C X = I)."""
    Cinv, info = lapack.dpotri(L, lower=1)
    if info != 0:
        raise NumericalError(f"inverting C from its Cholesky factor failed (LAPACK potri info {info})")
    diag = np.diag(Cinv).copy()
    Cinv = np.tril(Cinv, -1)
    Cinv += Cinv.T
    Cinv[np.diag_indices_from(Cinv)] = diag
    return Cinv


def lml_gradient(
    X: np.ndarray, K: np.ndarray, L: np.ndarray, alpha: np.ndarray, a1: float, w: np.ndarray, beta: float
) -> np.ndarray:
    """Gradient of the summed eq. (6) w.r.t. [log a1, log a2, log Theta (F), log beta] -> (F + 3,).

    Trace form dL/dp = 0.5 tr(W dC/dp) with W = alpha alpha^T - k C^-1; never an N x N x F tensor:
    with M = W * K (elementwise), sum_ab M_ab (x_af - x_bf)^2 = 2 (M.sum(1) @ X^2)_f - 2 sum_a X_af (M X)_af.
    """
    N, k = alpha.shape
    W = _cho_inverse(L)
    W *= -k
    W += alpha @ alpha.T  # W = alpha alpha^T - k C^-1
    M = W * K
    g_a1 = 0.5 * M.sum()  # dK/dlog a1 = K
    S = 2.0 * (M.sum(axis=1) @ (X * X)) - 2.0 * np.einsum("af,af->f", X, M @ X)  # sum_ab M_ab D_f,ab
    g_theta = -0.25 * w * S  # dK/dlog theta_f = K * (-0.5 a2 theta_f D_f)
    g_a2 = g_theta.sum()  # dK/dlog a2 = sum_f dK/dlog theta_f
    g_beta = -0.5 * np.trace(W) / beta  # dC/dlog beta = -(1/beta) I
    return np.concatenate([[g_a1, g_a2], g_theta, [g_beta]])


def lml_and_grad(
    X: np.ndarray, Y: np.ndarray, a1: float, w: np.ndarray, beta: float, jitter: float, max_jitter: float,
    eval_gradient: bool = True, warn: bool = True,
) -> tuple[float, np.ndarray | None, float]:
    """Summed eq. (6) at (a1, w, beta) on centred flattened X (N, F), Y (N, k).

    Returns (lml, gradient w.r.t. the log-hyperparameters or None, jitter used).
    """
    K = train_kernel(X, a1, w)
    C = K.copy()
    C[np.diag_indices_from(C)] += 1.0 / beta
    L, eps = cholesky_jitter(C, jitter, max_jitter, warn=warn)
    alpha = cho_solve((L, True), Y, check_finite=False)
    lml = lml_from_factor(L, alpha, Y)
    grad = lml_gradient(X, K, L, alpha, a1, w, beta) if eval_gradient else None
    return lml, grad, eps


def predictive_gradients(
    Xs: np.ndarray, X: np.ndarray, L: np.ndarray, alpha: np.ndarray, a1: float, w: np.ndarray,
    alphaX: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean, variance and their gradients w.r.t. the centred flattened test windows Xs (M, F).

    With k_i = c(x*, x_i): dk_i/dx*_f = -k_i w_f (x*_f - x_if), so
    dm_c/dx*_f = -w_f (x*_f m_c - sum_i k_i alpha_ic x_if)                    (from eq. 2)
    dv/dx*_f  = -2 sum_i u_i dk_i/dx*_f = 2 w_f (x*_f sum_i P_i - (P X)_f)     (from eq. 3)
    with u = C^-1 k*, P = u * k*. alphaX (N, k*F), if given, is alpha[:, :, None] * X[:, None, :] reshaped.
    Returns mean (M, k), var (M,), dmean (M, k, F), dvar (M, F).
    """
    Ks, mean, var, dvar = _mean_var_dvar(Xs, X, L, alpha, a1, w)
    return mean, var, mean_jacobian(Xs, Ks, X, alpha, mean, w, alphaX), dvar


#: the largest relative rounding of the mean Jacobian's float32 product that ``jacobian_dtype("auto")`` accepts
#: (a solver's curvature model; the gradient is exact). That rounding grows as ~2 eps32 max|alpha| relative to
#: max|dmean| (the weights cancel in the sum; eps32 = 1.2e-7)
F32_JACOBIAN_TOL = 1e-4


def jacobian_dtype(dtype: type | str, weights: np.ndarray) -> np.dtype:
    """The dtype of the mean Jacobian's product: ``dtype`` itself, or for ``"auto"`` float32 when its estimated
    relative rounding 2 eps32 max|weights| (weights: the GP's alpha or the sparse GP's gamma) is at most
    :data:`F32_JACOBIAN_TOL`, else float64 (an ill-conditioned GP's large weights cancel in the sum)."""
    if isinstance(dtype, str):
        if dtype != "auto":
            raise UnknownNameError("Jacobian dtype", dtype, ("auto", "a numpy float type: np.float32, np.float64"))
        eps32 = float(np.finfo(np.float32).eps)
        return np.dtype(np.float32 if 2.0 * eps32 * float(np.abs(weights).max()) <= F32_JACOBIAN_TOL else np.float64)
    return np.dtype(dtype)


def mean_jacobian(Xs: np.ndarray, Ks: np.ndarray, X: np.ndarray, alpha: np.ndarray, mean: np.ndarray, w: np.ndarray,
                  alphaX: np.ndarray | None = None) -> np.ndarray:
    """dm_c/dx*_f (M, k, F) = -w_f (x*_f m_c - sum_i k_i alpha_ic x_if) of the mean m = Ks alpha (M, k) at test
    windows Xs (M, F), Ks = c(Xs, X) (M, N) on the windows X (N, F) (training or inducing). alphaX (N, k F), if
    given, is alpha[:, :, None] * X[:, None, :] reshaped; the product Ks alphaX (the O(M N k F) part) is made in
    alphaX's precision (float32: about half the time, ~1e-7 relative error), the result is float64."""
    (Ms, F), k = Xs.shape, alpha.shape[1]
    if alphaX is not None:
        KaX = (Ks.astype(alphaX.dtype, copy=False) @ alphaX).reshape(Ms, k, F)
    else:
        KaX = np.stack([(Ks * alpha[:, c]) @ X for c in range(k)], axis=1)
    return -w * (Xs[:, None, :] * mean[:, :, None] - KaX)


def predictive_vjp(
    Xs: np.ndarray, X: np.ndarray, L: np.ndarray, alpha: np.ndarray, a1: float, w: np.ndarray,
    cotangent: Callable[[np.ndarray, np.ndarray], np.ndarray],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """As :func:`predictive_gradients`, but the mean's gradient contracted with a cotangent: returns mean
    (M, k), var (M,), sum_c rho_mc dmean_mc (M, F) and dvar (M, F), rho = cotangent(mean, var) (M, k) (it
    may depend on the prediction, e.g. a residual). O(M N (k + F)) instead of the Jacobian's O(M N k F)."""
    Ks, mean, var, dvar = _mean_var_dvar(Xs, X, L, alpha, a1, w)
    rho = cotangent(mean, var)
    return mean, var, mean_vjp(Xs, Ks, X, alpha, mean, w, rho), dvar


def mean_vjp(Xs: np.ndarray, Ks: np.ndarray, X: np.ndarray, alpha: np.ndarray, mean: np.ndarray, w: np.ndarray,
             rho: np.ndarray) -> np.ndarray:
    """sum_c rho_mc dm_c/dx*_m (M, F) of the mean m = Ks alpha (M, k) at test windows Xs (M, F), Ks = c(Xs, X)
    (M, N) on the windows X (N, F) (training or inducing): -w (x* (rho . m) - (Ks * rho alpha^T) X)."""
    return -w * (Xs * np.einsum("mc,mc->m", rho, mean)[:, None] - (Ks * (rho @ alpha.T)) @ X)


def _mean_var_dvar(Xs: np.ndarray, X: np.ndarray, L: np.ndarray, alpha: np.ndarray, a1: float, w: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Ks (M, N), mean (M, k), var (M,) and dvar (M, F) of :func:`predictive_gradients`."""
    Ks = kernel_matrix(Xs, X, a1, w)  # (M, N)
    mean = Ks @ alpha  # eq. (2)
    V = solve_triangular(L, Ks.T, lower=True, check_finite=False)  # (N, M)
    var = np.maximum(a1 - np.einsum("nm,nm->m", V, V), 0.0)  # eq. (3)
    U = solve_triangular(L, V, lower=True, trans="T", check_finite=False).T  # (M, N) = (C^-1 k*)^T
    P = U * Ks
    dvar = 2.0 * w * (Xs * P.sum(axis=1)[:, None] - P @ X)
    return Ks, mean, var, dvar
