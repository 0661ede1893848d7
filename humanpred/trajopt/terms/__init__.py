"""Terms of the trajectory-optimisation problem: the base classes, the GP mean and variance, goals, smoothness,
obstacles."""

from __future__ import annotations

from humanpred.trajopt.terms.base import (
    ConstraintTerm,
    CoordinateBlocks,
    CostTerm,
    CurvatureBlocks,
    EqualityConstraint,
    InequalityConstraint,
)
from humanpred.trajopt.terms.dynamics import DynamicsTerm, GPMean, GPVariance
from humanpred.trajopt.terms.frames import FramePositions, frame_coords
from humanpred.trajopt.terms.goals import REACH_MARGIN_M, GoalConstraint, StateGoal, WristGoal, state_goal
from humanpred.trajopt.terms.jerk import Jerk
from humanpred.trajopt.terms.obstacles import SphereObstacles

__all__ = [
    "ConstraintTerm", "CoordinateBlocks", "CostTerm", "CurvatureBlocks", "DynamicsTerm", "EqualityConstraint",
    "FramePositions", "GPMean", "GPVariance",
    "GoalConstraint", "InequalityConstraint", "Jerk", "REACH_MARGIN_M", "SphereObstacles", "StateGoal", "WristGoal",
    "frame_coords", "state_goal",
]
