"""The plug-in points of the dynamics layer: what predictors, online prediction, the viewer and trajectory
optimisation may rely on, so that a new model (another GP, a network) plugs in without touching them.

- :class:`Dynamics`: a next-state model over windows of the last T states, rolled out with eq. (4).
  Implemented by :class:`~humanpred.dynamics.GPDynamics` and :class:`~humanpred.dynamics.LSTMDynamics`
  (which has no variance: ``None``).
- :class:`DifferentiableDynamics`: adds what trajectory optimisation (eq. 5) needs: the output scale of the
  residual metric, the mean and variance with their gradients w.r.t. the window, and sampled rollouts.
  Implemented by GPDynamics (with either GP).
- :func:`goal_informed`: the dynamics a goal-informed prediction uses (eq. 5's mean; the goal posterior's
  costs): the model's own ``goal_informed()`` where it has one, else the model itself.

Shapes: windows (B, T, d), trajectories (n_frames, d), states in state units (metres, radians).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Dynamics(Protocol):
    """A fitted (or fittable) next-state model s_{t+1} = f(s_{t-T+1..t}).

    Attributes:
        history: T, the number of past states in a window.
        dim_: d, the state dimension (None before ``fit``).
    """

    history: int
    dim_: int | None

    @property
    def is_fitted(self) -> bool:
        """True once ``fit`` has run (or the model was loaded)."""
        ...

    def fit(self, trajectories: Sequence[np.ndarray]) -> Dynamics:
        """Learn from (n_frames_i, d) trajectories; returns self."""
        ...

    def predict_next(self, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """windows (B, T, d) -> next-state mean (B, d) and variance (B,) (None where the model has none)."""
        ...

    def rollout(self, past: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray | None]:
        """past (T', d), T' >= T -> mean (steps, d) and per-step variance (steps,) or None (eq. 4)."""
        ...

    def rollout_batch(self, pasts: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray | None]:
        """pasts (B, T', d) -> mean (B, steps, d) and variance (B, steps) or None."""
        ...

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the model atomically (npz + JSON header, no pickle); returns the path."""
        ...


@runtime_checkable
class DifferentiableDynamics(Dynamics, Protocol):
    """A Dynamics whose mean and variance are differentiable in the window (what eq. (5) needs).

    Attributes:
        out_scale_: (d,) output scale in state units per normalised unit: the residual metric of eq. (5)
            divides by it, and a variance v (normalised units) is ``v * out_scale_**2`` in state units.
    """

    out_scale_: np.ndarray

    def predict_next_with_gradients(
        self, windows: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """windows (B, T, d) -> mean (B, d), var (B,), dmean (B, d, T, d), dvar (B, T, d)."""
        ...

    def sample(self, past: np.ndarray, steps: int, n: int, seed: int = 0) -> np.ndarray:
        """n sampled rollouts (eq. 4 with each next state drawn from its predictive): (n, steps, d)."""
        ...


def goal_informed(dynamics: Dynamics) -> Dynamics:
    """The dynamics whose mean eq. (5) should follow: ``dynamics.goal_informed()`` where the model defines it
    (a calibrated :class:`~humanpred.dynamics.GPDynamics` gives a view with its full GP residual, see
    :meth:`~humanpred.dynamics.GPDynamics.goal_informed`), else ``dynamics`` unchanged."""
    view = getattr(dynamics, "goal_informed", None)
    return view() if callable(view) else dynamics
