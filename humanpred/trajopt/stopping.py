"""When the structured SQP stops: the KKT test (strict, or at the gradient's noise floor) and, on request, the
task tolerance (the prediction has settled), both at the current iterate."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from humanpred.trajopt.options import SQP
from humanpred.trajopt.problem import TrajOptProblem

__all__ = ["Stop", "StopTracker", "task_positions"]


def task_positions(problem: TrajOptProblem, X: np.ndarray) -> np.ndarray:
    """The coordinates the task tolerance watches, (D, m): the goal's along the trajectory
    (:meth:`GoalConstraint.task_positions`: the wrist through the FK for a wrist goal), or the free states
    without a goal."""
    if problem.goal is not None:
        return problem.goal.task_positions(X)
    return np.asarray(X)[:, problem.free]


@dataclass(frozen=True)
class Stop:
    """Why the SQP stopped at an iterate: ``success``, ``message`` and the test (``result.STOP_TESTS``)."""

    success: bool
    message: str
    test: str


@dataclass
class StopTracker:
    """The stopping tests' memory over one solve.

    Converged: feasible (violation <= constraint_tol) and the KKT residual within kkt_tol (``"kkt"``), or, once
    the residual stalls (fell by less than half in three feasible iterations), within twice the gradient's
    measured rounding noise (``"noise_floor"``); or, with ``SQP.task_tol``, the last full step moved the task
    coordinates (:func:`task_positions`) by less than task_tol at every step and the violation is within
    task_tol (``"task"``). Not converged: ``max_iter`` reached.
    """

    options: SQP
    kkt_tol: float
    history: list[float]
    noise: float = 0.0  # the gradient's rounding noise, once measured
    task_step: float = float("nan")  # the last full step's largest task movement (nan: none yet)
    _last: tuple[np.ndarray, np.ndarray] | None = None  # (states, their task positions) of the last new iterate

    def record_step(self, problem: TrajOptProblem, X_old: np.ndarray, X_new: np.ndarray, full: bool) -> None:
        """Book-keeping of an accepted step: its task movement when it was a full step (inf otherwise: a
        backtracked or damped step is short because the model failed, not because the prediction settled)."""
        if self.options.task_tol is None:
            return
        if not full:
            self.task_step = float("inf")
            return
        old = self._last[1] if self._last is not None and self._last[0] is X_old else task_positions(problem, X_old)
        pos = task_positions(problem, X_new)
        self._last = (X_new, pos)
        move = pos - old
        self.task_step = float(np.linalg.norm(move.reshape(X_new.shape[0], -1), axis=1).max(initial=0.0))

    def check(self, kkt: float, viol: float, it: int, measure_noise: Callable[[], float]) -> Stop | None:
        """The Stop at this iterate (iteration ``it``), or None to go on; ``measure_noise`` gives the gradient's
        rounding noise (:func:`humanpred.trajopt.sqp.gradient_noise`), called once, when the residual stalls."""
        opts = self.options
        feasible = viol <= opts.constraint_tol
        if feasible:
            self.history.append(kkt)
        h = self.history
        stalled = len(h) > 3 and min(h[-3:]) > 0.5 * h[-4]
        if feasible and kkt <= self.kkt_tol:
            return Stop(True, "converged", "kkt")
        if feasible and stalled and not self.noise:  # measure the floor the gradient can reach
            self.noise = measure_noise()
        if feasible and kkt <= max(self.kkt_tol, 2.0 * self.noise):
            return Stop(True, f"converged to the noise floor of the dynamics' gradient: KKT residual {kkt:.2e} "
                              f"<= 2 x noise {self.noise:.2e} (strict test {self.kkt_tol:.1e} unmet)", "noise_floor")
        tol = opts.task_tol
        if tol is not None and viol <= tol and self.task_step < tol:
            return Stop(True, f"settled: the last full step moved the task coordinates by {self.task_step:.1e} < "
                              f"task_tol {tol:g}, violation {viol:.1e} (KKT residual {kkt:.2e})", "task")
        if it == opts.max_iter:
            return Stop(False, f"SQP did not converge in {opts.max_iter} iterations (KKT residual {kkt:.2e} > "
                               f"{self.kkt_tol:.1e} or violation {viol:.2e} > {opts.constraint_tol:g})", "")
        return None
