"""What both solvers share: the KKT stationarity measure in the scaled states, and the result they return."""

from __future__ import annotations

import time

import numpy as np

from humanpred.trajopt.problem import TrajOptProblem
from humanpred.trajopt.result import PhaseClock, TrajOptResult

__all__ = ["scaled_gradient", "scaled_jacobian", "kkt_residual", "make_result", "BOUND_TOL"]

#: a state within this (state units) of a bound counts as on it
BOUND_TOL = 1e-9


def scaled_gradient(problem: TrajOptProblem, G: np.ndarray) -> np.ndarray:
    """dV/dX (D, d) -> dV/dY (D * nf,) for the scaled free states Y."""
    return (G[:, problem.free] * problem.scale[problem.free]).ravel()


def scaled_jacobian(problem: TrajOptProblem, J: np.ndarray) -> np.ndarray:
    """(m, D, d) -> (m, D * nf)."""
    return (J[:, :, problem.free] * problem.scale[problem.free]).reshape(J.shape[0], problem.horizon * problem.n_free)


def kkt_residual(problem: TrajOptProblem, X: np.ndarray, g: np.ndarray, A: np.ndarray, C: np.ndarray,
                 c_ineq: np.ndarray, active_tol: float = 1e-8) -> tuple[float, np.ndarray]:
    """||grad_Y L||_inf at X with least-squares multipliers (eq. 5's KKT stationarity, scaled states).

    Args:
        g: (n,) dV/dY; A: (m, n) equality Jacobian; C: (p, n) inequality Jacobian with residuals c_ineq (p,)
            (c >= 0; rows within ``active_tol`` of zero take part with multipliers >= 0).
    Bounds: a coordinate on its lower (upper) bound may have a positive (negative) Lagrangian gradient.

    Returns:
        (residual, equality multipliers (m,)).
    """
    f = problem.free
    Xf = X[:, f].ravel()
    lo = np.broadcast_to(problem.lower[f], (problem.horizon, f.sum())).ravel()
    hi = np.broadcast_to(problem.upper[f], (problem.horizon, f.sum())).ravel()
    at_lo, at_hi = Xf - lo <= BOUND_TOL, hi - Xf <= BOUND_TOL
    act = np.flatnonzero(c_ineq <= active_tol)
    M = np.vstack([A, -C[act]])  # grad L = g + A^T lam - C_act^T nu
    free_rows = ~(at_lo | at_hi)
    lam = np.zeros(M.shape[0])
    for _ in range(3):
        if M.shape[0]:
            lam = np.linalg.lstsq(M[:, free_rows].T, -g[free_rows], rcond=None)[0]
        nu = lam[A.shape[0]:]
        if np.all(nu >= 0):
            break
        keep = np.ones(M.shape[0], dtype=bool)
        keep[A.shape[0] + np.flatnonzero(nu < 0)] = False
        M, lam = M[keep], lam[keep]
    r = g + M.T @ lam
    res = np.where(at_lo, np.maximum(-r, 0.0), np.where(at_hi, np.maximum(r, 0.0), np.abs(r)))
    return float(res.max(initial=0.0)), lam[: A.shape[0]]


def make_result(problem: TrajOptProblem, X: np.ndarray, X0: np.ndarray, initial_cost: float, ok: bool, msg: str,
                n_iter: int, clock: PhaseClock, t_start: float, constraint_tol: float, solver: str,
                kkt: float, kkt_tol: float, scipy_msg: str = "", n_fallback: int = 0,
                stopped_by: str = "") -> TrajOptResult:
    """The TrajOptResult of a solve; success turns False (and ``stopped_by``, the test that stopped it, "") when
    the constraints are violated."""
    eq, ineq = problem.violation(X)
    viol = {"equality": eq, "inequality": ineq, "max": max(eq, ineq)}
    if ok and viol["max"] > constraint_tol:
        ok, msg = False, f"constraint violated by {viol['max']:.3g} > tolerance {constraint_tol:g}"
    terms = problem.cost_terms(X)
    total = time.perf_counter() - t_start
    s = clock.seconds
    times = {"gp": s["gp"], "kinematics": s["kinematics"], "qp": s["qp"], "total": total}
    return TrajOptResult(
        states=X, success=ok, message=msg, n_iter=n_iter, n_fev=clock.n_fev, n_jev=clock.n_jev,
        cost=float(sum(terms.values())), initial_cost=initial_cost, cost_terms=terms, initial_states=X0,
        constraint_violation=viol, time_s=total, gp_time_s=s["gp"], constraint_time_s=s["kinematics"],
        solver_time_s=total - s["gp"] - s["kinematics"], scipy_message=scipy_msg, solver=solver,
        kkt_residual=kkt, kkt_tolerance=kkt_tol, kinematics_time_s=s["kinematics"], qp_time_s=s["qp"],
        n_qp_fallback=n_fallback, times=times, stopped_by=stopped_by if ok else "",
    )
