"""Earlier module of trajectory optimisation, kept as a face: the problem is in :mod:`~humanpred.trajopt.problem`,
the terms in :mod:`~humanpred.trajopt.terms`, the solvers in :mod:`~humanpred.trajopt.solve`."""

from __future__ import annotations

from humanpred.trajopt.problem import (  # noqa: F401
    CONSTANT_SD,
    DEFAULT_GAMMA,
    DEFAULT_REGULARIZATION,
    METRICS,
    TrajOptProblem,
)
from humanpred.trajopt.result import TrajOptResult  # noqa: F401
from humanpred.trajopt.solve import blend_to_goal, solve  # noqa: F401
from humanpred.trajopt.terms import (  # noqa: F401
    REACH_MARGIN_M,
    Jerk,
    SphereObstacles,
    StateGoal,
    WristGoal,
    frame_coords,
    state_goal,
)

__all__ = [
    "TrajOptProblem", "TrajOptResult", "solve", "blend_to_goal", "StateGoal", "WristGoal", "Jerk",
    "SphereObstacles", "frame_coords", "state_goal", "DEFAULT_GAMMA", "METRICS",
]
