"""gp_trajopt and ja_trajopt: eq. (5) solved from the gp_multistep rollout (structured SQP by default,
``solver="slsqp"`` for the paper's SLSQP)."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from humanpred.errors import InputError, NotFittedError, UnknownNameError
from humanpred.predictors.base import PredictionResult, Predictor, register
from humanpred.predictors.gp import GPMultistep
from humanpred.representation import default_model, goal_slice


class _TrajOptMixin:
    """Shared by gp_trajopt and ja_trajopt: eq. (5) solved from the gp_multistep rollout."""

    uses_goal = True
    solves_per_window = True
    _last_solver: Any = None

    @property
    def last_result_(self) -> Any:
        """Deprecated: the TrajOptResult of the last call; use ``predict_result(...).solver``."""
        warnings.warn("last_result_ is deprecated; use predict_result(past, steps, goal).solver",
                      DeprecationWarning, stacklevel=2)
        return self._last_solver

    def _trajopt_init(
        self,
        gamma: float | None,
        max_iter: int | None,
        tol: float,
        constraint_tol: float,
        metric: str,
        jerk_weight: float,
        obstacles: dict[str, Any] | None,
        solver: str,
    ) -> None:
        from humanpred.trajopt.problem import DEFAULT_GAMMA, METRICS
        from humanpred.trajopt.solve import SOLVERS

        if metric not in METRICS:
            raise UnknownNameError("metric", metric, METRICS)
        if solver not in SOLVERS:
            raise UnknownNameError("solver", solver, SOLVERS)
        self.solver = solver
        self.gamma = DEFAULT_GAMMA if gamma is None else float(gamma)
        if not (np.isfinite(self.gamma) and self.gamma >= 0):
            raise InputError(f"gamma must be finite and >= 0, got {gamma}")
        self.max_iter = None if max_iter is None else int(max_iter)
        self.tol, self.constraint_tol = float(tol), float(constraint_tol)
        self.metric, self.jerk_weight = metric, float(jerk_weight)
        self.obstacles = dict(obstacles) if obstacles else None
        self._last_solver = None

    def _terms(self, model: Any) -> list[Any]:
        from humanpred.trajopt.terms import Jerk, SphereObstacles, frame_coords

        terms: list[Any] = []
        if self.jerk_weight > 0:
            terms.append(Jerk(self.jerk_weight))
        if self.obstacles:
            opts = dict(self.obstacles)  # centers, radii, frames
            if model is not None:
                opts["model"] = model
            else:
                coords = frame_coords(self.representation)
                opts.setdefault("frames", tuple(f for f in ("wrist", "elbow") if f in coords))
                opts["coords"] = coords
            terms.append(SphereObstacles(**opts))
        return terms

    def _solve(self, past: np.ndarray, steps: int, goal_term: Any, model: Any) -> PredictionResult:
        from humanpred.dynamics.base import goal_informed
        from humanpred.trajopt.problem import TrajOptProblem
        from humanpred.trajopt.solve import solve

        problem = TrajOptProblem(
            goal_informed(self.dynamics), past, steps, gamma=self.gamma, goal=goal_term, terms=self._terms(model),
            metric=self.metric,
        )
        res = solve(problem, solver=self.solver, max_iter=self.max_iter, tol=self.tol,
                    constraint_tol=self.constraint_tol)
        self._last_solver = res
        return PredictionResult(states=res.states, solver=res, timings={
            "solve_s": res.time_s, "gp_s": res.gp_time_s, "kinematics_s": res.kinematics_time_s,
            "qp_s": res.qp_time_s})

    def predict_batch(
        self, pasts: np.ndarray, steps: int, goals: np.ndarray | None = None
    ) -> np.ndarray:
        """One solve per window (``predict_result`` gives each window's solver result)."""
        if self.dim_ is None:
            raise NotFittedError(f"{self.name} is not fitted; call fit(trajectories) first")
        return Predictor.predict_batch(self, pasts, steps, goals)  # type: ignore[arg-type]


@register("gp_trajopt")
class GPTrajOpt(_TrajOptMixin, GPMultistep):
    """The paper's gp_trajopt: eq. (5) in state space with the goal on the last state's goal coordinates
    (the whole state for the 1-D data, the wrist for ``wrist`` and ``arm``; shoulder and elbow free).

    Args:
        gamma: variance weight of eq. (5) (default :data:`humanpred.trajopt.DEFAULT_GAMMA`).
        solver: "sqp" (default, the structured SQP) or "slsqp" (the paper's SLSQP).
        max_iter, tol, constraint_tol: solver iterations (None: the solver's default, 100 SQP / 200 SLSQP),
            SLSQP's ftol, the accepted constraint violation.
        metric: ``"normalized"`` (residuals in the GP's output units) or ``"state"``.
        jerk_weight: weight of the optional squared-jerk term (0: off).
        obstacles: optional {"centers": (n, 3), "radii": (n,), "frames": (...)} spheres the wrist and elbow
            avoid (needs ``wrist`` or ``arm`` data).

    Other keyword arguments as for gp_multistep. ``predict_result(...).solver`` is the TrajOptResult;
    when a solve fails, the prediction is the solver's last iterate (or the rollout for an unreachable goal).
    """

    def __init__(
        self,
        representation: str = "state",
        history: int = 10,
        gamma: float | None = None,
        max_iter: int | None = None,
        tol: float = 1e-6,
        constraint_tol: float = 1e-6,
        metric: str = "normalized",
        jerk_weight: float = 0.0,
        obstacles: dict[str, Any] | None = None,
        solver: str = "sqp",
        **options: Any,
    ) -> None:
        if representation == "joint_angles":
            raise InputError("gp_trajopt works in state space; use ja_trajopt for joint_angles data")
        super().__init__(representation, history, **options)
        self._trajopt_init(gamma, max_iter, tol, constraint_tol, metric, jerk_weight, obstacles, solver)

    def _predict_result(self, past: np.ndarray, steps: int, goal: np.ndarray | None) -> PredictionResult:
        from humanpred.trajopt.terms import state_goal

        sl = goal_slice(self.representation, past.shape[1])
        assert goal is not None and sl is not None
        if goal.size != sl.stop - sl.start:
            raise InputError(f"goal has {goal.size} values; {self.representation} needs {sl.stop - sl.start}")
        return self._solve(past, steps, state_goal(self.representation, past.shape[1], goal), None)


@register("ja_trajopt")
class JointAngleTrajOpt(_TrajOptMixin, GPMultistep):
    """The paper's ja_trajopt: eq. (5) in joint-angle space, the wrist goal in task space
    (FK_wrist(q_{t+D}) = goal through the human model), joint limits as bounds, segment lengths fixed.

    Arguments as for gp_trajopt (obstacle centres in the reach frame); ``model`` is the HumanModel
    (default: the bundled one).
    """

    def __init__(
        self,
        representation: str = "joint_angles",
        history: int = 10,
        gamma: float | None = None,
        max_iter: int | None = None,
        tol: float = 1e-6,
        constraint_tol: float = 1e-6,
        metric: str = "normalized",
        jerk_weight: float = 0.0,
        obstacles: dict[str, Any] | None = None,
        model: Any = None,
        solver: str = "sqp",
        **options: Any,
    ) -> None:
        if representation != "joint_angles":
            raise InputError(f"ja_trajopt works on joint_angles data, not {representation!r}; use gp_trajopt")
        super().__init__(representation, history, **options)
        self._trajopt_init(gamma, max_iter, tol, constraint_tol, metric, jerk_weight, obstacles, solver)
        self.model = model

    def _predict_result(self, past: np.ndarray, steps: int, goal: np.ndarray | None) -> PredictionResult:
        from humanpred.trajopt.terms import WristGoal

        assert goal is not None
        if goal.size != 3:
            raise InputError(f"a joint-angle goal is a wrist position (3,), got {goal.size} values")
        model = self.model or default_model()
        return self._solve(past, steps, WristGoal(goal, model), model)
