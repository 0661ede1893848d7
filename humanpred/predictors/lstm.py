"""The paper's LSTM baseline as a predictor."""

from __future__ import annotations

from typing import Any

import numpy as np

from humanpred.errors import NotFittedError
from humanpred.predictors.base import Predictor, register


@register("lstm")
class LSTMPredictor(Predictor):
    """The paper's LSTM baseline: a one-layer LSTM next-state model rolled out like gp_multistep.

    Needs the ``lstm`` extra (torch). Keyword arguments go to :class:`humanpred.dynamics.LSTMDynamics`.
    """

    needs_fit = True
    forwards_options_to = "humanpred.dynamics.lstm:LSTMDynamics"

    def __init__(self, representation: str = "state", history: int = 10, **lstm_options: Any) -> None:
        super().__init__(representation, history)
        from humanpred.dynamics.lstm import LSTMDynamics

        self.model = LSTMDynamics(history=history, **lstm_options)

    def _fit(self, trajectories: list[np.ndarray]) -> None:
        self.model.fit(trajectories)

    def _predict(self, past: np.ndarray, steps: int, goal: np.ndarray | None) -> np.ndarray:
        return self.model.rollout(past, steps)[0]

    def predict_batch(
        self, pasts: np.ndarray, steps: int, goals: np.ndarray | None = None
    ) -> np.ndarray:
        """All windows rolled out together by the network: pasts (B, T', d) -> (B, steps, d)."""
        if self.dim_ is None:
            raise NotFittedError(f"{self.name} is not fitted; call fit(trajectories) first")
        return self.model.rollout_batch(np.asarray(pasts, dtype=np.float64), steps)[0]
