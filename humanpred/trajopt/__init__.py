"""Trajectory optimisation of eq. (5): the problem (immutable), its cost and constraint terms, the solvers
(structured SQP by default, SLSQP as in the paper)."""

from __future__ import annotations

from humanpred.trajopt.problem import (  # noqa: F401
    CONSTANT_SD,
    DEFAULT_GAMMA,
    DEFAULT_REGULARIZATION,
    METRICS,
    TrajOptProblem,
)
from humanpred.trajopt.result import TrajOptResult  # noqa: F401
from humanpred.trajopt.solve import SOLVERS, blend_to_goal, solve  # noqa: F401
from humanpred.trajopt.terms import (  # noqa: F401
    REACH_MARGIN_M,
    ConstraintTerm,
    CoordinateBlocks,
    CostTerm,
    CurvatureBlocks,
    EqualityConstraint,
    GoalConstraint,
    InequalityConstraint,
    Jerk,
    SphereObstacles,
    StateGoal,
    WristGoal,
    frame_coords,
    state_goal,
)

__all__ = [
    "CONSTANT_SD",
    "ConstraintTerm",
    "CoordinateBlocks",
    "CostTerm",
    "CurvatureBlocks",
    "DEFAULT_GAMMA",
    "DEFAULT_REGULARIZATION",
    "EqualityConstraint",
    "GoalConstraint",
    "InequalityConstraint",
    "Jerk",
    "METRICS",
    "REACH_MARGIN_M",
    "SOLVERS",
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
