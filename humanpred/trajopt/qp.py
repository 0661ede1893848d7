"""The SQP's quadratic subproblem, solved by exploiting its band.

    min_dx  0.5 dx^T H dx + g^T dx   s.t.  A dx = b,  C dx >= e,  lo <= dx <= hi

H (n, n) is symmetric positive definite and banded (the Gauss-Newton Hessian of eq. (5) in the states:
window k couples the T + 1 states it touches, bandwidth (T + 1) d); A (m, n) holds the few goal rows.

:func:`solve_banded_qp` (no C): a banded Cholesky of H (scipy.linalg.cholesky_banded, O(n u^2) for
bandwidth u), the goal rows by the Schur complement A H^-1 A^T (m x m), and the bounds by an active-set loop:
variables that leave their box are fixed on it (their rows and columns of H replaced by the identity,
which keeps the band), fixed ones whose multiplier has the wrong sign are released, until neither happens.
:func:`solve_osqp`: the general QP by OSQP through qpsolvers (the fallback when many bounds are active or
the loop does not settle, with inequality rows C, and the cross-check in the tests).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgError, cho_solve_banded, cholesky_banded

__all__ = ["QPSolution", "band_lower", "solve_banded_qp", "solve_osqp"]


@dataclass
class QPSolution:
    """dx (n,); lam (m,) equality and nu (p,) inequality multipliers (grad = H dx + g + A^T lam - C^T nu
    - mu_bounds = 0); at_lo / at_hi (n,) the active bounds; ok False when the solver failed (message)."""

    dx: np.ndarray
    lam: np.ndarray
    nu: np.ndarray
    at_lo: np.ndarray
    at_hi: np.ndarray
    iterations: int
    method: str
    ok: bool = True
    message: str = ""


def band_lower(H: np.ndarray, u: int) -> np.ndarray:
    """Lower banded storage (u + 1, n) of a symmetric (n, n) matrix: ab[o, j] = H[j + o, j]."""
    n = H.shape[0]
    ab = np.zeros((u + 1, n))
    for o in range(min(u, n - 1) + 1):
        ab[o, : n - o] = np.diagonal(H, -o)
    return ab


def _fix_rows(ab: np.ndarray, fixed: np.ndarray) -> np.ndarray:
    """ab with the rows and columns of ``fixed`` variables replaced by the identity's."""
    ab = ab.copy()
    idx = np.flatnonzero(fixed)
    ab[:, idx] = 0.0
    for o in range(1, ab.shape[0]):
        j = idx - o
        ab[o, j[j >= 0]] = 0.0
    ab[0, idx] = 1.0
    return ab


def solve_banded_qp(H: np.ndarray, u: int, g: np.ndarray, A: np.ndarray, b: np.ndarray, lo: np.ndarray,
                    hi: np.ndarray, *, tol: float = 1e-12, max_loops: int = 30, max_active: int | None = None,
                    at_lo: np.ndarray | None = None, at_hi: np.ndarray | None = None) -> QPSolution:
    """The QP without general inequalities (see the module docstring).

    Args:
        H: (n, n) SPD, nonzero only within bandwidth u of the diagonal.
        g: (n,); A: (m, n), b: (m,); lo, hi: (n,) bounds on dx (-inf / inf: none), lo <= 0 <= hi.
        tol: feasibility / multiplier-sign tolerance of the active-set loop.
        max_active: give up (ok False) when more bounds than this are active (default n // 4).
        at_lo, at_hi: a starting active set (warm start from the previous SQP iteration).
    """
    n, m = g.size, A.shape[0]
    ab = band_lower(H, u)
    at_lo = np.zeros(n, dtype=bool) if at_lo is None else at_lo & np.isfinite(lo)
    at_hi = np.zeros(n, dtype=bool) if at_hi is None else at_hi & np.isfinite(hi) & ~at_lo
    max_active = n // 4 if max_active is None else max_active
    empty = np.zeros(0)
    for loop in range(1, max_loops + 1):
        W = at_lo | at_hi
        if W.sum() > max_active:
            return QPSolution(np.zeros(n), np.zeros(m), empty, at_lo, at_hi, loop, "banded", False,
                              f"{int(W.sum())} active bounds > {max_active}")
        vW = np.where(at_lo, lo, np.where(at_hi, hi, 0.0))
        rhs = -g - (H[:, W] @ vW[W] if W.any() else 0.0)
        rhs[W] = vW[W]
        Am = A.copy()
        Am[:, W] = 0.0
        bm = b - A[:, W] @ vW[W]
        try:
            cb = cholesky_banded(_fix_rows(ab, W) if W.any() else ab, lower=True)
        except LinAlgError as err:
            return QPSolution(np.zeros(n), np.zeros(m), empty, at_lo, at_hi, loop, "banded", False,
                              f"banded Cholesky failed: {err}")
        Z = cho_solve_banded((cb, True), np.column_stack([rhs, Am.T]))
        x0, HiAt = Z[:, 0], Z[:, 1:]
        lam = np.zeros(m)
        if m:
            S = Am @ HiAt  # Schur complement A H^-1 A^T (m, m)
            try:
                lam = np.linalg.solve(S, Am @ x0 - bm)
            except np.linalg.LinAlgError:
                return QPSolution(np.zeros(n), np.zeros(m), empty, at_lo, at_hi, loop, "banded", False,
                                  "singular goal rows (their variables are all on bounds)")
        dx = x0 - HiAt @ lam
        dx[W] = vW[W]
        out_lo, out_hi = ~W & (dx < lo - tol), ~W & (dx > hi + tol)
        if out_lo.any() or out_hi.any():
            at_lo, at_hi = at_lo | out_lo, at_hi | out_hi
            continue
        mu = H @ dx + g + A.T @ lam  # bound multipliers: >= 0 on a lower bound, <= 0 on an upper one
        scale = max(1.0, float(np.abs(g).max(initial=0.0)))
        release = (at_lo & (mu < -tol * scale)) | (at_hi & (mu > tol * scale))
        if release.any():
            at_lo, at_hi = at_lo & ~release, at_hi & ~release
            continue
        return QPSolution(np.clip(dx, lo, hi), lam, empty, at_lo, at_hi, loop, "banded")
    return QPSolution(np.zeros(n), np.zeros(m), empty, at_lo, at_hi, max_loops, "banded", False,
                      f"active-set loop did not settle in {max_loops} passes")


def solve_osqp(H: np.ndarray, g: np.ndarray, A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray,
               C: np.ndarray | None = None, e: np.ndarray | None = None, eps: float = 1e-10,
               max_iter: int = 100000) -> QPSolution:
    """The general QP by OSQP (qpsolvers), tolerances ``eps`` (absolute and relative), solution polished."""
    import scipy.sparse as sp
    from qpsolvers import Problem, solve_problem

    n = g.size
    big = 1e20  # OSQP takes infinite bounds as +-1e30; keep finite ones, open the rest
    lb, ub = np.where(np.isfinite(lo), lo, -big), np.where(np.isfinite(hi), hi, big)
    G = h = None
    if C is not None and C.shape[0]:
        G, h = sp.csc_matrix(-C), -np.asarray(e)  # C dx >= e  <=>  -C dx <= -e
    prob = Problem(sp.csc_matrix(np.triu(H) + np.triu(H, 1).T), g, G, h,
                   sp.csc_matrix(A) if A.shape[0] else None, b if A.shape[0] else None, lb, ub)
    sol = solve_problem(prob, solver="osqp", eps_abs=eps, eps_rel=eps, max_iter=max_iter, polishing=True,
                        raise_error=False,
                        verbose=False)
    ok = bool(sol.found) and sol.x is not None and np.all(np.isfinite(sol.x))
    if not ok:
        return QPSolution(np.zeros(n), np.zeros(A.shape[0]), np.zeros(0 if C is None else C.shape[0]),
                          np.zeros(n, bool), np.zeros(n, bool), 0, "osqp", False, "OSQP found no solution")
    dx = np.clip(sol.x, lo, hi)
    lam = np.asarray(sol.y) if A.shape[0] else np.zeros(0)
    nu = np.asarray(sol.z) if G is not None else np.zeros(0)
    zb = np.zeros(n) if sol.z_box is None else np.asarray(sol.z_box)
    return QPSolution(dx, lam, nu, (zb < 0) & np.isfinite(lo), (zb > 0) & np.isfinite(hi),
                      int(sol.extras.get("info").iter) if sol.extras.get("info") is not None else 0, "osqp")
