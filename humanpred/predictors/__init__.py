"""One Predictor interface for every method; ``get(name, **options)``."""

from __future__ import annotations

from humanpred.predictors.core import (  # noqa: F401
    ConstantVelocity,
    GPMultistep,
    GPTrajOpt,
    JointAngleMultistep,
    JointAngleTrajOpt,
    LinearToGoal,
    LSTMPredictor,
    Predictor,
    ZeroVelocity,
    arm_joint_mask,
    available,
    from_dynamics,
    get,
    register,
)

__all__ = [
    "ConstantVelocity",
    "GPMultistep",
    "GPTrajOpt",
    "JointAngleMultistep",
    "JointAngleTrajOpt",
    "LSTMPredictor",
    "LinearToGoal",
    "Predictor",
    "ZeroVelocity",
    "arm_joint_mask",
    "available",
    "from_dynamics",
    "get",
    "register",
]
