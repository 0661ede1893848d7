"""One Predictor interface for every method: ``get(name, **options)``, then ``fit`` and ``predict``.

Modules: :mod:`~humanpred.predictors.base` (the interface and the registry), :mod:`~.baselines` (zero_vel,
vel_pred, lin_pred), :mod:`~.gp` (gp_multistep, ja_multistep), :mod:`~.trajopt` (gp_trajopt, ja_trajopt),
:mod:`~.lstm` (lstm). Importing this package registers them all.
"""

from __future__ import annotations

from humanpred.predictors.base import PredictionResult, Predictor, available, get, get_class, register
from humanpred.predictors.baselines import ConstantVelocity, LinearToGoal, ZeroVelocity, arm_joint_mask
from humanpred.predictors.gp import GPMultistep, JointAngleMultistep, from_dynamics
from humanpred.predictors.lstm import LSTMPredictor
from humanpred.predictors.trajopt import GPTrajOpt, JointAngleTrajOpt, Replanner

__all__ = [
    "ConstantVelocity",
    "GPMultistep",
    "GPTrajOpt",
    "JointAngleMultistep",
    "JointAngleTrajOpt",
    "LSTMPredictor",
    "LinearToGoal",
    "PredictionResult",
    "Predictor",
    "Replanner",
    "ZeroVelocity",
    "arm_joint_mask",
    "available",
    "from_dynamics",
    "get",
    "get_class",
    "register",
]
