"""Eq. (5) by scipy's SLSQP (the paper's solver), with analytic gradients and constraint Jacobians.

Decision variables: the scaled increments z_k = (s_{t+k+1} - s_{t+k}) / u of the free coordinates (so that
SLSQP's first quasi-Newton matrix, the identity, fits the smooth trajectories it looks for); joint limits
become linear inequalities in them (:meth:`SLSQPEvaluator.scipy_constraints`), added for the coordinates that
come near a bound. SLSQP's fun and jac share one GP call per point (:class:`SLSQPEvaluator` caches it: the
cache lives with the solve, not with the problem).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.optimize import minimize

from humanpred.trajopt.optimality import kkt_residual, make_result, scaled_gradient, scaled_jacobian
from humanpred.trajopt.options import SLSQP
from humanpred.trajopt.problem import TrajOptProblem
from humanpred.trajopt.result import PhaseClock, TrajOptResult
from humanpred.trajopt.terms.base import ConstraintTerm

__all__ = ["SLSQPEvaluator", "solve_slsqp"]


class SLSQPEvaluator:
    """SLSQP's view of a problem: increments z (D * nf,), cost, gradient and constraints, cached per z."""

    def __init__(self, problem: TrajOptProblem, clock: PhaseClock | None = None):
        self.problem = problem
        self.clock = clock or PhaseClock()
        self._cache: tuple[bytes, tuple[float, np.ndarray]] | None = None

    @property
    def n_var(self) -> int:
        return self.problem.horizon * self.problem.n_free

    def states(self, z: np.ndarray) -> np.ndarray:
        """z -> states X (D, d): X[k, free] = s_t + u * sum_{m <= k} z[m]."""
        pb = self.problem
        Z = np.asarray(z, dtype=np.float64).reshape(pb.horizon, -1)
        return pb.from_scaled(np.cumsum(Z, axis=0))

    def variables(self, X: np.ndarray) -> np.ndarray:
        """States X (D, d) -> z (the fixed coordinates are dropped)."""
        Y = self.problem.to_scaled(X)
        return np.diff(np.vstack([np.zeros((1, Y.shape[1])), Y]), axis=0).ravel()

    def to_z(self, G: np.ndarray) -> np.ndarray:
        """A gradient w.r.t. X (..., D, d) -> w.r.t. z (..., n_var) (adjoint of :meth:`states`)."""
        pb = self.problem
        G = G[..., pb.free] * pb.scale[pb.free]
        G = np.flip(np.cumsum(np.flip(G, axis=-2), axis=-2), axis=-2)
        return G.reshape(G.shape[:-2] + (-1,))

    def grad(self, z: np.ndarray) -> np.ndarray:
        """dV/dz, analytic; cost and gradient are cached per z (:meth:`fun` at the same z reuses them)."""
        key = np.asarray(z, dtype=np.float64).tobytes()
        if self._cache is None or self._cache[0] != key:
            val, G = self.problem.cost_and_grad(self.states(z), self.clock)
            self._cache = (key, (val, self.to_z(G)))
        return self._cache[1][1].copy()  # SLSQP may write into the arrays it is given

    def fun(self, z: np.ndarray) -> float:
        """V(z): the cached value where the gradient was computed at z, else one cost-only GP call."""
        key = np.asarray(z, dtype=np.float64).tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1][0]
        X = self.states(z)
        if not np.all(np.isfinite(X)):
            return float("inf")
        return self.problem.cost(X, self.clock)

    def constraint(self, terms: Sequence[ConstraintTerm], z: np.ndarray, jac: bool) -> np.ndarray:
        X = self.states(z)
        if jac:
            return self.to_z(self.problem.jacobians(X, terms, self.clock))
        return self.problem.residuals(X, terms, self.clock)

    def scipy_constraints(self, analytic: bool = True, limit_joints: Sequence[int] = ()) -> list[dict[str, Any]]:
        """SLSQP constraint dicts: the equality and inequality terms, and the bounds of the coordinates
        ``limit_joints`` as linear inequalities (in increment variables a box on the states is not a box)."""
        pb = self.problem
        out = []
        for kind, terms in (("eq", pb.equalities()), ("ineq", pb.inequalities())):
            if terms:
                c: dict[str, Any] = {"type": kind, "fun": lambda z, t=terms: self.constraint(t, z, False)}
                if analytic:
                    c["jac"] = lambda z, t=terms: self.constraint(t, z, True)
                out.append(c)
        joints = [j for j in limit_joints if pb.free[j]]
        if pb.bounded and joints:
            D, d = pb.horizon, pb.dim
            sel = np.zeros((len(joints), D, D, d))  # row (j, k): d X[k, j] / d X
            for r, j in enumerate(joints):
                sel[r, np.arange(D), np.arange(D), j] = 1.0
            A = self.to_z(sel).reshape(len(joints) * D, -1)
            lo, hi = pb.lower[joints], pb.upper[joints]
            A2 = np.vstack([A, -A])

            def lim(z: np.ndarray) -> np.ndarray:
                Xj = self.states(z)[:, joints].T  # (len(joints), D)
                return np.concatenate([(Xj - lo[:, None]).ravel(), (hi[:, None] - Xj).ravel()])

            c = {"type": "ineq", "fun": lim}
            if analytic:
                c["jac"] = lambda z: A2.copy()
            out.append(c)
        return out


def final_kkt(problem: TrajOptProblem, X: np.ndarray, clock: PhaseClock) -> float:
    """The KKT residual at X (one gradient and constraint Jacobian evaluation)."""
    _, G = problem.cost_and_grad(X, clock)
    A = scaled_jacobian(problem, problem.jacobians(X, problem.equalities(), clock))
    ineq = problem.inequalities()
    C = scaled_jacobian(problem, problem.jacobians(X, ineq, clock))
    return kkt_residual(problem, X, scaled_gradient(problem, G), A, C, problem.residuals(X, ineq, clock))[0]


def solve_slsqp(problem: TrajOptProblem, X0: np.ndarray, options: SLSQP, *, kkt_tol: float, clock: PhaseClock,
                t_start: float, initial_cost: float) -> TrajOptResult:
    """SLSQP from feasible-in-bounds states X0 (D, d) with ``options``; see :func:`humanpred.trajopt.solve.solve`.
    ``kkt_tol`` is the reported KKT tolerance (SLSQP stops by ``options.tol``)."""
    max_iter, constraint_tol, analytic = options.max_iter, options.constraint_tol, options.analytic
    ev = SLSQPEvaluator(problem, clock)
    # joint limits: linear inequalities for the coordinates that come near a bound; a coordinate that
    # ends up beyond its bound joins them and SLSQP runs again from where it stopped
    limit_joints = problem.near_limits(X0, options.limit_margin)
    z = ev.variables(X0)
    n_iter, res = 0, None
    for _ in range(3):
        fun, jac = (ev.fun, ev.grad) if analytic else (ev.fun, None)
        res = minimize(
            fun, z, jac=jac, method="SLSQP", constraints=ev.scipy_constraints(analytic, limit_joints),
            options={"maxiter": max(int(max_iter) - n_iter, 1), "ftol": options.tol},
        )
        n_iter += int(res.nit)
        if not np.all(np.isfinite(res.x)):
            break
        z = res.x
        beyond = [j for j in problem.near_limits(ev.states(z), -constraint_tol) if j not in limit_joints]
        if not beyond or n_iter >= max_iter:
            break
        limit_joints = sorted(set(limit_joints) | set(beyond))
    assert res is not None
    X = ev.states(z)
    ok = bool(res.success) and bool(np.all(np.isfinite(res.x)))
    msg = "converged" if ok else f"SLSQP did not converge: {res.message}"
    s = clock.seconds
    s["qp"] = time.perf_counter() - t_start - s["gp"] - s["kinematics"]  # SLSQP's own work
    kkt = final_kkt(problem, X, PhaseClock()) if np.all(np.isfinite(X)) else float("inf")
    return make_result(problem, X, X0, initial_cost, ok, msg, n_iter, clock, t_start, constraint_tol, "slsqp",
                       kkt, kkt_tol, str(res.message), stopped_by="slsqp")
