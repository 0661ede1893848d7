"""What a trajectory-optimisation solve returns, and the per-phase clock a solve keeps while it runs."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

__all__ = ["PhaseClock", "TrajOptResult", "SQPMemory", "STOP_TESTS"]

PHASES = ("gp", "kinematics", "qp")
#: what stopped a solve (TrajOptResult.stopped_by): the strict KKT test, the KKT residual at the gradient's noise
#: floor, the task tolerance (SQP.task_tol), SLSQP's own test, or nothing ("": not converged)
STOP_TESTS = ("kkt", "noise_floor", "task", "slsqp", "")


@dataclass
class PhaseClock:
    """Seconds spent per phase ("gp": dynamics calls, "kinematics": constraint residuals and Jacobians,
    "qp": the solver's own linear algebra) and evaluation counts; owned by one solve."""

    seconds: dict[str, float] = field(default_factory=lambda: dict.fromkeys(PHASES, 0.0))
    n_fev: int = 0  # cost-only evaluations
    n_jev: int = 0  # cost + gradient evaluations
    n_cev: int = 0  # constraint evaluations

    @contextmanager
    def phase(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] += time.perf_counter() - t0


@dataclass(frozen=True)
class SQPMemory:
    """What an SQP solve ends with that a re-plan of the next window can start from
    (:func:`humanpred.trajopt.warm.warm_start` shifts it in time). The goal's multipliers are not kept: the SQP
    takes least-squares multipliers at every iterate.

    Attributes:
        pairs: secant pairs (s, y) of the Lagrangian's gradient, oldest first, each (D * nf,) in the scaled
            free states (step-major: step k's nf values at k * nf).
        at_lo, at_hi: (D * nf,) bounds active in the last QP, or None.
        mu: the l1 merit's penalty (>= the multipliers' size).
        variance_curvature: the weight of the variance curvature the model had taken on (0: not yet).
        n_free: nf, the free coordinates per step.
    """

    pairs: tuple[tuple[np.ndarray, np.ndarray], ...]
    at_lo: np.ndarray | None
    at_hi: np.ndarray | None
    mu: float
    variance_curvature: float
    n_free: int


@dataclass
class TrajOptResult:
    """What :func:`humanpred.trajopt.solve` returns. ``success`` is False whenever the stopping test is unmet
    or the constraints are violated beyond the tolerance (``message`` says why); ``states`` is then the best
    the solver found (or the initialisation).

    Attributes:
        states: (D, d) optimised states, state units.
        kkt_residual: ||grad of the Lagrangian||_inf in the scaled states (least-squares multipliers; bound
            multipliers of the wrong sign count), and kkt_tolerance the stopping test's bound on it.
        time_s: wall time; gp_time_s (dynamics), kinematics_time_s (constraints: FK, Jacobians), qp_time_s
            (the solver's own work: SLSQP's internals, or the SQP's banded QPs) split it; solver_time_s is
            everything but GP and kinematics; times holds the same by phase.
        gradient_noise: SQP only: the measured rounding noise of the cost gradient where the steps fell below
            the cost's noise (0: not measured); a solve whose KKT residual is within twice of it is reported
            as converged, and ``message`` says that the strict test was unmet.
        n_qp_fallback: SQP only: QPs the banded solver handed to OSQP.
        n_models: SQP only: Gauss-Newton models built (assembled and factorised); fewer than the iterations
            where the model was kept across short steps near the optimum (``sqp.REUSE_STEP``).
        stopped_by: the test that ended a converged solve, one of :data:`STOP_TESTS` ("" when unconverged).
        task_tol: SQP only: the task tolerance the solve ran with (``SQP.task_tol``; None: KKT test only), and
            task_step the largest move of the goal's coordinates (m or state units) over the predicted steps in
            the last full step (nan: not measured).
        warm_started: the solve started from a shifted earlier solution (:mod:`humanpred.trajopt.warm`).
        memory: SQP only: what a re-plan of the next window keeps (:class:`SQPMemory`).
    """

    states: np.ndarray
    success: bool
    message: str
    n_iter: int
    n_fev: int
    n_jev: int
    cost: float
    initial_cost: float
    cost_terms: dict[str, float]
    initial_states: np.ndarray
    constraint_violation: dict[str, float]
    time_s: float
    gp_time_s: float
    constraint_time_s: float
    solver_time_s: float
    scipy_message: str = ""
    solver: str = "slsqp"
    kkt_residual: float = float("nan")
    kkt_tolerance: float = float("nan")
    kinematics_time_s: float = 0.0
    qp_time_s: float = 0.0
    n_qp_fallback: int = 0
    gradient_noise: float = 0.0
    n_models: int = 0
    times: dict[str, float] = field(default_factory=dict)
    stopped_by: str = ""
    task_tol: float | None = None
    task_step: float = float("nan")
    warm_started: bool = False
    memory: SQPMemory | None = None
