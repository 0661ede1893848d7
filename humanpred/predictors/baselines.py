"""The analytic baselines: zero velocity, constant velocity (vel_pred), a straight line to the goal (lin_pred)."""

from __future__ import annotations

from typing import Any

import numpy as np

from humanpred.errors import InputError
from humanpred.kinematics.tracking import track_positions
from humanpred.predictors.base import Predictor, register
from humanpred.representation import default_model, goal_slice


@register("zero_vel")
class ZeroVelocity(Predictor):
    """Repeat the last observed state (the field's standard baseline)."""

    def _predict(self, past: np.ndarray, steps: int, goal: np.ndarray | None) -> np.ndarray:
        return np.repeat(past[-1:], steps, axis=0)


@register("vel_pred")
class ConstantVelocity(Predictor):
    """Continue with the velocity of the last step: s_{t+k} = s_t + k (s_t - s_{t-1})."""

    def _predict(self, past: np.ndarray, steps: int, goal: np.ndarray | None) -> np.ndarray:
        k = np.arange(1, steps + 1)[:, None]
        return past[-1] + k * (past[-1] - past[-2])


@register("lin_pred")
class LinearToGoal(Predictor):
    """A straight line from the current state to the goal, reached at the last step.

    s_{t+k} = s_t + (k / D) (goal - s_t) on the goal coordinates; other coordinates stay (arm:
    shoulder and elbow). In joint-angle space the wrist follows the straight line, tracked by weighted
    damped least squares through the model's wrist Jacobian (arm joints first, trunk and pelvis where needed).
    """

    uses_goal = True
    damping = 1e-4  # m^2, damped least squares regulariser
    iterations = 20  # per step, each warm-started from the previous step
    trunk_cost = 25.0  # weight of trunk/pelvis motion relative to arm joint motion (rad^2 or m^2 alike)

    def _predict(self, past: np.ndarray, steps: int, goal: np.ndarray | None) -> np.ndarray:
        assert goal is not None
        frac = (np.arange(1, steps + 1) / steps)[:, None]
        sl = goal_slice(self.representation, past.shape[1])
        if sl is not None:
            if goal.size != sl.stop - sl.start:
                raise InputError(f"goal has {goal.size} values; {self.representation} needs {sl.stop - sl.start}")
            out = np.repeat(past[-1:], steps, axis=0)
            out[:, sl] = past[-1, sl] + frac * (goal - past[-1, sl])
            return out
        return self._track_wrist(past[-1], goal, frac)

    def _track_wrist(self, q0: np.ndarray, goal: np.ndarray, frac: np.ndarray) -> np.ndarray:
        if goal.size != 3:
            raise InputError(f"a joint-angle goal is a wrist position (3,), got {goal.size} values")
        model = default_model()
        # weighted damped least squares over every joint but the segment lengths: the arm moves first,
        # the trunk and pelvis (TRUNK_COST times dearer) only where the arm alone cannot follow the line,
        # e.g. when the person steps towards the shelf
        free = np.ones(model.nq, dtype=bool)
        free[list(model.length_indices)] = False
        damping = self.damping * np.where(arm_joint_mask(model), 1.0, self.trunk_cost)[free]
        start = model.frame_position("wrist", q0)
        targets = start + frac * (goal - start)
        return track_positions(model, "wrist", targets, q0, free, damping, iterations=self.iterations, tol=1e-7)


def arm_joint_mask(model: Any) -> np.ndarray:
    """(nq,) bool: the right-arm joint angles (clavicle, shoulder, elbow, forearm), not trunk or lengths."""
    keys = ("clav", "shoulder", "elbow", "pronat", "forearm_rot")
    mask = np.array(
        [any(k in n for k in keys) and "length" not in n for n in model.joint_names], dtype=bool
    )
    if not mask.any():
        raise InputError(f"no arm joints found among {model.joint_names}")
    return mask
