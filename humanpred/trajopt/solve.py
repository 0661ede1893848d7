"""``solve(problem, solver="sqp"|"slsqp")``: minimise eq. (5) subject to the problem's constraints.

Build the problem as data, then solve it::

    problem = TrajOptProblem(dynamics, past, horizon=30, gamma=0.1, goal=WristGoal(target))
    result = solve(problem)          # TrajOptResult: states (D, d), success, message, costs, violation, times

Each call owns its caches and clocks; the problem is never modified, so one problem may be solved by both
solvers (or from several starts) and the results compared.
"""

from __future__ import annotations

import time

import numpy as np
from threadpoolctl import threadpool_limits

from humanpred.errors import InputError, UnknownNameError
from humanpred.kinematics.tracking import track_positions
from humanpred.trajopt.optimality import make_result, scaled_gradient
from humanpred.trajopt.problem import TrajOptProblem
from humanpred.trajopt.result import PhaseClock, TrajOptResult
from humanpred.trajopt.slsqp import solve_slsqp
from humanpred.trajopt.sqp import short_horizon_defaults, solve_sqp
from humanpred.trajopt.terms.goals import StateGoal

__all__ = ["solve", "blend_to_goal", "SOLVERS"]

SOLVERS = ("sqp", "slsqp")


def solve(
    problem: TrajOptProblem,
    solver: str = "sqp",
    x0: np.ndarray | None = None,
    max_iter: int | None = None,
    tol: float = 1e-6,
    constraint_tol: float = 1e-6,
    analytic: bool = True,
    limit_margin: float = 0.1,
    kkt_rtol: float = 1e-6,
    qp: str = "auto",
    memory: int = 2,
    reuse_step: float | None = None,
    variance_curvature: float | None = None,
) -> TrajOptResult:
    """Minimise eq. (5) subject to the problem's constraints.

    Args:
        problem: the :class:`TrajOptProblem`.
        solver: ``"sqp"`` (default: the structured SQP of :mod:`humanpred.trajopt.sqp`) or ``"slsqp"``
            (scipy's SLSQP, the paper's).
        x0: initial states (D, d); default the gp_multistep rollout (:meth:`TrajOptProblem.initial_states`).
        max_iter: iterations (default 100 for SQP, 200 for SLSQP).
        tol: SLSQP's ``ftol`` (cost is dimensionless with the default metric).
        constraint_tol: largest accepted constraint violation (metres, state units) for success.
        analytic: SLSQP only: analytic gradients and constraint Jacobians; False lets SLSQP use finite
            differences (for the speed benchmark).
        limit_margin: SLSQP only: coordinates of the initialisation closer than this (state units: rad, m)
            to a bound get their limits as constraints from the start; others join if the solution passes one.
        kkt_rtol: SQP's stopping test ||grad L||_inf <= kkt_rtol * max(1, ||grad V(X0)||_inf) (scaled
            states); reported (``kkt_residual``, ``kkt_tolerance``) for SLSQP too.
        qp: SQP only: "auto", "banded" or "osqp" (see :func:`humanpred.trajopt.sqp.solve_sqp`).
        memory: SQP only: secant pairs that correct the Gauss-Newton model (0: plain Gauss-Newton; see
            :func:`humanpred.trajopt.sqp.secant_correction`).
        reuse_step: SQP only: keep the Gauss-Newton model across full steps no longer than this near the
            goal (scaled units; 0: a new model at every iterate; see :data:`humanpred.trajopt.sqp.REUSE_STEP`).
        variance_curvature: SQP only: weight of the variance term's curvature model in the Hessian (0: plain
            Gauss-Newton; see :data:`humanpred.trajopt.sqp.VARIANCE_CURVATURE`).
            For both, None: :func:`humanpred.trajopt.sqp.short_horizon_defaults` of the horizon (0.1 and 0.1 up to
            30 steps, else 0 and 0: measured to help at D = 30, not at D = 120).

    BLAS runs single-threaded inside the solve: SLSQP makes thousands of small matrix calls, and a second
    BLAS thread spinning on each made ``humanpred demo`` 6x slower here (247 s vs 40 s on 2 cores).
    """
    if solver not in SOLVERS:
        raise UnknownNameError("solver", solver, SOLVERS)
    with threadpool_limits(limits=1, user_api="blas"):
        t_start = time.perf_counter()
        clock = PhaseClock()
        X0 = problem.initial_states() if x0 is None else np.asarray(x0, dtype=np.float64).copy()
        if X0.shape != (problem.horizon, problem.dim) or not np.all(np.isfinite(X0)):
            raise InputError(f"x0 must be finite ({problem.horizon}, {problem.dim}), got {X0.shape}")
        X0[:, ~problem.free] = problem.ref[~problem.free]
        X0 = np.clip(X0, problem.lower, problem.upper)
        initial_cost = problem.cost(X0, clock)
        reason = problem.unreachable()
        if reason is not None:
            _, G = problem.cost_and_grad(X0)
            kkt_tol = kkt_rtol * max(1.0, float(np.abs(scaled_gradient(problem, G)).max(initial=0.0)))
            return make_result(problem, X0, X0, initial_cost, False, reason, 0, clock, t_start, constraint_tol,
                               solver, float("nan"), kkt_tol)
        if solver == "sqp":
            reuse, vc = short_horizon_defaults(problem.horizon)
            return solve_sqp(problem, X0, max_iter=100 if max_iter is None else int(max_iter),
                             constraint_tol=constraint_tol, kkt_rtol=kkt_rtol, clock=clock, t_start=t_start,
                             initial_cost=initial_cost, qp=qp, memory=int(memory),
                             reuse_step=reuse if reuse_step is None else float(reuse_step),
                             variance_curvature=vc if variance_curvature is None else float(variance_curvature))
        _, G = problem.cost_and_grad(X0)
        kkt_tol = kkt_rtol * max(1.0, float(np.abs(scaled_gradient(problem, G)).max(initial=0.0)))
        return solve_slsqp(problem, X0, max_iter=200 if max_iter is None else int(max_iter), tol=tol,
                           constraint_tol=constraint_tol, analytic=analytic, limit_margin=limit_margin,
                           kkt_tol=kkt_tol, clock=clock, t_start=t_start, initial_cost=initial_cost)


def blend_to_goal(problem: TrajOptProblem, X: np.ndarray, iterations: int = 50) -> np.ndarray:
    """A feasible trajectory near X: X plus a linear ramp (k + 1) / D of the correction that moves the last
    state onto the goal (state space: the goal coordinates; task space: damped least-squares IK on the free
    joints, :func:`humanpred.kinematics.tracking.track_positions`). A baseline for "the optimum costs less
    than a feasible initialisation"."""
    X = np.array(X, dtype=np.float64)
    goal = problem.goal
    if goal is None:
        return X
    last = X[-1].copy()
    if isinstance(goal, StateGoal):
        last[goal.constrained_coords(problem.dim)] = goal.target
    elif goal.model is not None:
        last = track_positions(goal.model, goal.frame, goal.target[None], last, problem.free, 1e-10,
                               iterations=iterations, tol=1e-12, lower=problem.lower, upper=problem.upper)[0]
    ramp = (np.arange(1, problem.horizon + 1) / problem.horizon)[:, None]
    return X + ramp * (last - X[-1])
