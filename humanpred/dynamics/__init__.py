"""Dynamics models over windows of past states: the GP dynamics and the LSTM baseline."""

from __future__ import annotations

from humanpred.dynamics.base import DifferentiableDynamics, Dynamics, goal_informed  # noqa: F401
from humanpred.dynamics.encoding import WINDOW_ENCODINGS, WindowEncoding, resolve_window_encoding  # noqa: F401
from humanpred.dynamics.gp import (  # noqa: F401
    DYNAMICS_FORMAT,
    DYNAMICS_FORMAT_VERSION,
    GP_KINDS,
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
from humanpred.dynamics.means import PRIOR_MEANS  # noqa: F401

__all__ = [
    "DifferentiableDynamics",
    "Dynamics",
    "DYNAMICS_FORMAT",
    "DYNAMICS_FORMAT_VERSION",
    "GPDynamics",
    "GP_KINDS",
    "LSTMDynamics",
    "PRIOR_MEANS",
    "WINDOW_ENCODINGS",
    "WindowEncoding",
    "goal_informed",
    "resolve_window_encoding",
    "LSTM_FORMAT",
    "LSTM_FORMAT_VERSION",
    "LSTM_REPRESENTATIONS",
    "STATE_REPRESENTATIONS",
    "STD_FLOOR",
]
