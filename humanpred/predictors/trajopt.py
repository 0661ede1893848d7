"""gp_trajopt and ja_trajopt: eq. (5) solved from the gp_multistep rollout (structured SQP by default,
``solver="slsqp"`` or ``solver=SLSQP(...)`` for the paper's SLSQP); :class:`Replanner` re-plans their prediction
as the window moves, each solve warm-started from the last."""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np

from humanpred.errors import InputError, NotFittedError
from humanpred.predictors.base import PredictionResult, Predictor, register
from humanpred.predictors.gp import GPMultistep
from humanpred.representation import default_model, goal_slice
from humanpred.trajopt.checks import check_differentiable, check_gamma, check_metric
from humanpred.trajopt.options import SQP, SolverOptions, solver_options
from humanpred.trajopt.problem import DEFAULT_GAMMA, TrajOptProblem
from humanpred.trajopt.result import TrajOptResult
from humanpred.trajopt.solve import solve
from humanpred.trajopt.terms import Jerk, SphereObstacles, WristGoal, frame_coords, state_goal
from humanpred.trajopt.warm import WarmStart, warm_start


def solved_prediction(problem: TrajOptProblem, options: SolverOptions, warm: WarmStart | None = None
                      ) -> PredictionResult:
    """The PredictionResult of ``problem`` solved with ``options`` (from ``warm``, if given): states, the
    TrajOptResult, timings by phase (seconds)."""
    res = solve(problem, options, warm=warm)
    return PredictionResult(states=res.states, solver=res, warm_started=warm is not None, timings={
        "solve_s": res.time_s, "gp_s": res.gp_time_s, "kinematics_s": res.kinematics_time_s, "qp_s": res.qp_time_s})


class _TrajOptMixin:
    """Shared by gp_trajopt and ja_trajopt: eq. (5) solved from the gp_multistep rollout."""

    uses_goal = True
    solves_per_window = True

    def _trajopt_init(self, gamma: float | None, solver: str | SolverOptions, metric: str, jerk_weight: float,
                      obstacles: dict[str, Any] | None) -> None:
        """Check and store the options once: ``gamma`` (None: DEFAULT_GAMMA), ``solver`` (an options object
        after this), ``metric``, the extra terms' settings."""
        self.gamma = check_gamma(DEFAULT_GAMMA if gamma is None else gamma)
        self.solver = solver_options(solver)
        self.metric = check_metric(metric)
        self.jerk_weight = float(jerk_weight)
        self.obstacles = dict(obstacles) if obstacles else None

    def _terms(self, model: Any) -> list[Any]:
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

    def _goal_term(self, past: np.ndarray, goal: np.ndarray) -> tuple[Any, Any]:
        """(the goal constraint of ``goal``, the human model or None) for a checked window ``past``."""
        raise NotImplementedError

    def problem(self, past: np.ndarray, steps: int, goal: np.ndarray) -> TrajOptProblem:
        """Eq. (5) for the checked window ``past`` (T, d), ``steps`` predicted states and ``goal``, as this
        predictor solves it (its gamma, metric, terms; the goal-informed dynamics)."""
        check_differentiable(self.dynamics)  # before its goal-informed view: the LSTM has none
        goal_term, model = self._goal_term(past, goal)
        return TrajOptProblem(self.dynamics.goal_informed(), past, steps, gamma=self.gamma, goal=goal_term,
                              terms=self._terms(model), metric=self.metric)

    def _predict_result(self, past: np.ndarray, steps: int, goal: np.ndarray | None) -> PredictionResult:
        assert goal is not None
        return solved_prediction(self.problem(past, steps, goal), self.solver)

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
        solver: the solver and its options: :class:`humanpred.trajopt.SQP` (default ``SQP()``, the structured
            SQP) or :class:`humanpred.trajopt.SLSQP` (the paper's SLSQP), or ``"sqp"`` / ``"slsqp"`` for their
            defaults; stored as the options object (``.solver``).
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
        solver: str | SolverOptions = "sqp",
        metric: str = "normalized",
        jerk_weight: float = 0.0,
        obstacles: dict[str, Any] | None = None,
        **options: Any,
    ) -> None:
        if representation == "joint_angles":
            raise InputError("gp_trajopt works in state space; use ja_trajopt for joint_angles data")
        super().__init__(representation, history, **options)
        self._trajopt_init(gamma, solver, metric, jerk_weight, obstacles)

    def _goal_term(self, past: np.ndarray, goal: np.ndarray) -> tuple[Any, Any]:
        sl = goal_slice(self.representation, past.shape[1])
        assert sl is not None
        if goal.size != sl.stop - sl.start:
            raise InputError(f"goal has {goal.size} values; {self.representation} needs {sl.stop - sl.start}")
        return state_goal(self.representation, past.shape[1], goal), None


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
        solver: str | SolverOptions = "sqp",
        metric: str = "normalized",
        jerk_weight: float = 0.0,
        obstacles: dict[str, Any] | None = None,
        model: Any = None,
        **options: Any,
    ) -> None:
        if representation != "joint_angles":
            raise InputError(f"ja_trajopt works on joint_angles data, not {representation!r}; use gp_trajopt")
        super().__init__(representation, history, **options)
        self._trajopt_init(gamma, solver, metric, jerk_weight, obstacles)
        self.model = model

    def _goal_term(self, past: np.ndarray, goal: np.ndarray) -> tuple[Any, Any]:
        if goal.size != 3:
            raise InputError(f"a joint-angle goal is a wrist position (3,), got {goal.size} values")
        model = self.model or default_model()
        return WristGoal(goal, model), model


#: the re-planner's task tolerance (m for a wrist goal): the SQP stops once a full step moves the predicted wrist
#: by less than this at every step (SQP.task_tol), far below the 1 s prediction's error (0.2 m on HDM05). A cold
#: solve stopped so is within 1 mm of the strict one on most windows, and takes about 2/3 of its iterations
#: (benchmarks/replan_latency.py, results/replan_latency.json)
REPLAN_TASK_TOL = 1e-3
#: the re-planner's SQP ``reuse_step`` (scaled units): a re-plan's Gauss-Newton model is rebuilt only after a step
#: longer than this, or one the merit did not take in full; between, the secant pairs carry the change. Warm
#: starts begin near the optimum, where the model barely changes: no limit (None: the SQP's horizon default,
#: :func:`humanpred.trajopt.sqp.short_horizon_defaults`). Side by side on 151 re-plans of HDM05 reaches the
#: re-plans took 0.82 of the horizon default's time (per-window median), with 51.0 % against 53.0 % within 1 mm of
#: the strict cold solve (benchmarks/replan_latency.py --beside-reuse-step nan: results/replan_latency.json,
#: replan_latency_reuse.json)
REPLAN_REUSE_STEP: float | None = float("inf")


class Replanner:
    """Re-plans a trajopt predictor's prediction as its window moves (the stream every few frames, the
    consecutive windows of one clip): the first plan, and any with ``shift=None``, is solved cold (from the GP
    rollout); each later one starts from the last solution shifted by ``shift`` model steps (its residuals against
    the GP mean on the new window's rollout, the steps beyond the plain rollout) with the SQP's active bounds and
    merit penalty kept (:func:`humanpred.trajopt.warm.warm_start`), towards the goal of the call. Every plan stops
    by the SQP's task tolerance ``task_tol`` (None: the strict KKT test).

    Args:
        predictor: a fitted gp_trajopt / ja_trajopt (:class:`GPTrajOpt`, :class:`JointAngleTrajOpt`).
        task_tol: the SQP's ``task_tol`` for every plan (m for a wrist goal, state units otherwise); with an
            SLSQP predictor it must be None (SLSQP has its own test).
        keep_memory: keep the SQP's secant pairs, active bounds and merit penalty across re-plans.
        reuse_step: the SQP's ``reuse_step`` for the warm-started plans (:data:`REPLAN_REUSE_STEP`; None: the
            predictor's own); cold plans keep the predictor's.

    ``stats`` lists, for "cold" and "warm" plans apart, each solve's {"n_iter", "time_s", "success"};
    :meth:`summary` gives their medians and p99.
    """

    def __init__(self, predictor: _TrajOptMixin, task_tol: float | None = REPLAN_TASK_TOL,
                 keep_memory: bool = True, reuse_step: float | None = REPLAN_REUSE_STEP) -> None:
        if not isinstance(predictor, _TrajOptMixin):
            raise InputError(f"a Replanner needs a gp_trajopt or ja_trajopt predictor, got {predictor!r}")
        solver = predictor.solver
        if isinstance(solver, SQP):
            self.options: SolverOptions = replace(solver, task_tol=task_tol)
            self.warm_options: SolverOptions = self.options if reuse_step is None else replace(
                self.options, reuse_step=float(reuse_step))
        elif task_tol is not None:
            raise InputError("task_tol is an SQP option; give task_tol=None for an SLSQP predictor")
        else:
            self.options = self.warm_options = solver
        self.predictor, self.keep_memory = predictor, bool(keep_memory)
        self._last: TrajOptResult | None = None
        self.stats: dict[str, list[dict[str, Any]]] = {"cold": [], "warm": []}

    def reset(self) -> None:
        """Forget the last solution: the next plan is solved cold (``stats`` are kept)."""
        self._last = None

    def plan(self, past: np.ndarray, steps: int, goal: np.ndarray, shift: int | None = 1) -> PredictionResult:
        """The prediction (steps, d) from ``past`` (T', d) towards ``goal``, re-planned from the last plan when
        ``shift`` (model steps the window moved since it, >= 0) is given and there is one; cold otherwise.
        ``timings`` hold "solve_s" and, for a re-plan, "replan_s" (the same solve's seconds), "predict_s" the
        whole call; ``warm_started`` tells which."""
        t0 = time.perf_counter()
        pred = self.predictor
        past, steps, goal_checked = pred.checked_inputs(past, steps, goal)
        assert goal_checked is not None
        problem = pred.problem(past, steps, goal_checked)
        warm = None
        if shift is not None and self._last is not None:
            warm = warm_start(problem, self._last, shift, keep_memory=self.keep_memory)
        result = solved_prediction(problem, self.options if warm is None else self.warm_options, warm)
        res = result.solver
        self._last = res
        self.stats["warm" if warm is not None else "cold"].append(
            {"n_iter": res.n_iter, "time_s": res.time_s, "success": bool(res.success)})
        if warm is not None:
            result.timings["replan_s"] = res.time_s
        result.timings["predict_s"] = time.perf_counter() - t0
        return result

    def summary(self) -> dict[str, dict[str, float]]:
        """{"cold"|"warm": {"n", "time_median_s", "time_p99_s", "iter_median", "iter_p99", "success"}} over the
        plans so far (kinds without plans left out)."""
        out: dict[str, dict[str, float]] = {}
        for kind, rows in self.stats.items():
            if rows:
                t = np.array([r["time_s"] for r in rows])
                it = np.array([r["n_iter"] for r in rows])
                out[kind] = {"n": float(len(rows)), "time_median_s": float(np.median(t)),
                             "time_p99_s": float(np.percentile(t, 99)), "iter_median": float(np.median(it)),
                             "iter_p99": float(np.percentile(it, 99)),
                             "success": float(np.mean([r["success"] for r in rows]))}
        return out
