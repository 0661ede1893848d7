"""The plug-in points of the dynamics layer: what predictors, online prediction, the viewer and trajectory
optimisation may rely on, so that a new model (another GP, a network) plugs in without touching them.

- :class:`Dynamics`: a next-state model over windows of the last T states, rolled out with eq. (4).
  Implemented by :class:`~humanpred.dynamics.GPDynamics` and :class:`~humanpred.dynamics.LSTMDynamics`
  (which has no variance: ``None``).
- :class:`DifferentiableDynamics`: adds everything trajectory optimisation (eq. 5) and online goal inference
  call: the input and output scales, the mean and variance with their gradients w.r.t. the window (in full,
  the mean's Jacobian alone, or contracted with a cotangent), a model of the variance's curvature, the
  goal-informed view of the model, and sampled rollouts. Implemented by GPDynamics (with either GP).
- :func:`goal_informed`: ``dynamics.goal_informed()``, the model eq. (5) and goal inference follow.

Shapes: windows (B, T, d), trajectories (n_frames, d), states in state units (metres, radians).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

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
    """A Dynamics whose mean and variance are differentiable in the window: everything trajectory optimisation
    (eq. 5) and online goal inference call on a model.

    Attributes:
        out_scale_: (d,) output scale in state units per normalised unit: the residual metric of eq. (5)
            divides by it, and a variance v (normalised units) is ``v * out_scale_**2`` in state units.
        in_scale_: (d,) input scale in state units per normalised unit; a coordinate whose ``in_scale_`` or
            ``out_scale_`` is at the normalisation floor was constant in the training data (eq. 5 holds it).
        extra_: the metadata a model file carries (e.g. ``"representation"``, ``"fps"``); {} for a model fitted
            in memory.
    """

    out_scale_: np.ndarray
    in_scale_: np.ndarray
    extra_: dict[str, Any]

    def predict_next_with_gradients(
        self, windows: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """windows (B, T, d) -> mean (B, d), var (B,), dmean (B, d, T, d) with
        dmean[b, i, t, j] = d mean_i / d window[t, j], and dvar (B, T, d); state units, var normalised."""
        ...

    def predict_next_mean(self, windows: np.ndarray) -> np.ndarray:
        """windows (B, T, d) -> the next-state mean (B, d) of :meth:`predict_next` alone (no variance): the
        rollouts that start eq. (5), one window at a time."""
        ...

    def predict_next_mean_jacobian(self, windows: np.ndarray, dtype: type | str = "auto"
                                   ) -> tuple[np.ndarray, np.ndarray]:
        """windows (B, T, d) -> mean (B, d) and dmean (B, d, T, d) of :meth:`predict_next_with_gradients`
        alone (no variance), for a solver's curvature model; ``dtype`` (np.float32, np.float64 or "auto") is
        the precision of the Jacobian's product."""
        ...

    def predict_next_vjp(self, windows: np.ndarray, cotangent: Callable[[np.ndarray, np.ndarray], np.ndarray]
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """windows (B, T, d) -> mean (B, d), var (B,), sum_i rho[b, i] dmean[b, i] (B, T, d) and dvar (B, T, d),
        with rho = cotangent(mean, var) (B, d): the mean's gradient contracted without forming dmean."""
        ...

    def variance_curvature(self, var: np.ndarray) -> np.ndarray:
        """A PSD model of d^2 var / d window^2 per state coordinate, (B, d, T, T) in state units, from the
        variances var (B,) that :meth:`predict_next` gave for the B windows."""
        ...

    def goal_informed(self) -> DifferentiableDynamics:
        """The model whose mean eq. (5) and goal inference follow (a calibrated GPDynamics: its full GP
        residual); the model itself where the two are the same."""
        ...

    def sample(self, past: np.ndarray, steps: int, n: int, seed: int = 0, noise: bool = False) -> np.ndarray:
        """n sampled rollouts of past (T', d) (eq. 4 with each next state drawn from its predictive, plus the
        observation noise with ``noise``): (n, steps, d); past (B, T', d) gives (B * n, steps, d)."""
        ...


def goal_informed(dynamics: DifferentiableDynamics) -> DifferentiableDynamics:
    """The dynamics whose mean eq. (5) and goal inference follow: ``dynamics.goal_informed()`` (see
    :meth:`DifferentiableDynamics.goal_informed`; a calibrated GPDynamics gives a view with its full GP
    residual)."""
    return dynamics.goal_informed()
