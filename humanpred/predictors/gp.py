"""The GP dynamics rolled out (gp_multistep, ja_multistep), and predictors around an already fitted model."""

from __future__ import annotations

from typing import Any

import numpy as np

from humanpred.errors import InputError, NotFittedError
from humanpred.predictors.base import PredictionResult, Predictor, get, register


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
    uses_gp = True
    forwards_options_to = "humanpred.dynamics.gp:GPDynamics"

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

    def _predict_result(self, past: np.ndarray, steps: int, goal: np.ndarray | None) -> PredictionResult:
        mean, var = self.dynamics.rollout(past, steps)
        return PredictionResult(states=mean, variance=var)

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


def from_dynamics(name: str, dynamics: Any, representation: str = "state", **options: Any) -> Predictor:
    """A predictor that uses an already fitted :class:`GPDynamics` (e.g. loaded from a model file).

    Analytic baselines ignore ``dynamics`` apart from its dimension and history.
    """
    pred = get(name, representation=representation, history=dynamics.history, **options)
    if hasattr(pred, "dynamics"):
        pred.dynamics = dynamics
    pred.dim_ = dynamics.dim_
    return pred
