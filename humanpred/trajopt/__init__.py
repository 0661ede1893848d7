"""Trajectory optimisation of eq. (5): the problem (immutable), its cost and constraint terms, the solvers
(structured SQP by default, SLSQP as in the paper) and their options (:class:`SQP`, :class:`SLSQP`)."""

from __future__ import annotations

from humanpred.trajopt.options import SLSQP, SQP, SolverOptions  # noqa: F401
from humanpred.trajopt.problem import (  # noqa: F401
    CONSTANT_SD,
    DEFAULT_GAMMA,
    DEFAULT_REGULARIZATION,
    METRICS,
    TrajOptProblem,
)
from humanpred.trajopt.result import SQPMemory, TrajOptResult  # noqa: F401
from humanpred.trajopt.solve import SOLVERS, blend_to_goal, solve  # noqa: F401
from humanpred.trajopt.terms import (  # noqa: F401
    REACH_MARGIN_M,
    ConstraintTerm,
    CoordinateBlocks,
    CostTerm,
    CurvatureBlocks,
    DynamicsTerm,
    EqualityConstraint,
    GoalConstraint,
    GPMean,
    GPVariance,
    InequalityConstraint,
    Jerk,
    SphereObstacles,
    StateGoal,
    WristGoal,
    frame_coords,
    state_goal,
)
from humanpred.trajopt.warm import WarmStart, shift_memory, shifted_states, warm_start  # noqa: F401

__all__ = [
    "CONSTANT_SD",
    "ConstraintTerm",
    "CoordinateBlocks",
    "CostTerm",
    "CurvatureBlocks",
    "DEFAULT_GAMMA",
    "DEFAULT_REGULARIZATION",
    "DynamicsTerm",
    "EqualityConstraint",
    "GPMean",
    "GPVariance",
    "GoalConstraint",
    "InequalityConstraint",
    "Jerk",
    "METRICS",
    "REACH_MARGIN_M",
    "SLSQP",
    "SOLVERS",
    "SQP",
    "SQPMemory",
    "SolverOptions",
    "SphereObstacles",
    "StateGoal",
    "TrajOptProblem",
    "TrajOptResult",
    "WarmStart",
    "WristGoal",
    "blend_to_goal",
    "frame_coords",
    "solve",
    "shift_memory",
    "shifted_states",
    "state_goal",
    "warm_start",
]
