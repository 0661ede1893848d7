"""Dynamics models over windows of past states: the GP dynamics and the LSTM baseline."""

from __future__ import annotations

from humanpred.dynamics.base import DifferentiableDynamics, Dynamics  # noqa: F401
from humanpred.dynamics.gp import (  # noqa: F401
    DYNAMICS_FORMAT,
    DYNAMICS_FORMAT_VERSION,
    STATE_REPRESENTATIONS,
    GPDynamics,
)
from humanpred.dynamics.lstm import (  # noqa: F401
    LSTM_FORMAT,
    LSTM_FORMAT_VERSION,
    LSTM_REPRESENTATIONS,
    STD_FLOOR,
    LSTMDynamics,
)

__all__ = [
    "DifferentiableDynamics",
    "Dynamics",
    "DYNAMICS_FORMAT",
    "DYNAMICS_FORMAT_VERSION",
    "GPDynamics",
    "LSTMDynamics",
    "LSTM_FORMAT",
    "LSTM_FORMAT_VERSION",
    "LSTM_REPRESENTATIONS",
    "STATE_REPRESENTATIONS",
    "STD_FLOOR",
]
