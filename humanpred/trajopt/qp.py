"""The SQP's quadratic subproblem, solved by exploiting its band.

    min_dx  0.5 dx^T H dx + g^T dx   s.t.  A dx = b,  C dx >= e,  lo <= dx <= hi

H (n, n) is symmetric positive definite and banded (the Gauss-Newton Hessian of eq. (5) in the states:
window k couples the T + 1 states it touches, bandwidth (T + 1) d); A (m, n) holds the few goal rows.

:func:`solve_banded_qp` (no C): a banded Cholesky of H (scipy.linalg.cholesky_banded, O(n u^2) for
bandwidth u), the goal rows by the Schur complement A H^-1 A^T (m x m), and the bounds by the primal
active-set method: variables in the working set are fixed on their bound (as more rows of the Schur
complement, so that one factorisation of H serves every working set; with many, their rows and columns of H
replaced by the identity's, which keeps the band); a step that would leave the box stops at the first bound
(which joins the set); at the subproblem's minimiser the bound whose multiplier has the most wrong sign
leaves it. The start is a point of the box that meets the goal rows, found on the few variables the goal
touches (scipy's bounded least squares); none means the linearised goal is out of reach.
:func:`solve_osqp`: the general QP by OSQP through qpsolvers (the fallback when many bounds are active or
the loop does not settle, with inequality rows C, and the cross-check in the tests).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgError, cho_solve_banded

from humanpred.trajopt.band import SymBand

__all__ = ["QPSolution", "LowRank", "solve_banded_qp", "solve_osqp"]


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


@dataclass(frozen=True)
class LowRank:
    """A symmetric low-rank term U diag(c) U^T: U (n, r), c (r,) nonzero (the SQP's quasi-Newton pairs)."""

    U: np.ndarray
    c: np.ndarray

    def matvec(self, x: np.ndarray) -> np.ndarray:
        return self.U @ (self.c * (self.U.T @ x))

    def dense(self) -> np.ndarray:
        return (self.U * self.c) @ self.U.T


#: the most fixed variables an equality subproblem takes as rows of its Schur complement (one factorisation of H
#: for every working set); beyond, their rows and columns of H are replaced by the identity's and H is factorised
#: again (:func:`_eqp_fixed`)
RANGE_SPACE_MAX = 32


def _solve_with_low_rank(cb: np.ndarray, cols: list[np.ndarray], low_rank: LowRank | None) -> np.ndarray | str:
    """M^-1 [cols] for M = B + U diag(c) U^T (``low_rank``; None: M = B), B given by its lower banded Cholesky
    factor ``cb``: one banded solve for the columns and U, then the Woodbury identity; or why it failed."""
    if low_rank is None:
        return cho_solve_banded((cb, True), np.column_stack(cols))
    U, c, r = low_rank.U, low_rank.c, low_rank.U.shape[1]
    Z = cho_solve_banded((cb, True), np.column_stack([*cols, U]))
    BiU, Z = Z[:, -r:], Z[:, :-r]  # (B + U C U^T)^-1 z = B^-1 z - B^-1 U (C^-1 + U^T B^-1 U)^-1 U^T B^-1 z
    try:
        return Z - BiU @ np.linalg.solve(np.diag(1.0 / c) + U.T @ BiU, U.T @ Z)
    except np.linalg.LinAlgError:
        return "singular low-rank correction"


def _eqp(H: SymBand, g: np.ndarray, A: np.ndarray, b: np.ndarray, W: np.ndarray,
         vW: np.ndarray, low_rank: LowRank | None = None) -> tuple[np.ndarray, np.ndarray] | str:
    """min 0.5 x^T M x + g^T x s.t. A x = b, x[W] = vW[W], M = H + U C U^T (``low_rank``, else H), returning
    (x, lam) or why it failed. Up to :data:`RANGE_SPACE_MAX` fixed variables, their rows e_i^T x = vW_i join A
    in the Schur complement, so that every working set of the active-set loop uses the one banded Cholesky of
    H (kept by the SymBand): the solve then costs a triangular solve with 1 + m + |W| (+ rank) columns, not a
    factorisation. Otherwise, or if that complement is singular, :func:`_eqp_fixed`."""
    idx = np.flatnonzero(W)
    if idx.size > RANGE_SPACE_MAX:
        return _eqp_fixed(H, g, A, b, W, vW, low_rank)
    m, n, k = A.shape[0], g.size, idx.size
    try:
        cb = H.cholesky()
    except LinAlgError:
        return _eqp_fixed(H, g, A, b, W, vW, low_rank)
    E = np.zeros((n, k))
    E[idx, np.arange(k)] = 1.0
    Z = _solve_with_low_rank(cb, [-g[:, None], A.T, E], low_rank)
    if isinstance(Z, str):
        return Z
    x0, MiC = Z[:, 0], Z[:, 1:]  # -M^-1 g, M^-1 [A; E]^T
    if m + k:
        S = np.vstack([A @ MiC, MiC[idx]])  # the Schur complement [A; E] M^-1 [A; E]^T
        try:
            nu = np.linalg.solve(S, np.concatenate([A @ x0 - b, x0[idx] - vW[idx]]))
        except np.linalg.LinAlgError:
            return _eqp_fixed(H, g, A, b, W, vW, low_rank)
        if not np.all(np.isfinite(nu)):
            return _eqp_fixed(H, g, A, b, W, vW, low_rank)
        x = x0 - MiC @ nu
    else:
        x, nu = x0, np.zeros(0)
    x[idx] = vW[idx]
    return x, nu[:m]


def _eqp_fixed(H: SymBand, g: np.ndarray, A: np.ndarray, b: np.ndarray, W: np.ndarray,
               vW: np.ndarray, low_rank: LowRank | None = None) -> tuple[np.ndarray, np.ndarray] | str:
    """:func:`_eqp` with the fixed variables' rows and columns of H replaced by the identity's
    (:meth:`SymBand.fixed`: a banded Cholesky for each working set), the low-rank part by the Woodbury identity,
    the rows of A by Schur complement."""
    m = A.shape[0]
    rhs = -g - (H.matvec(np.where(W, vW, 0.0)) if W.any() else 0.0)
    if low_rank is not None and W.any():
        rhs -= low_rank.U @ (low_rank.c * (low_rank.U[W].T @ vW[W]))
    rhs[W] = vW[W]
    Am = A.copy()
    Am[:, W] = 0.0
    bm = b - A[:, W] @ vW[W]
    try:
        cb = H.cholesky(W)
    except LinAlgError as err:
        return f"banded Cholesky failed: {err}"
    fixed_low_rank = None
    if low_rank is not None:
        Uw = low_rank.U.copy()
        Uw[W] = 0.0  # fixed rows and columns of M are the identity's, as in SymBand.fixed
        fixed_low_rank = LowRank(Uw, low_rank.c)
    Z = _solve_with_low_rank(cb, [rhs[:, None], Am.T], fixed_low_rank)
    if isinstance(Z, str):
        return Z
    x0, HiAt = Z[:, 0], Z[:, 1:]
    lam = np.zeros(m)
    if m:
        try:
            lam = np.linalg.solve(Am @ HiAt, Am @ x0 - bm)  # Schur complement A M^-1 A^T (m, m)
        except np.linalg.LinAlgError:
            return "singular goal rows (their variables are all on bounds)"
    x = x0 - HiAt @ lam
    x[W] = vW[W]
    return x, lam


def _feasible_start(A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray, tol: float) -> np.ndarray | None:
    """A point in the box with A x = b, moving only the columns A touches (the last state for a goal), or
    None when there is none (the linearised goal is out of reach within the bounds): the damped least-squares
    point when it is inside the box, else scipy's bounded least squares."""
    from scipy.optimize import lsq_linear

    x = np.zeros(lo.size)
    if not A.shape[0]:
        return x
    cols = np.flatnonzero(np.any(A != 0.0, axis=0))
    k = cols.size
    Ac = A[:, cols]
    feas_tol = tol * (1.0 + np.abs(b).max(initial=0.0))  # on the rows' residual |A x - b|
    try:  # the damped least-squares point below without bounds: taken when it lies inside them
        xc = Ac.T @ np.linalg.solve(Ac @ Ac.T + 1e-12 * np.eye(A.shape[0]), b)
    except np.linalg.LinAlgError:
        xc = None
    if xc is not None and np.all(np.isfinite(xc)) and np.all(xc > lo[cols]) and np.all(xc < hi[cols]) and \
            np.abs(Ac @ xc - b).max(initial=0.0) <= feas_tol:
        x[cols] = xc
        return x
    M = np.vstack([Ac, 1e-6 * np.eye(k)])  # the small second block picks a short step
    r = lsq_linear(M, np.concatenate([b, np.zeros(k)]), bounds=(lo[cols], hi[cols]), method="bvls", tol=1e-14)
    x[cols] = np.clip(r.x, lo[cols], hi[cols])
    if np.abs(A @ x - b).max(initial=0.0) > feas_tol:
        # the damping leaves a residual of order 1e-12 |x|: polish on the columns off their bounds
        free = cols[(x[cols] > lo[cols]) & (x[cols] < hi[cols])]
        if free.size:
            x[free] += np.linalg.lstsq(A[:, free], b - A @ x, rcond=None)[0]
        if np.abs(A @ x - b).max(initial=0.0) > 1e3 * feas_tol or \
                np.any(x < lo - tol) or np.any(x > hi + tol):
            return None
    return x


def solve_banded_qp(H: np.ndarray | SymBand, u: int, g: np.ndarray, A: np.ndarray, b: np.ndarray, lo: np.ndarray,
                    hi: np.ndarray, *, tol: float = 1e-10, max_loops: int = 60,
                    at_lo: np.ndarray | None = None, at_hi: np.ndarray | None = None,
                    low_rank: LowRank | None = None) -> QPSolution:
    """The QP without general inequalities, by the primal active-set method (Nocedal & Wright, Alg. 16.3)
    on the bounds, every equality-constrained subproblem by :func:`_eqp` (banded Cholesky + Schur).

    Args:
        H: (n, n) SPD, nonzero only within bandwidth u of the diagonal, dense or a SymBand (then u is H.u).
        g: (n,); A: (m, n), b: (m,); lo, hi: (n,) bounds on dx (-inf / inf: none), lo <= 0 <= hi.
        tol: feasibility and multiplier-sign tolerance (relative to ``max(1, |g|_inf)`` for multipliers).
        max_loops: at most this many subproblems (each a banded factorisation), then ok False.
        at_lo, at_hi: bounds active in the previous SQP iteration (warm start: those still on their bound
            start in the working set).
        low_rank: a term U C U^T added to H (the SQP's quasi-Newton correction; H + U C U^T must be positive
            definite): every subproblem by the Woodbury identity around the banded factorisation of H.
    """
    n, m = g.size, A.shape[0]
    empty = np.zeros(0)
    if not isinstance(H, SymBand):
        H = SymBand.from_dense(H, u)
    p = _feasible_start(A, b, lo, hi, tol)
    if p is None:
        return QPSolution(np.zeros(n), np.zeros(m), empty, np.zeros(n, bool), np.zeros(n, bool), 0, "banded",
                          False, "the linearised goal is out of reach within the bounds")
    on_lo, on_hi = np.isfinite(lo) & (p <= lo + tol), np.isfinite(hi) & (p >= hi - tol)
    if at_lo is None or at_hi is None:  # start: bounds the gradient pushes against
        at_lo, at_hi = on_lo & (g > 0), on_hi & (g < 0) & ~on_lo
    else:
        at_lo, at_hi = at_lo & on_lo, at_hi & on_hi & ~on_lo
    p = np.where(at_lo, lo, np.where(at_hi, hi, p))
    mscale = max(1.0, float(np.abs(g).max(initial=0.0)))
    same = False  # the working set is unchanged since the last subproblem, whose minimiser p now is
    for loop in range(1, max_loops + 1):
        W = at_lo | at_hi
        if not same:
            sol = _eqp(H, g, A, b, W, p, low_rank)
            if isinstance(sol, str):
                return QPSolution(np.zeros(n), np.zeros(m), empty, at_lo, at_hi, loop, "banded", False, sol)
            x, lam = sol
        same = False
        s = x - p
        if np.abs(s).max(initial=0.0) <= 1e-13 * (1.0 + np.abs(p).max(initial=0.0)):
            # bound multipliers: >= 0 on a lower bound, <= 0 on an upper one
            mu = H.matvec(x) + g + A.T @ lam + (low_rank.matvec(x) if low_rank is not None else 0.0)
            wrong = np.where(at_lo, -mu, 0.0) + np.where(at_hi, mu, 0.0)
            if wrong.max(initial=0.0) <= tol * mscale:
                return QPSolution(np.clip(x, lo, hi), lam, empty, at_lo, at_hi, loop, "banded")
            i = int(np.argmax(wrong))  # release the bound that holds its variable back most
            at_lo[i] = at_hi[i] = False
            continue
        # ratio test: the longest step along s that keeps the variables outside W in their box
        with np.errstate(divide="ignore", invalid="ignore"):
            a = np.where(~W & (s < 0), (lo - p) / s, np.where(~W & (s > 0), (hi - p) / s, np.inf))
        i = int(np.argmin(a))
        if a[i] >= 1.0:
            p, same = x, True  # the full step: the next loop only checks the multipliers
            continue
        p = p + max(a[i], 0.0) * s
        if s[i] < 0:
            at_lo[i], p[i] = True, lo[i]
        else:
            at_hi[i], p[i] = True, hi[i]
    return QPSolution(np.zeros(n), np.zeros(m), empty, at_lo, at_hi, max_loops, "banded", False,
                      f"active-set method did not finish in {max_loops} subproblems")


def solve_osqp(H: np.ndarray, g: np.ndarray, A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray,
               C: np.ndarray | None = None, e: np.ndarray | None = None, eps: float = 1e-8,
               max_iter: int = 10000, time_limit: float = 1.0) -> QPSolution:
    """The general QP by OSQP (qpsolvers), tolerances ``eps`` (absolute and relative), solution polished,
    at most ``max_iter`` ADMM iterations and ``time_limit`` seconds."""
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
    with warnings.catch_warnings():  # "OSQP exited with status ...": the failure is in the returned solution
        warnings.simplefilter("ignore", UserWarning)
        sol = solve_problem(prob, solver="osqp", eps_abs=eps, eps_rel=eps, max_iter=max_iter, polishing=True,
                            time_limit=time_limit, raise_error=False, verbose=False)
    ok = bool(sol.found) and sol.x is not None and np.all(np.isfinite(sol.x))
    if not ok:
        status = getattr(sol.extras.get("info"), "status", "unknown")
        return QPSolution(np.zeros(n), np.zeros(A.shape[0]), np.zeros(0 if C is None else C.shape[0]),
                          np.zeros(n, bool), np.zeros(n, bool), 0, "osqp", False,
                          f"OSQP found no solution (status: {status})")
    dx = np.clip(sol.x, lo, hi)
    lam = np.asarray(sol.y) if A.shape[0] else np.zeros(0)
    nu = np.asarray(sol.z) if G is not None else np.zeros(0)
    zb = np.zeros(n) if sol.z_box is None else np.asarray(sol.z_box)
    return QPSolution(dx, lam, nu, (zb < 0) & np.isfinite(lo), (zb > 0) & np.isfinite(hi),
                      int(sol.extras.get("info").iter) if sol.extras.get("info") is not None else 0, "osqp")
