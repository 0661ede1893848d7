"""Dynamics models over windows of past states: the GP dynamics and the LSTM baseline."""

from __future__ import annotations

from humanpred.dynamics.base import DifferentiableDynamics, Dynamics, goal_informed
from humanpred.dynamics.calibration_value import Calibration
from humanpred.dynamics.encoding import WINDOW_ENCODINGS, WindowEncoding, resolve_window_encoding
from humanpred.dynamics.gp import GP_KINDS, GPDynamics
from humanpred.dynamics.gp_file import DYNAMICS_FORMAT, DYNAMICS_FORMAT_VERSION
from humanpred.dynamics.lstm import LSTM_FORMAT, LSTM_FORMAT_VERSION, STD_FLOOR, LSTMDynamics
from humanpred.dynamics.means import PRIOR_MEANS

__all__ = [
    "Calibration",
    "DifferentiableDynamics",
    "Dynamics",
    "DYNAMICS_FORMAT",
    "DYNAMICS_FORMAT_VERSION",
    "GPDynamics",
    "GP_KINDS",
    "LSTMDynamics",
    "LSTM_FORMAT",
    "LSTM_FORMAT_VERSION",
    "PRIOR_MEANS",
    "STD_FLOOR",
    "WINDOW_ENCODINGS",
    "WindowEncoding",
    "goal_informed",
    "resolve_window_encoding",
]
