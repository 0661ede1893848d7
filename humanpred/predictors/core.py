"""One interface for every prediction method: ``get(name, **options)``, then fit and predict.

Every predictor has ``.fit(trajectories)`` (a list of (n_frames, d) arrays) and
``.predict(past (T', d), steps, goal=None) -> (steps, d)``. ``goal`` is the target of the constrained
coordinates: the full state for the 1-D data, the wrist position (3,) otherwise (see
:mod:`humanpred.representation`). Methods that use it (``uses_goal``) raise when it is missing.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import numpy as np

from humanpred.data.windows import check_trajectories
from humanpred.errors import InputError, NotFittedError, UnknownNameError
from humanpred.representation import check_representation, default_model, goal_slice

_REGISTRY: dict[str, type[Predictor]] = {}


def register(name: str) -> Callable[[type[Predictor]], type[Predictor]]:
    """Class decorator adding a predictor to :func:`get` under ``name``."""

    def deco(cls: type[Predictor]) -> type[Predictor]:
        cls.name = name
        _REGISTRY[name] = cls
        return cls

    return deco


def available() -> list[str]:
    """Names accepted by :func:`get`."""
    return sorted(_REGISTRY)


def get(name: str, **options: Any) -> Predictor:
    """A new, unfitted predictor by method name (``available()`` lists them)."""
    if name not in _REGISTRY:
        raise UnknownNameError("method", name, available())
    return _REGISTRY[name](**options)


class Predictor:
    """Base class. Subclasses set ``uses_goal`` and implement ``_predict``.

    Args:
        representation: the data representation (``state``, ``wrist``, ``arm``, ``joint_angles``).
        history: T, the past states a method looks at (the last T rows of ``past``).
    """

    name: ClassVar[str] = "base"
    uses_goal: ClassVar[bool] = False
    needs_fit: ClassVar[bool] = False

    def __init__(self, representation: str = "state", history: int = 10) -> None:
        self.representation = check_representation(representation)
        if history < 2:
            raise InputError(f"history must be >= 2 (velocities need two states), got {history}")
        self.history = int(history)
        self.dim_: int | None = None

    def fit(self, trajectories: Sequence[np.ndarray]) -> Predictor:
        """Learn from (n_frames, d) trajectories (a no-op for the analytic baselines, apart from d)."""
        trajs = check_trajectories(trajectories, min_length=self.history + 1)
        self.dim_ = trajs[0].shape[1]
        self._fit(trajs)
        return self

    def _fit(self, trajectories: list[np.ndarray]) -> None:
        pass

    def predict(self, past: np.ndarray, steps: int, goal: np.ndarray | None = None) -> np.ndarray:
        """Predict ``steps`` future states (steps, d) from ``past`` (T', d), T' >= history."""
        past = self._check_past(past)
        if int(steps) != steps or steps < 1:
            raise InputError(f"steps must be a positive integer, got {steps!r}")
        if self.uses_goal:
            if goal is None:
                raise InputError(f"method {self.name!r} needs a goal (the target wrist position or state)")
            goal = np.asarray(goal, dtype=np.float64).reshape(-1)
            if not np.all(np.isfinite(goal)):
                raise InputError(f"goal contains NaN or inf: {goal}")
        return self._predict(past, int(steps), goal)

    def predict_batch(
        self, pasts: np.ndarray, steps: int, goals: np.ndarray | None = None
    ) -> np.ndarray:
        """:meth:`predict` for B windows: pasts (B, T', d), goals (B, g) or None -> (B, steps, d)."""
        pasts = np.asarray(pasts, dtype=np.float64)
        if pasts.ndim != 3:
            raise InputError(f"pasts has shape {pasts.shape}; expected (B, T', d)")
        if goals is not None and len(goals) != len(pasts):
            raise InputError(f"{len(goals)} goals for {len(pasts)} windows")
        return np.stack(
            [self.predict(p, steps, None if goals is None else goals[b]) for b, p in enumerate(pasts)]
        )

    def _predict(self, past: np.ndarray, steps: int, goal: np.ndarray | None) -> np.ndarray:
        raise NotImplementedError

    def _check_past(self, past: np.ndarray) -> np.ndarray:
        if self.needs_fit and self.dim_ is None:
            raise NotFittedError(f"{self.name} is not fitted; call fit(trajectories) first")
        try:
            p = np.asarray(past, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError("past states must be numeric") from None
        if p.ndim != 2 or p.shape[0] < self.history or (self.dim_ is not None and p.shape[1] != self.dim_):
            d = self.dim_ if self.dim_ is not None else "d"
            raise InputError(f"past has shape {p.shape}; expected (T', {d}) with T' >= {self.history}")
        if not np.all(np.isfinite(p)):
            raise InputError("past states contain NaN or inf")
        return p[-self.history :]


@register("zero_vel")
class ZeroVelocity(Predictor):
    """Repeat the last observed state (the field's standard baseline)."""

    def _predict(self, past: np.ndarray, steps: int, goal: np.ndarray | None) -> np.ndarray:
        return np.repeat(past[-1:], steps, axis=0)


@register("vel_pred")
class ConstantVelocity(Predictor):
    """Continue with the velocity of the last step: s_{t+k} = s_t + k (s_t - s_{t-1})."""

    def _predict(self, past: np.ndarray, steps: int, goal: np.ndarray | None) -> np.ndarray:
        k = np.arange(1, steps + 1)[:, None]
        return past[-1] + k * (past[-1] - past[-2])


@register("lin_pred")
class LinearToGoal(Predictor):
    """A straight line from the current state to the goal, reached at the last step.

    s_{t+k} = s_t + (k / D) (goal - s_t) on the goal coordinates; other coordinates stay (arm:
    shoulder and elbow). In joint-angle space the wrist follows the straight line, tracked by weighted
    damped least squares through the model's wrist Jacobian (arm joints first, trunk and pelvis where needed).
    """

    uses_goal = True
    damping = 1e-4  # m^2, damped least squares regulariser
    iterations = 20  # per step, each warm-started from the previous step
    trunk_cost = 25.0  # weight of trunk/pelvis motion relative to arm joint motion (rad^2 or m^2 alike)

    def _predict(self, past: np.ndarray, steps: int, goal: np.ndarray | None) -> np.ndarray:
        assert goal is not None
        frac = (np.arange(1, steps + 1) / steps)[:, None]
        sl = goal_slice(self.representation, past.shape[1])
        if sl is not None:
            if goal.size != sl.stop - sl.start:
                raise InputError(f"goal has {goal.size} values; {self.representation} needs {sl.stop - sl.start}")
            out = np.repeat(past[-1:], steps, axis=0)
            out[:, sl] = past[-1, sl] + frac * (goal - past[-1, sl])
            return out
        return self._track_wrist(past[-1], goal, frac)

    def _track_wrist(self, q0: np.ndarray, goal: np.ndarray, frac: np.ndarray) -> np.ndarray:
        if goal.size != 3:
            raise InputError(f"a joint-angle goal is a wrist position (3,), got {goal.size} values")
        model = default_model()
        # weighted damped least squares over every joint but the segment lengths: the arm moves first,
        # the trunk and pelvis (TRUNK_COST times dearer) only where the arm alone cannot follow the line,
        # e.g. when the person steps towards the shelf
        free = np.ones(model.nq, dtype=bool)
        free[list(model.length_indices)] = False
        w_inv = np.where(arm_joint_mask(model), 1.0, 1.0 / self.trunk_cost)[free]
        start = model.frame_position("wrist", q0)
        q = q0.copy()
        out = np.empty((len(frac), q0.size))
        for k, f in enumerate(frac[:, 0]):
            target = start + f * (goal - start)
            for _ in range(self.iterations):
                err = target - model.frame_position("wrist", q)
                if np.linalg.norm(err) < 1e-7:
                    break
                J = model.frame_jacobian("wrist", q)[:, free]
                JW = J * w_inv
                dq = JW.T @ np.linalg.solve(JW @ J.T + self.damping * np.eye(3), err)
                q[free] = np.clip(q[free] + dq, model.lower[free], model.upper[free])
            out[k] = q
        return out


def arm_joint_mask(model: Any) -> np.ndarray:
    """(nq,) bool: the right-arm joint angles (clavicle, shoulder, elbow, forearm), not trunk or lengths."""
    keys = ("clav", "shoulder", "elbow", "pronat", "forearm_rot")
    mask = np.array(
        [any(k in n for k in keys) and "length" not in n for n in model.joint_names], dtype=bool
    )
    if not mask.any():
        raise InputError(f"no arm joints found among {model.joint_names}")
    return mask


@register("gp_multistep")
class GPMultistep(Predictor):
    """The GP dynamics rolled out with its mean (eq. 4).

    Args:
        gp_representation: ``"absolute"`` (the paper), ``"relative"`` (see GPDynamics) or ``"auto"``
            (default): absolute for the 1-D ``state`` data, relative for mocap representations
            (benchmarks/representation_choice.py): on the paper's synthetic data relative rollouts drift
            (they cannot know the level the splines live at); on reaches relative wins in 5 of 6 cases
            (HDM05 joint angles: wrist 0.079 vs 0.186 m; the exception, synthetic-reaches wrist, 0.027 vs
            0.023 m), since relative windows generalise across where the arm is.
        max_windows: training windows drawn from the trajectories.
        seed: window draw seed. Other keyword arguments go to :class:`GPDynamics`.
    """

    needs_fit = True

    def __init__(
        self,
        representation: str = "state",
        history: int = 10,
        gp_representation: str = "auto",
        max_windows: int = 1000,
        seed: int = 0,
        **dynamics_options: Any,
    ) -> None:
        super().__init__(representation, history)
        from humanpred.dynamics.gp import GPDynamics

        if gp_representation == "auto":
            gp_representation = "absolute" if representation == "state" else "relative"

        self.dynamics = GPDynamics(
            history=history,
            representation=gp_representation,
            max_windows=max_windows,
            seed=seed,
            **dynamics_options,
        )

    def _fit(self, trajectories: list[np.ndarray]) -> None:
        self.dynamics.fit(trajectories)

    def _predict(self, past: np.ndarray, steps: int, goal: np.ndarray | None) -> np.ndarray:
        return self.dynamics.rollout(past, steps)[0]

    def predict_batch(
        self, pasts: np.ndarray, steps: int, goals: np.ndarray | None = None
    ) -> np.ndarray:
        """All windows rolled out together (one kernel evaluation per step for the whole batch)."""
        if self.dim_ is None:
            raise NotFittedError(f"{self.name} is not fitted; call fit(trajectories) first")
        return self.dynamics.rollout_batch(np.asarray(pasts, dtype=np.float64), steps)[0]


@register("ja_multistep")
class JointAngleMultistep(GPMultistep):
    """gp_multistep in joint-angle space (the paper's ja_multistep); needs joint-angle data."""

    def __init__(self, representation: str = "joint_angles", history: int = 10, **options: Any) -> None:
        if representation != "joint_angles":
            raise InputError(f"ja_multistep works on joint_angles data, not {representation!r}")
        super().__init__(representation, history, **options)


@register("lstm")
class LSTMPredictor(Predictor):
    """The paper's LSTM baseline: a one-layer LSTM next-state model rolled out like gp_multistep.

    Needs the ``lstm`` extra (torch). Keyword arguments go to :class:`humanpred.dynamics.LSTMDynamics`.
    """

    needs_fit = True

    def __init__(self, representation: str = "state", history: int = 10, **lstm_options: Any) -> None:
        super().__init__(representation, history)
        from humanpred.dynamics.lstm import LSTMDynamics

        self.model = LSTMDynamics(history=history, **lstm_options)

    def _fit(self, trajectories: list[np.ndarray]) -> None:
        self.model.fit(trajectories)

    def _predict(self, past: np.ndarray, steps: int, goal: np.ndarray | None) -> np.ndarray:
        return self.model.rollout(past, steps)


def from_dynamics(name: str, dynamics: Any, representation: str = "state", **options: Any) -> Predictor:
    """A predictor that uses an already fitted :class:`GPDynamics` (e.g. loaded from a model file).

    Analytic baselines ignore ``dynamics`` apart from its dimension and history.
    """
    pred = get(name, representation=representation, history=dynamics.history, **options)
    if hasattr(pred, "dynamics"):
        pred.dynamics = dynamics
    pred.dim_ = dynamics.dim_
    return pred


class _TrajOptMixin:
    """Shared by gp_trajopt and ja_trajopt: eq. (5) solved by SLSQP from the gp_multistep rollout."""

    uses_goal = True
    last_result_: Any = None

    def _trajopt_init(
        self,
        gamma: float | None,
        max_iter: int,
        tol: float,
        constraint_tol: float,
        metric: str,
        jerk_weight: float,
        obstacles: dict[str, Any] | None,
    ) -> None:
        from humanpred.trajopt.core import DEFAULT_GAMMA, METRICS

        if metric not in METRICS:
            raise UnknownNameError("metric", metric, METRICS)
        self.gamma = DEFAULT_GAMMA if gamma is None else float(gamma)
        if not (np.isfinite(self.gamma) and self.gamma >= 0):
            raise InputError(f"gamma must be finite and >= 0, got {gamma}")
        self.max_iter, self.tol, self.constraint_tol = int(max_iter), float(tol), float(constraint_tol)
        self.metric, self.jerk_weight = metric, float(jerk_weight)
        self.obstacles = dict(obstacles) if obstacles else None
        self.last_result_ = None

    def _terms(self, model: Any) -> list[Any]:
        from humanpred.trajopt.core import Jerk, SphereObstacles, frame_coords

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

    def _solve(self, past: np.ndarray, steps: int, goal_term: Any, model: Any) -> np.ndarray:
        from humanpred.trajopt.core import TrajOptProblem, solve

        problem = TrajOptProblem(
            self.dynamics, past, steps, gamma=self.gamma, goal=goal_term, terms=self._terms(model),
            metric=self.metric,
        )
        self.last_result_ = solve(problem, max_iter=self.max_iter, tol=self.tol, constraint_tol=self.constraint_tol)
        return self.last_result_.states

    def predict_batch(
        self, pasts: np.ndarray, steps: int, goals: np.ndarray | None = None
    ) -> np.ndarray:
        """One SLSQP solve per window (:attr:`last_result_` holds the last window's result)."""
        if self.dim_ is None:
            raise NotFittedError(f"{self.name} is not fitted; call fit(trajectories) first")
        return Predictor.predict_batch(self, pasts, steps, goals)  # type: ignore[arg-type]


@register("gp_trajopt")
class GPTrajOpt(_TrajOptMixin, GPMultistep):
    """The paper's gp_trajopt: eq. (5) in state space with the goal on the last state's goal coordinates
    (the whole state for the 1-D data, the wrist for ``wrist`` and ``arm``; shoulder and elbow free).

    Args:
        gamma: variance weight of eq. (5) (default :data:`humanpred.trajopt.DEFAULT_GAMMA`).
        max_iter, tol, constraint_tol: SLSQP iterations, its ftol, the accepted constraint violation.
        metric: ``"normalized"`` (residuals in the GP's output units) or ``"state"``.
        jerk_weight: weight of the optional squared-jerk term (0: off).
        obstacles: optional {"centers": (n, 3), "radii": (n,), "frames": (...)} spheres the wrist and elbow
            avoid (needs ``wrist`` or ``arm`` data).
        Other keyword arguments as for gp_multistep. ``last_result_`` is the TrajOptResult of the last call;
        when a solve fails, the prediction is SLSQP's last iterate (or the rollout for an unreachable goal).
    """

    def __init__(
        self,
        representation: str = "state",
        history: int = 10,
        gamma: float | None = None,
        max_iter: int = 200,
        tol: float = 1e-6,
        constraint_tol: float = 1e-6,
        metric: str = "normalized",
        jerk_weight: float = 0.0,
        obstacles: dict[str, Any] | None = None,
        **options: Any,
    ) -> None:
        if representation == "joint_angles":
            raise InputError("gp_trajopt works in state space; use ja_trajopt for joint_angles data")
        super().__init__(representation, history, **options)
        self._trajopt_init(gamma, max_iter, tol, constraint_tol, metric, jerk_weight, obstacles)

    def _predict(self, past: np.ndarray, steps: int, goal: np.ndarray | None) -> np.ndarray:
        from humanpred.trajopt.core import state_goal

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
        max_iter: int = 200,
        tol: float = 1e-6,
        constraint_tol: float = 1e-6,
        metric: str = "normalized",
        jerk_weight: float = 0.0,
        obstacles: dict[str, Any] | None = None,
        model: Any = None,
        **options: Any,
    ) -> None:
        if representation != "joint_angles":
            raise InputError(f"ja_trajopt works on joint_angles data, not {representation!r}; use gp_trajopt")
        super().__init__(representation, history, **options)
        self._trajopt_init(gamma, max_iter, tol, constraint_tol, metric, jerk_weight, obstacles)
        self.model = model

    def _predict(self, past: np.ndarray, steps: int, goal: np.ndarray | None) -> np.ndarray:
        from humanpred.trajopt.core import WristGoal

        assert goal is not None
        if goal.size != 3:
            raise InputError(f"a joint-angle goal is a wrist position (3,), got {goal.size} values")
        model = self.model or default_model()
        return self._solve(past, steps, WristGoal(goal, model), model)
