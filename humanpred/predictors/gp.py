"""The GP dynamics rolled out (gp_multistep, ja_multistep), and predictors around an already fitted model."""

from __future__ import annotations

from typing import Any

import numpy as np

from humanpred.dynamics.presets import HISTORY, MAX_WINDOWS
from humanpred.errors import InputError, NotFittedError
from humanpred.predictors.base import PredictionResult, Predictor, get, register


@register("gp_multistep")
class GPMultistep(Predictor):
    """The GP dynamics rolled out with its mean (eq. 4).

    Args:
        window_encoding: ``"absolute"`` (the paper), ``"relative"`` (see GPDynamics) or ``"auto"``
            (default): absolute for the 1-D ``state`` data, relative for mocap representations
            (:func:`humanpred.dynamics.encoding.resolve_window_encoding`, chosen by
            benchmarks/representation_choice.py, results/representation_choice.json).
        max_windows: training windows drawn from the trajectories.
        seed: window draw seed.
        mean: the GP's prior mean (``"zero"``, ``"constant_velocity"``, ``"linear"``) or ``"auto"`` (default):
            linear for the wrist and arm representations, zero (the paper) for the 1-D ``state`` data and joint
            angles (:func:`humanpred.dynamics.means.resolve_prior_mean`, chosen by benchmarks/generalisation.py).
            Other keyword arguments go to :class:`GPDynamics` (e.g. ``gp``, ``n_inducing``).
    """

    needs_fit = True
    uses_gp = True
    forwards_options_to = "humanpred.dynamics.gp:GPDynamics"

    def __init__(
        self,
        representation: str = "state",
        history: int = HISTORY,
        window_encoding: str = "auto",
        max_windows: int = MAX_WINDOWS,
        seed: int = 0,
        mean: str = "auto",
        **dynamics_options: Any,
    ) -> None:
        super().__init__(representation, history)
        from humanpred.dynamics.encoding import resolve_window_encoding
        from humanpred.dynamics.gp import GPDynamics
        from humanpred.dynamics.means import resolve_prior_mean

        self.dynamics = GPDynamics(
            history=history,
            window_encoding=resolve_window_encoding(window_encoding, representation),
            mean=resolve_prior_mean(mean, representation, history),
            max_windows=max_windows,
            seed=seed,
            **dynamics_options,
        )

    def _fit(self, trajectories: list[np.ndarray]) -> None:
        self.dynamics.fit(trajectories)

    def _predict_result(self, past: np.ndarray, steps: int, goal: np.ndarray | None) -> PredictionResult:
        mean, var = self.dynamics.rollout(past, steps)
        return PredictionResult(states=mean, variance=var)

    def predict_batch(
        self, pasts: np.ndarray, steps: int, goals: np.ndarray | None = None
    ) -> np.ndarray:
        """All windows rolled out together (one kernel evaluation per step for the whole batch)."""
        if self.dim_ is None:
            raise NotFittedError(f"{self.name} is not fitted; call fit(trajectories) first")
        return self.dynamics.rollout_batch(np.asarray(pasts, dtype=np.float64), steps, return_var=False)[0]


@register("ja_multistep")
class JointAngleMultistep(GPMultistep):
    """gp_multistep in joint-angle space (the paper's ja_multistep); needs joint-angle data."""

    def __init__(self, representation: str = "joint_angles", history: int = HISTORY, **options: Any) -> None:
        if representation != "joint_angles":
            raise InputError(f"ja_multistep works on joint_angles data, not {representation!r}")
        super().__init__(representation, history, **options)


def from_dynamics(name: str, dynamics: Any, representation: str = "state", **options: Any) -> Predictor:
    """A predictor that uses an already fitted :class:`GPDynamics` (e.g. loaded from a model file).

    Analytic baselines ignore ``dynamics`` apart from its dimension and history.
    """
    pred = get(name, representation=representation, history=dynamics.history, **options)
    if pred.uses_gp:  # the GP predictors (gp_multistep, the trajopt ones) hold their dynamics as .dynamics
        pred.dynamics = dynamics
    pred.dim_ = dynamics.dim_
    return pred
