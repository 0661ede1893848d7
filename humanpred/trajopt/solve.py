"""``solve(problem, solver)``: minimise eq. (5) subject to the problem's constraints.

Build the problem as data, then solve it::

    problem = TrajOptProblem(dynamics, past, horizon=30, gamma=0.1, goal=WristGoal(target))
    result = solve(problem)                      # SQP(): TrajOptResult with states (D, d), success, costs, ...
    result = solve(problem, SQP(memory=0))       # options as a value (humanpred.trajopt.options)
    result = solve(problem, "slsqp")             # a solver's name: its default options

Each call owns its caches and clocks; the problem is never modified, so one problem may be solved by both
solvers (or from several starts) and the results compared.
"""

from __future__ import annotations

import time
from functools import lru_cache

import numpy as np
from threadpoolctl import ThreadpoolController

from humanpred.errors import InputError
from humanpred.kinematics.tracking import track_positions
from humanpred.trajopt.optimality import make_result, scaled_gradient
from humanpred.trajopt.options import SOLVERS, SQP, SolverOptions, solver_options
from humanpred.trajopt.problem import TrajOptProblem
from humanpred.trajopt.result import PhaseClock, TrajOptResult
from humanpred.trajopt.slsqp import solve_slsqp
from humanpred.trajopt.sqp import solve_sqp
from humanpred.trajopt.terms.goals import StateGoal
from humanpred.trajopt.warm import WarmStart

__all__ = ["solve", "blend_to_goal", "SOLVERS"]


@lru_cache(maxsize=1)
def _blas() -> ThreadpoolController:
    """The BLAS libraries of this process, inspected once (``threadpool_limits`` inspects them at every call: a
    scan of the loaded libraries, milliseconds, at every re-plan)."""
    return ThreadpoolController()


def solve(problem: TrajOptProblem, solver: str | SolverOptions = "sqp", x0: np.ndarray | None = None,
          warm: WarmStart | None = None) -> TrajOptResult:
    """Minimise eq. (5) subject to the problem's constraints.

    Args:
        problem: the :class:`TrajOptProblem`.
        solver: the solver and its options: :class:`~humanpred.trajopt.options.SQP` (the structured SQP of
            :mod:`humanpred.trajopt.sqp`) or :class:`~humanpred.trajopt.options.SLSQP` (scipy's SLSQP, the
            paper's), or ``"sqp"`` (default) / ``"slsqp"`` for their default options. An SQP's
            ``reuse_step`` / ``variance_curvature`` left None take
            :func:`humanpred.trajopt.sqp.short_horizon_defaults` of the horizon.
        x0: initial states (D, d); default the gp_multistep rollout (:meth:`TrajOptProblem.initial_states`).
        warm: a re-plan's start (:func:`humanpred.trajopt.warm.warm_start`: the last solution shifted in time,
            and the SQP's memory); instead of ``x0``. The result's ``warm_started`` is then True.

    BLAS runs single-threaded inside the solve: SLSQP makes thousands of small matrix calls, and a second
    BLAS thread spinning on each slows them several times over on a shared machine.
    """
    opts = solver_options(solver)
    if warm is not None:
        if x0 is not None:
            raise InputError("give x0 or warm (a WarmStart, which holds its own states), not both")
        if not isinstance(warm, WarmStart):
            raise InputError(f"warm must be a WarmStart (humanpred.trajopt.warm.warm_start), got {warm!r}")
        x0 = warm.states
    with _blas().limit(limits=1, user_api="blas"):
        t_start = time.perf_counter()
        clock = PhaseClock()
        X0 = _start(problem, x0)
        initial_cost = problem.cost(X0, clock)
        reason = problem.unreachable()
        if reason is not None:
            return make_result(problem, X0, X0, initial_cost, False, reason, 0, clock, t_start, opts.constraint_tol,
                               opts.name, float("nan"), _kkt_tolerance(problem, X0, opts.kkt_rtol))
        if isinstance(opts, SQP):
            return solve_sqp(problem, X0, opts, clock=clock, t_start=t_start, initial_cost=initial_cost,
                             memory=None if warm is None else warm.memory, warm_started=warm is not None)
        res = solve_slsqp(problem, X0, opts, kkt_tol=_kkt_tolerance(problem, X0, opts.kkt_rtol), clock=clock,
                          t_start=t_start, initial_cost=initial_cost)
        res.warm_started = warm is not None
        return res


def _kkt_tolerance(problem: TrajOptProblem, X0: np.ndarray, kkt_rtol: float) -> float:
    """The stopping test's bound kkt_rtol * max(1, ||grad_Y V(X0)||_inf) (scaled states)."""
    _, G = problem.cost_and_grad(X0)
    return kkt_rtol * max(1.0, float(np.abs(scaled_gradient(problem, G)).max(initial=0.0)))


def _start(problem: TrajOptProblem, x0: np.ndarray | None) -> np.ndarray:
    """The initial states (D, d): x0 or the rollout, fixed coordinates held, clipped into the bounds."""
    X0 = problem.initial_states() if x0 is None else np.asarray(x0, dtype=np.float64).copy()
    if X0.shape != (problem.horizon, problem.dim) or not np.all(np.isfinite(X0)):
        raise InputError(f"x0 must be finite ({problem.horizon}, {problem.dim}), got {X0.shape}")
    X0[:, ~problem.free] = problem.ref[~problem.free]
    return np.clip(X0, problem.lower, problem.upper)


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
