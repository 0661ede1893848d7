"""One interface for every prediction method: ``get(name, **options)``, then fit and predict.

Every predictor has ``.fit(trajectories)`` (a list of (n_frames, d) arrays),
``.predict(past (T', d), steps, goal=None) -> (steps, d)`` and ``.predict_result(...)`` -> a
:class:`PredictionResult` (states, variance, solver result, timings). ``goal`` is the target of the
constrained coordinates: the full state for the 1-D data, the wrist position (3,) otherwise (see
:mod:`humanpred.representation`). Methods that use it (``uses_goal``) raise when it is missing.

What a method does is told by class attributes, read by the experiment runner (never by name):
``uses_goal``, ``needs_fit``, ``uses_gp`` (fits a GPDynamics in ``.dynamics`` from ``max_windows`` / ``seed``;
methods with equal GP settings can share one fit) and ``solves_per_window`` (one optimisation per window:
slow, worth sending to worker processes).
"""

from __future__ import annotations

import importlib
import inspect
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from humanpred._validation import as_float_array, check_finite_vector
from humanpred.data.windows import check_trajectories
from humanpred.errors import InputError, NotFittedError, UnknownNameError
from humanpred.representation import check_representation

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


def get_class(name: str) -> type[Predictor]:
    """The class registered under ``name`` (its class attributes tell what the method does)."""
    if name not in _REGISTRY:
        raise UnknownNameError("method", name, available())
    return _REGISTRY[name]


def get(name: str, **options: Any) -> Predictor:
    """A new, unfitted predictor by method name (``available()`` lists them).

    Raises:
        UnknownNameError: ``name`` is not a method.
        InputError: an option the method does not take; the message lists the ones it does.
    """
    cls = get_class(name)
    valid = cls.option_names()
    if valid is not None:
        unknown = sorted(set(options) - set(valid))
        if unknown:
            raise InputError(
                f"method {name!r} takes no option {', '.join(map(repr, unknown))}; valid options: "
                f"{', '.join(sorted(valid))}"
            )
    return cls(**options)


def _named_parameters(func: Callable[..., Any]) -> tuple[set[str], bool]:
    """(keyword-passable parameter names, whether it also takes **kwargs) of a function or class."""
    params = inspect.signature(func).parameters.values()
    names = {p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)} - {"self"}
    return names, any(p.kind is p.VAR_KEYWORD for p in params)


@dataclass(frozen=True)
class PredictionResult:
    """What :meth:`Predictor.predict_result` returns.

    Attributes:
        states: (steps, d) predicted states (what :meth:`Predictor.predict` returns).
        variance: (steps,) predictive variance of each step (eq. 3, in the GP's normalised output units), or
            None for methods without one (the analytic baselines, the LSTM, trajectory optimisation).
        solver: the :class:`humanpred.trajopt.TrajOptResult` of methods that solve eq. (5), else None.
        timings: seconds by stage; ``"predict_s"`` is the whole call.
        warm_started: the prediction re-planned an earlier one (:class:`humanpred.predictors.trajopt.Replanner`:
            its solve started from the last solution shifted in time), not solved cold.
    """

    states: np.ndarray
    variance: np.ndarray | None = None
    solver: Any = None
    timings: dict[str, float] = field(default_factory=dict)
    warm_started: bool = False


class Predictor:
    """Base class. Subclasses set the behaviour attributes below and implement ``_predict`` (states only) or
    ``_predict_result`` (a :class:`PredictionResult` with variance, solver result, timings).

    Args:
        representation: the data representation (``state``, ``wrist``, ``arm``, ``joint_angles``).
        history: T, the past states a method looks at (the last T rows of ``past``).
    """

    name: ClassVar[str] = "base"
    #: the method needs ``goal`` (lin_pred, ``*_trajopt``)
    uses_goal: ClassVar[bool] = False
    #: the method learns from data (``fit`` is required before ``predict``)
    needs_fit: ClassVar[bool] = False
    #: the method fits a GPDynamics (``.dynamics``) and takes ``max_windows``, ``seed``, ``gp_options``
    uses_gp: ClassVar[bool] = False
    #: each window is one optimisation (seconds each): the runner sends each window to the workers
    solves_per_window: ClassVar[bool] = False
    #: "module:Class" receiving the ``**options`` the constructor does not name (for :meth:`option_names`)
    forwards_options_to: ClassVar[str | None] = None

    def __init__(self, representation: str = "state", history: int = 10) -> None:
        self.representation = check_representation(representation)
        if history < 2:
            raise InputError(f"history must be >= 2 (velocities need two states), got {history}")
        self.history = int(history)
        self.dim_: int | None = None

    @classmethod
    def option_names(cls) -> set[str] | None:
        """The keyword options :func:`get` accepts for this class: its constructor's parameters, those of the
        constructors its ``**options`` reach (the next class in the MRO, or ``forwards_options_to``), or None
        when the chain ends in an unchecked ``**kwargs``."""
        names: set[str] = set()
        for klass in cls.__mro__:
            if "__init__" not in klass.__dict__:
                continue
            if klass is object:
                return None
            own, more = _named_parameters(klass.__dict__["__init__"])
            names |= own
            if not more:
                return names
            target = klass.__dict__.get("forwards_options_to")
            if target:
                module, _, attr = target.partition(":")
                own, more = _named_parameters(getattr(importlib.import_module(module), attr))
                return None if more else names | own
        return None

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
        return self.predict_result(past, steps, goal).states

    def predict_result(self, past: np.ndarray, steps: int, goal: np.ndarray | None = None) -> PredictionResult:
        """:meth:`predict` with what else the method knows: variance, solver result, timings (seconds)."""
        t0 = time.perf_counter()
        past, steps, goal = self.checked_inputs(past, steps, goal)
        result = self._predict_result(past, steps, goal)
        result.timings["predict_s"] = time.perf_counter() - t0
        return result

    def checked_inputs(self, past: np.ndarray, steps: int, goal: np.ndarray | None
                       ) -> tuple[np.ndarray, int, np.ndarray | None]:
        """(the last ``history`` rows of past (history, d), steps, goal (g,) or None), checked as
        :meth:`predict_result` takes them; InputError / NotFittedError otherwise."""
        past = self._check_past(past)
        if int(steps) != steps or steps < 1:
            raise InputError(f"steps must be a positive integer, got {steps!r}")
        if self.uses_goal:
            if goal is None:
                raise InputError(f"method {self.name!r} needs a goal (the target wrist position or state)")
            goal = check_finite_vector("goal", goal, fix="give a finite target position")
        return past, int(steps), goal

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

    def _predict_result(self, past: np.ndarray, steps: int, goal: np.ndarray | None) -> PredictionResult:
        """The hook subclasses with more than states implement; checked (history, d) ``past``, goal or None."""
        return PredictionResult(states=self._predict(past, steps, goal))

    def _predict(self, past: np.ndarray, steps: int, goal: np.ndarray | None) -> np.ndarray:
        """The hook of methods that give only states: (steps, d)."""
        raise NotImplementedError

    def _check_past(self, past: np.ndarray) -> np.ndarray:
        if self.needs_fit and self.dim_ is None:
            raise NotFittedError(f"{self.name} is not fitted; call fit(trajectories) first")
        d = self.dim_ if self.dim_ is not None else "d"
        want = f"(T', {d}) with T' >= {self.history}"
        p = as_float_array("past", past, 2, want)
        if p.shape[0] < self.history or (self.dim_ is not None and p.shape[1] != self.dim_):
            raise InputError(f"past has shape {p.shape}; expected {want}")
        return p[-self.history :]
