"""Choosing the inducing windows of :class:`humanpred.gp.SparseTrajectoryGP`: seeded k-means++ on the
normalised (per-feature z-scored) flattened windows, then a few Lloyd iterations.

Distances use the BLAS expansion of :func:`humanpred.gp.kernel.sq_dist` in chunks, so N = 50,000 windows of
F = 170 features and M = 500 centres take a few seconds; the k-means++ seeding (Arthur & Vassilvitskii 2007)
runs on a seeded random subset of at most ``max_seed_points`` windows (the seeding is M sequential passes);
the Lloyd iterations use all windows.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix

from humanpred.errors import InputError
from humanpred.gp.kernel import sq_dist
from humanpred.gp.sparse_bound import chunks


def normalise(X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(X - mean) / std per feature of X (N, F); constant features get std 1. Returns (Xn, mean, std)."""
    mu = X.mean(axis=0)
    sd = X.std(axis=0)
    sd = np.where(sd > 1e-12 * max(float(sd.max(initial=0.0)), 1e-300), sd, 1.0)
    return (X - mu) / sd, mu, sd


def _nearest(X: np.ndarray, C: np.ndarray, chunk: int = 8192) -> tuple[np.ndarray, np.ndarray]:
    """Index (N,) of the nearest row of C (M, F) for every row of X (N, F), and the squared distance (N,)."""
    idx = np.empty(len(X), dtype=np.int64)
    d2 = np.empty(len(X))
    for sl in chunks(len(X), chunk):
        D = sq_dist(X[sl], C)
        idx[sl] = D.argmin(axis=1)
        d2[sl] = D[np.arange(len(D)), idx[sl]]
    return idx, d2


def kmeans_pp_seed(X: np.ndarray, m: int, rng: np.random.Generator) -> np.ndarray:
    """Indices (m,) of m distinct rows of X (N, F) drawn by k-means++ seeding (D^2 sampling)."""
    N = len(X)
    sq = np.einsum("nf,nf->n", X, X)
    chosen = [int(rng.integers(N))]
    d2 = np.maximum(sq + sq[chosen[0]] - 2.0 * X @ X[chosen[0]], 0.0)
    for _ in range(1, m):
        total = d2.sum()
        if total <= 0.0:  # fewer distinct windows than m: take unchosen ones at random
            rest = np.setdiff1d(np.arange(N), chosen)
            return np.concatenate([chosen, rng.choice(rest, m - len(chosen), replace=False)]).astype(np.int64)
        i = int(np.searchsorted(np.cumsum(d2), rng.uniform(0.0, total)))
        i = min(i, N - 1)
        chosen.append(i)
        np.minimum(d2, np.maximum(sq + sq[i] - 2.0 * X @ X[i], 0.0), out=d2)
        d2[i] = 0.0
    return np.asarray(chosen, dtype=np.int64)


def kmeans_pp(
    X: np.ndarray, m: int, seed: int = 0, n_iter: int = 5, max_seed_points: int = 5000
) -> np.ndarray:
    """m inducing windows (m, F) for flattened windows X (N, F), in the units of X: k-means++ on the
    normalised windows, n_iter Lloyd iterations (an empty cluster keeps its centre), mapped back.

    Raises InputError if m < 1 or m > N."""
    N = len(X)
    if not 1 <= m <= N:
        raise InputError(f"cannot choose {m} inducing windows from {N} training windows; "
                         f"pass n_inducing between 1 and {N}")
    rng = np.random.default_rng(seed)
    Xn, mu, sd = normalise(X)
    sub = rng.choice(N, max_seed_points, replace=False) if N > max_seed_points else np.arange(N)
    C = Xn[sub[kmeans_pp_seed(Xn[sub], m, rng)]].copy()
    for _ in range(n_iter):
        idx, _ = _nearest(Xn, C)
        counts = np.bincount(idx, minlength=m)
        sums = csr_matrix((np.ones(N), (idx, np.arange(N))), shape=(m, N)) @ Xn  # per-cluster sums
        keep = counts > 0
        C_new = C.copy()
        C_new[keep] = sums[keep] / counts[keep, None]
        if np.allclose(C_new, C, rtol=0.0, atol=1e-10):
            C = C_new
            break
        C = C_new
    return C * sd + mu
