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
