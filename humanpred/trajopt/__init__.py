"""Trajectory optimisation of eq. (5): the problem, its cost and constraint terms, the solvers."""

from __future__ import annotations

from humanpred.trajopt.core import (  # noqa: F401
    CONSTANT_SD,
    DEFAULT_GAMMA,
    DEFAULT_REGULARIZATION,
    METRICS,
    TrajOptProblem,
    TrajOptResult,
    blend_to_goal,
    solve,
)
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
    "CONSTANT_SD",
    "DEFAULT_GAMMA",
    "DEFAULT_REGULARIZATION",
    "Jerk",
    "METRICS",
    "REACH_MARGIN_M",
    "SphereObstacles",
    "StateGoal",
    "TrajOptProblem",
    "TrajOptResult",
    "WristGoal",
    "blend_to_goal",
    "frame_coords",
    "solve",
    "state_goal",
]
