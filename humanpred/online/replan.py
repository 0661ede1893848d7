"""The online eq. (5) prediction: :class:`humanpred.online.OnlinePredictor` with ``method="ja_trajopt"`` (or
``"gp_trajopt"``) re-plans the trajectory to the most probable goal at every prediction, each solve warm-started
from the last one shifted by the grid frames since (:class:`humanpred.predictors.trajopt.Replanner`; the SQP
stops once the prediction has settled, ``SQP.task_tol``). The first plan of a segment is solved cold.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from humanpred.errors import InputError, UnknownNameError
from humanpred.online.prediction import Prediction
from humanpred.predictors.base import PredictionResult
from humanpred.predictors.gp import from_dynamics
from humanpred.predictors.trajopt import REPLAN_TASK_TOL, Replanner
from humanpred.trajopt.terms.dynamics import windows_of

__all__ = ["METHODS", "TRAJOPT_METHODS", "OnlineReplanner", "check_method"]

#: the online methods that solve eq. (5), with the model representations each takes
TRAJOPT_METHODS = {"ja_trajopt": ("joint_angles",), "gp_trajopt": ("wrist", "arm")}
#: "multistep": the GP rollout (eq. 4, gp_multistep / ja_multistep); the others re-plan eq. (5)
METHODS = ("multistep", *TRAJOPT_METHODS)


def check_method(method: str, representation: str, has_goals: bool) -> str:
    """``method`` checked against the model's representation and the goals (eq. (5) needs a goal)."""
    if method not in METHODS:
        raise UnknownNameError("online prediction method", method, METHODS)
    if method in TRAJOPT_METHODS:
        reps = TRAJOPT_METHODS[method]
        if representation not in reps:
            other = next(m for m, r in TRAJOPT_METHODS.items() if representation in r)
            raise InputError(f"method={method!r} needs a {' or '.join(reps)} model, this one is {representation!r}: "
                             f"use method={other!r}")
        if not has_goals:
            raise InputError(f"method={method!r} re-plans to the most probable goal: give goals=[[x, y, z], ...] "
                             "(one goal for a known target)")
    return method


class OnlineReplanner:
    """Eq. (5) re-planned along a stream (see the module docstring).

    Args:
        dynamics: the fitted GPDynamics of the stream's model.
        representation: its representation (joint_angles for ja_trajopt, wrist or arm for gp_trajopt).
        method: ``"ja_trajopt"`` or ``"gp_trajopt"``.
        horizon: D, predicted steps (model frames).
        human_model: the HumanModel of the wrist goal's FK (ja_trajopt; the stream IK's, calibrated).
        task_tol: the SQP's task tolerance (m; None: the strict KKT test at every plan).
    """

    def __init__(self, dynamics: Any, representation: str, method: str, horizon: int, human_model: Any = None,
                 task_tol: float | None = REPLAN_TASK_TOL) -> None:
        check_method(method, representation, True)
        if method == "multistep":
            raise InputError("OnlineReplanner re-plans eq. (5): method must be ja_trajopt or gp_trajopt")
        options = {"model": human_model} if method == "ja_trajopt" else {}
        self.dynamics, self.horizon = dynamics, int(horizon)
        self.predictor = from_dynamics(method, dynamics, representation=representation, **options)
        self.replanner = Replanner(self.predictor, task_tol=task_tol)
        self._last_grid: int | None = None

    def reset(self) -> None:
        """The next plan is solved cold (a new segment, or a reset of the stream)."""
        self.replanner.reset()
        self._last_grid = None

    def plan(self, window: np.ndarray, grid: int, goal: np.ndarray) -> PredictionResult:
        """The prediction (D, d) from ``window`` (T, d), whose newest state is grid frame ``grid``, to ``goal``
        (3,): warm-started from the last plan when there is one of this segment, cold otherwise. An unconverged
        solve still gives its states, with ``solver.success`` False and the reason in ``solver.message``."""
        shift = None if self._last_grid is None or grid < self._last_grid else grid - self._last_grid
        result = self.replanner.plan(window, self.horizon, goal, shift=shift)
        self._last_grid = int(grid)
        return result

    def predict(self, pred: Prediction, window: np.ndarray, grid: int, goals: np.ndarray, prior: np.ndarray
                ) -> None:
        """Fill ``pred`` (states, variance, solver, replan_goal; the message of an unconverged plan) with the plan
        from ``window`` to the most probable of ``goals`` (K, 3): the posterior's highest (``pred.goal_posterior``),
        or the prior's (K,) before the first posterior."""
        k = int(np.argmax(prior if pred.goal_posterior is None else pred.goal_posterior))
        res = self.plan(window, grid, goals[k])
        pred.states, pred.solver, pred.replan_goal = res.states, res.solver, k
        pred.variance = self.variance(window, res.states)
        if not res.solver.success:
            pred.message = f"eq. (5) unconverged, its states returned: {res.solver.message}"

    def variance(self, window: np.ndarray, states: np.ndarray) -> np.ndarray:
        """The GP's predictive variance (D,) of each planned state given the window before it (eq. 3)."""
        _, var = self.dynamics.predict_next(windows_of(np.vstack([window, states]), window.shape[0]))
        return np.asarray(var, dtype=np.float64).reshape(states.shape[0], -1).mean(axis=1)
