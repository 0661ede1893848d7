"""Solver options as values: ``solve(problem, SQP(memory=2))``, ``solve(problem, SLSQP(max_iter=300))``, or the
names ``"sqp"`` / ``"slsqp"`` for either's defaults. Each object is frozen and checks its fields when built."""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral, Real
from typing import ClassVar

from humanpred.errors import InputError, UnknownNameError

__all__ = ["SQP", "SLSQP", "SOLVERS", "SolverOptions", "solver_options"]

SOLVERS = ("sqp", "slsqp")
QP_SOLVERS = ("auto", "banded", "osqp")


def _integer(name: str, value: object, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, Integral) or value < minimum:
        raise InputError(f"{name} must be an integer >= {minimum}, got {value!r}")


def _nonnegative(name: str, value: object, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    if isinstance(value, bool) or not isinstance(value, Real) or not (math.isfinite(value) and value >= 0):
        raise InputError(f"{name} must be a finite number >= 0{' or None' if allow_none else ''}, got {value!r}")


def _positive(name: str, value: object) -> None:
    _nonnegative(name, value)
    if value == 0:
        raise InputError(f"{name} must be > 0, got {value!r}")


@dataclass(frozen=True)
class SQP:
    """Options of the structured SQP (:func:`humanpred.trajopt.sqp.solve_sqp`), the default solver.

    Attributes:
        max_iter: SQP iterations (each one QP and a line search).
        constraint_tol: largest accepted constraint violation for success (metres for a wrist goal, state
            units otherwise).
        kkt_rtol: stopping test ``||grad_Y L||_inf <= kkt_rtol * max(1, ||grad_Y V(X0)||_inf)`` in the scaled
            states (dimensionless).
        qp: ``"auto"`` (banded QP, OSQP as fallback), ``"banded"`` (no fallback) or ``"osqp"`` (every QP by
            OSQP).
        memory: secant pairs of the last accepted steps that correct the Gauss-Newton model (0: plain
            Gauss-Newton; :func:`humanpred.trajopt.sqp.secant_correction`).
        reuse_step: keep the Gauss-Newton model across full steps no longer than this near the goal (scaled
            units, inf-norm; 0: a new model at every iterate; inf: across every full step near the goal). None:
            :func:`short_horizon_defaults` of the horizon.
        variance_curvature: weight of the variance term's PSD curvature model in the Hessian (dimensionless;
            0: plain Gauss-Newton). None: :func:`short_horizon_defaults` of the horizon.
        goal_curvature: add the PSD part of a nonlinear goal's Lagrangian curvature (the wrist goal's FK).
        task_tol: also stop once the prediction has settled (metres for a wrist goal, state units otherwise):
            a full step moved the goal's coordinates at every predicted step (the wrist through the FK, or the
            goal coordinates of the state) by less than task_tol, and the constraints are met to task_tol.
            None (default): only the KKT test, as offline. Meant for re-planning (:mod:`humanpred.trajopt.warm`),
            where 1e-3 m is far below the prediction's error.
    """

    name: ClassVar[str] = "sqp"
    max_iter: int = 100
    constraint_tol: float = 1e-6
    kkt_rtol: float = 1e-6
    qp: str = "auto"
    memory: int = 2
    reuse_step: float | None = None
    variance_curvature: float | None = None
    goal_curvature: bool = True
    task_tol: float | None = None

    def __post_init__(self) -> None:
        _integer("SQP max_iter", self.max_iter, 1)
        _positive("SQP constraint_tol", self.constraint_tol)
        _positive("SQP kkt_rtol", self.kkt_rtol)
        if self.qp not in QP_SOLVERS:
            raise UnknownNameError("SQP qp", self.qp, QP_SOLVERS)
        _integer("SQP memory", self.memory, 0)
        if self.reuse_step != math.inf:  # inf: keep the model through every full step near the goal
            _nonnegative("SQP reuse_step", self.reuse_step, allow_none=True)
        _nonnegative("SQP variance_curvature", self.variance_curvature, allow_none=True)
        if not isinstance(self.goal_curvature, bool):
            raise InputError(f"SQP goal_curvature must be True or False, got {self.goal_curvature!r}")
        if self.task_tol is not None:
            _positive("SQP task_tol", self.task_tol)


@dataclass(frozen=True)
class SLSQP:
    """Options of scipy's SLSQP (:func:`humanpred.trajopt.slsqp.solve_slsqp`), the paper's solver.

    Attributes:
        max_iter: SLSQP iterations, over all its restarts.
        tol: SLSQP's ``ftol`` (the cost is dimensionless with the default metric).
        constraint_tol: largest accepted constraint violation for success (metres or state units).
        kkt_rtol: the KKT tolerance reported beside the result, as for :class:`SQP` (SLSQP stops by ``tol``).
        analytic: analytic gradients and constraint Jacobians; False lets SLSQP take finite differences.
        limit_margin: coordinates of the initialisation closer than this (state units: rad, m) to a bound get
            their limits as constraints from the start; others join if the solution passes one.
    """

    name: ClassVar[str] = "slsqp"
    max_iter: int = 200
    tol: float = 1e-6
    constraint_tol: float = 1e-6
    kkt_rtol: float = 1e-6
    analytic: bool = True
    limit_margin: float = 0.1

    def __post_init__(self) -> None:
        _integer("SLSQP max_iter", self.max_iter, 1)
        _positive("SLSQP tol", self.tol)
        _positive("SLSQP constraint_tol", self.constraint_tol)
        _positive("SLSQP kkt_rtol", self.kkt_rtol)
        if not isinstance(self.analytic, bool):
            raise InputError(f"SLSQP analytic must be True or False, got {self.analytic!r}")
        _nonnegative("SLSQP limit_margin", self.limit_margin)


SolverOptions = SQP | SLSQP


def solver_options(solver: str | SolverOptions) -> SolverOptions:
    """``solver`` as an options object: an :class:`SQP` / :class:`SLSQP` as given, ``"sqp"`` / ``"slsqp"`` as
    that solver's defaults; UnknownNameError for another name, InputError for another type."""
    if isinstance(solver, SQP | SLSQP):
        return solver
    if isinstance(solver, str):
        if solver not in SOLVERS:
            raise UnknownNameError("solver", solver, SOLVERS)
        return SQP() if solver == "sqp" else SLSQP()
    raise InputError(f"solver must be 'sqp', 'slsqp', SQP(...) or SLSQP(...), got {solver!r}")
