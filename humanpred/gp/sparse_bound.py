"""Numerical core of :class:`humanpred.gp.SparseTrajectoryGP`: the collapsed variational bound of Titsias (2009)
("SGPR" / VFE) with the kernel of eq. (1), its analytic gradient, the posterior and the predictive gradients.

Notation (flattened centred windows as in :mod:`humanpred.gp.kernel`: X (N, F), inducing windows Z (M, F),
per-feature weights w = a2 * Theta.ravel() (F,), noise variance s2 = 1 / beta):

- Kmm = c(Z, Z) (+ jitter), Knm = c(X, Z); Qnn = Knm Kmm^-1 Kmn; Sigma = Qnn + s2 I (N, N, never formed).
- bound F = sum over the k columns y of  log N(y | 0, Sigma) - tr(Knn - Qnn) / (2 s2)      (Titsias eq. 9)
- With Lm = chol(Kmm), At = Lm^-1 Kmn Knm Lm^-T, B = I + beta At = LB LB^T, v = Lm^-1 Kmn Y, c = LB^-1 v:
  ``log|Sigma| = -N log beta + 2 sum log diag LB``, ``y^T Sigma^-1 y = beta y^T y - beta^2 |c|^2``, tr Qnn = tr At.
- Gradient, trace form: dF = sum G_nm * dKnm + sum G_mm * dKmm + sum_n G_nn dKnn_nn + g_s2 ds2 with
  gamma = beta Lm^-T B^-1 v (M, k) (the predictive weights: mean = K*m gamma), Cv = Lm^-T (I - B^-1) Lm^-1,
  residual weights alpha = Sigma^-1 Y = beta (Y - Knm gamma) (N, k):
  G_nm = alpha gamma^T + k beta Knm Cv,  G_mm = -1/2 (gamma gamma^T + k Lm^-T (B - 2 I + B^-1) Lm^-1),
  G_nn = -k beta / 2,  ``g_s2 = 1/2 (|alpha|^2 - k tr Sigma^-1) + k beta^2 / 2 (N a1 - tr At)``,
  tr Sigma^-1 = beta (N - M + tr B^-1).
  Every sum over pairs is contracted as in kernel.lml_gradient (H = G * K elementwise:
  sum_ab H_ab (x_af - z_bf)^2 = (H 1)^T X^2 + (1^T H) Z^2 - 2 (H^T X * Z) summed over rows), so one evaluation
  costs O(N M (M + F)) time and O(chunk * M + M^2 + M F) memory: X is streamed in chunks, no N x N matrix.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgError, cho_solve, cholesky, solve_triangular

from humanpred.errors import NumericalError
from humanpred.gp.kernel import LOG_2PI, cholesky_jitter, kernel_matrix, mean_jacobian, train_kernel


@dataclass
class SparseFactor:
    """The M x M quantities of the bound at one set of hyperparameters (see the module docstring)."""

    Lm: np.ndarray  # (M, M) lower Cholesky of Kmm (+ eps * a1 * I)
    Kmm: np.ndarray  # (M, M) without jitter
    eps: float  # relative jitter added to Kmm (0.0 if none)
    At: np.ndarray  # (M, M) Lm^-1 Kmn Knm Lm^-T
    LB: np.ndarray  # (M, M) lower Cholesky of B = I + beta At
    v: np.ndarray  # (M, k) Lm^-1 Kmn Y
    gamma: np.ndarray  # (M, k) predictive weights
    Cv: np.ndarray  # (M, M) Lm^-T (I - B^-1) Lm^-1 (predictive variance: a1 - k*^T Cv k*)
    bound: float  # the collapsed bound summed over the k columns
    G: np.ndarray | None  # (M, M) with G^T G = Cv (the variance's stable form, see predictive_variance)


def chunks(n: int, size: int) -> Iterator[slice]:
    """Consecutive slices of at most ``size`` rows covering range(n)."""
    for s in range(0, n, size):
        yield slice(s, min(n, s + size))


def _sandwich(Lm: np.ndarray, E: np.ndarray) -> np.ndarray:
    """Lm^-T E Lm^-1 for a symmetric E (M, M), exactly symmetrised."""
    X1 = solve_triangular(Lm, E, lower=True, trans="T", check_finite=False)  # Lm^-T E
    S = solve_triangular(Lm, X1.T, lower=True, trans="T", check_finite=False)  # Lm^-T (Lm^-T E)^T
    return 0.5 * (S + S.T)


def factorize(
    X: np.ndarray, Y: np.ndarray, Z: np.ndarray, a1: float, w: np.ndarray, beta: float, jitter: float,
    max_jitter: float, chunk: int = 4096, warn: bool = True, cache: list[np.ndarray] | None = None,
    variance_factor: bool = True,
) -> SparseFactor:
    """Bound and posterior at (a1, w, beta) for centred flattened X (N, F), Y (N, k) and inducing Z (M, F).
    If ``cache`` is a list, the Knm chunks are appended to it (for bound_gradient; N * M * 8 bytes).
    ``variance_factor=False`` skips G (an M x M eigendecomposition, ``G`` is then None): the bound and its
    gradient do not need it, only the predictive variance does.

    Raises NumericalError when Kmm stays singular with max_jitter."""
    N, k = Y.shape
    M = len(Z)
    Kmm = train_kernel(Z, a1, w)
    try:
        Lm, eps = cholesky_jitter(Kmm, jitter, max_jitter, warn=False)
    except NumericalError:
        raise NumericalError(
            f"Cholesky of Kmm over the {M} inducing windows failed even with jitter {max_jitter:.1e} * a1: the "
            "inducing windows are (near) duplicates for these hyperparameters. Use fewer inducing windows "
            "(n_inducing), remove duplicate windows, or raise max_jitter") from None
    if eps > 0 and warn:
        warnings.warn(f"Kmm over the inducing windows is not numerically positive definite; added jitter "
                      f"{eps:.1e} * a1 to its diagonal (use fewer or more distinct inducing windows)",
                      RuntimeWarning, stacklevel=3)
    Li = solve_triangular(Lm, np.eye(M), lower=True, check_finite=False)  # Lm^-1
    At = np.zeros((M, M))
    v = np.zeros((M, k))
    for sl in chunks(N, chunk):  # one pass over the data: At = A A^T with A = Lm^-1 Kmn (PSD by construction)
        Knm = kernel_matrix(X[sl], Z, a1, w)
        if cache is not None:
            cache.append(Knm)
        A = Li @ Knm.T
        At += A @ A.T
        v += A @ Y[sl]
    At = 0.5 * (At + At.T)
    B = beta * At
    B[np.diag_indices_from(B)] += 1.0
    try:
        LB = cholesky(B, lower=True, check_finite=False)  # B >= I
    except LinAlgError:
        raise NumericalError("B = I + beta Lm^-1 Kmn Knm Lm^-T is not numerically positive definite: Kmm is too "
                             "ill-conditioned; use fewer inducing windows or raise jitter") from None
    c = solve_triangular(LB, v, lower=True, check_finite=False)
    gamma = beta * solve_triangular(Lm, solve_triangular(LB, c, lower=True, trans="T", check_finite=False),
                                    lower=True, trans="T", check_finite=False)
    E = -cho_solve((LB, True), np.eye(M), check_finite=False)
    E[np.diag_indices_from(E)] += 1.0  # I - B^-1, eigenvalues in [0, 1)
    E = 0.5 * (E + E.T)
    Cv = _sandwich(Lm, E)
    G = None
    if variance_factor:
        lam, V = np.linalg.eigh(E)
        G = (V * np.sqrt(np.maximum(lam, 0.0))).T @ Li  # G^T G = Lm^-T (I - B^-1) Lm^-1 = Cv
    yy = float(np.einsum("nk,nk->", Y, Y))
    bound = (-0.5 * N * k * LOG_2PI + 0.5 * N * k * np.log(beta) - k * np.log(np.diag(LB)).sum()
             - 0.5 * (beta * yy - beta**2 * float(np.einsum("mk,mk->", c, c)))  # data fit, log N(y | 0, Sigma)
             - 0.5 * k * beta * (N * a1 - np.trace(At)))  # trace term -tr(Knn - Qnn) / (2 s2)
    return SparseFactor(Lm, Kmm, eps, At, LB, v, gamma, Cv, float(bound), G)


def bound_gradient(
    X: np.ndarray, Y: np.ndarray, Z: np.ndarray, a1: float, w: np.ndarray, beta: float, fac: SparseFactor,
    chunk: int = 4096, wrt_inducing: bool = False, cache: list[np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Gradient of the bound w.r.t. [log a1, log a2, log Theta (F), log beta] (F + 3,) and, with wrt_inducing,
    w.r.t. the (centred flattened) inducing windows Z (M, F); see the module docstring for the formulas.
    ``cache``: the Knm chunks filled by factorize with the same chunk size (else they are recomputed)."""
    N, k = Y.shape
    M, F = Z.shape
    gamma, R = fac.gamma, k * beta * fac.Cv
    sH, aa = 0.0, 0.0
    hx2 = np.zeros(F)
    hcol = np.zeros(M)
    HtX = np.zeros((M, F))
    for i, sl in enumerate(chunks(N, chunk)):  # second pass: G_nm contracted with dKnm, chunk by chunk
        Xc = X[sl]
        Knm = cache[i] if cache else kernel_matrix(Xc, Z, a1, w)
        alpha = beta * (Y[sl] - Knm @ gamma)  # Sigma^-1 Y on this chunk
        H = alpha @ gamma.T
        H += Knm @ R  # G_nm
        H *= Knm  # H = G_nm * Knm
        sH += H.sum()
        aa += float(np.einsum("nk,nk->", alpha, alpha))
        hx2 += H.sum(axis=1) @ (Xc * Xc)
        hcol += H.sum(axis=0)
        HtX += H.T @ Xc
    I = np.eye(M)
    Bi = cho_solve((fac.LB, True), I, check_finite=False)
    B = beta * fac.At + I
    Gmm = -0.5 * (gamma @ gamma.T + k * _sandwich(fac.Lm, B - 2.0 * I + 0.5 * (Bi + Bi.T)))
    Hmm = Gmm * fac.Kmm
    Z2 = Z * Z
    S = hx2 + hcol @ Z2 - 2.0 * np.einsum("mf,mf->f", HtX, Z)  # sum_ab H_ab (x_af - z_bf)^2
    S += 2.0 * (Hmm.sum(axis=1) @ Z2) - 2.0 * np.einsum("mf,mf->f", Hmm @ Z, Z)  # the same over Kmm
    g_theta = -0.5 * w * S  # dK/dlog theta_f = K * (-0.5 w_f D_f)
    g_a1 = sH + Hmm.sum() + fac.eps * a1 * np.trace(Gmm) - 0.5 * k * beta * N * a1  # K, Kmm + eps a1 I, Knn
    tr_sinv = beta * (N - M + np.trace(Bi))
    g_s2 = 0.5 * (aa - k * tr_sinv) + 0.5 * k * beta**2 * (N * a1 - np.trace(fac.At))
    grad = np.concatenate([[g_a1, g_theta.sum()], g_theta, [-g_s2 / beta]])  # ds2/dlog beta = -s2
    if not wrt_inducing:
        return grad, None
    # dKnm_ab/dz_bf = K_ab w_f (x_af - z_bf); Kmm depends on both of its indices (factor 2, G_mm symmetric)
    gZ = w * (HtX - hcol[:, None] * Z) + 2.0 * w * (Hmm @ Z - Hmm.sum(axis=1)[:, None] * Z)
    return grad, gZ


def scaled_cross_kernel(Xs: np.ndarray, Zs: np.ndarray, zz: np.ndarray, a1: float) -> np.ndarray:
    """eq. (1) between windows whose features are already scaled by sqrt(w): Xs (Ms, F), Zs (M, F) with
    ``zz = |Zs|^2`` (M,) precomputed (the prediction fast path: the M x F work is done once per fit) -> (Ms, M)."""
    K = Xs @ Zs.T
    K *= -2.0
    K += np.einsum("mf,mf->m", Xs, Xs)[:, None]
    K += zz[None, :]
    np.maximum(K, 0.0, out=K)
    K *= -0.5
    np.exp(K, out=K)
    K *= a1
    return K


def predictive_gradients(
    Xs: np.ndarray, Ks: np.ndarray, Z: np.ndarray, gamma: np.ndarray, G: np.ndarray, a1: float, w: np.ndarray,
    gammaZ: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sparse predictive mean m = K*m gamma (Ms, k), latent variance v = a1 - k*^T Cv k* (Ms,) and their
    gradients w.r.t. the centred flattened test windows Xs (Ms, F), given Ks = c(Xs, Z) (Ms, M): with
    dk_b/dx*_f = -k_b w_f (x*_f - z_bf),
    dm_c/dx*_f = -w_f (x*_f m_c - sum_b k_b gamma_bc z_bf),  dv/dx*_f = 2 w_f (x*_f sum_b P_b - (P Z)_f),
    P = (K*m Cv) * K*m; gammaZ (M, k*F) is gamma[:, :, None] * Z[:, None, :] reshaped; G as in
    :func:`predictive_variance`. Returns mean (Ms, k), var (Ms,), dmean (Ms, k, F), dvar (Ms, F)."""
    mean, var, dvar = predictive_mean_var(Xs, Ks, Z, gamma, G, a1, w)
    return mean, var, mean_jacobian(Xs, Ks, Z, gamma, mean, w, gammaZ), dvar


def predictive_variance(Ks: np.ndarray, G: np.ndarray, a1: float, with_u: bool = False
                        ) -> tuple[np.ndarray, np.ndarray | None]:
    """The latent variance ``a1 - k*^T Cv k*`` (Ms,) of Ks = c(Xs, Z) (Ms, M) as ``a1 - ||G k*||^2`` with
    ``G^T G = Cv`` (SparseFactor.G: ``(I - B^-1)^(1/2) Lm^-1``), and with ``with_u`` ``U = Ks Cv = (Ks G^T) G``
    (Ms, M) for its gradient. ``k*^T (Cv k*)`` itself loses the variance near the data of a confident GP: Cv's
    entries grow with beta, and that form's rounding exceeds the variance (which then clips to 0 and leaves eq.
    (5)'s variance term noisy); G's entries are their square roots (tests/test_sparse_gp.py,
    test_variance_keeps_its_digits_for_a_confident_gp)."""
    p = Ks @ G.T
    var = np.maximum(a1 - np.einsum("mb,mb->m", p, p), 0.0)
    return var, (p @ G if with_u else None)


def predictive_mean_var(Xs: np.ndarray, Ks: np.ndarray, Z: np.ndarray, gamma: np.ndarray, G: np.ndarray, a1: float,
                        w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """mean (Ms, k), var (Ms,) and dvar (Ms, F) of :func:`predictive_gradients` (no mean gradient), the variance
    by :func:`predictive_variance`."""
    mean = Ks @ gamma
    var, U = predictive_variance(Ks, G, a1, with_u=True)
    P = U * Ks
    dvar = 2.0 * w * (Xs * P.sum(axis=1)[:, None] - P @ Z)
    return mean, var, dvar
