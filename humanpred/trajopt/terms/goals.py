"""Goal constraints on the last predicted state (the h(xi) = 0 of eq. 5).

- :class:`StateGoal`: X[D-1, coords] = target (gp_trajopt: all of the 1-D state, the wrist coordinates 0:3
  of ``wrist``, 6:9 of ``arm``).
- :class:`WristGoal`: FK_wrist(q_{t+D}) = target (ja_trajopt), the Jacobian from
  :meth:`HumanModel.frame_jacobian`.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from humanpred._validation import check_finite_vector
from humanpred.errors import InputError
from humanpred.representation import goal_slice
from humanpred.trajopt.terms.base import EqualityConstraint

if TYPE_CHECKING:
    from humanpred.kinematics.model import HumanModel

__all__ = ["GoalConstraint", "StateGoal", "WristGoal", "state_goal", "REACH_MARGIN_M"]

#: What the shoulder may add to the arm's reach within one horizon (clavicle and a little trunk motion), m.
REACH_MARGIN_M = 0.1


class GoalConstraint(EqualityConstraint):
    """An equality g(X[D-1]) = target on the last predicted state only."""

    target: np.ndarray

    @abstractmethod
    def last_residual(self, x: np.ndarray) -> np.ndarray:
        """x (d,) -> g(x) - target (m,)."""

    @abstractmethod
    def last_jacobian(self, x: np.ndarray) -> np.ndarray:
        """x (d,) -> (m, d) dg/dx."""

    def residual(self, X: np.ndarray) -> np.ndarray:
        return self.last_residual(X[-1])

    def task_positions(self, X: np.ndarray) -> np.ndarray:
        """g(x) of every state: X (D, d) -> (D, m), the constrained quantity along the trajectory (the wrist
        position for a wrist goal, m); the SQP's task tolerance watches it move."""
        return np.stack([self.last_residual(x) for x in np.asarray(X)]) + self.target

    def jacobian(self, X: np.ndarray) -> np.ndarray:
        """(m, D, d), zero but for the last state."""
        Jl = self.last_jacobian(X[-1])
        J = np.zeros((Jl.shape[0],) + X.shape)
        J[:, -1, :] = Jl
        return J

    def constrained_coords(self, d: int) -> np.ndarray:
        """State coordinates the goal sets directly (they must stay decision variables)."""
        return np.zeros(0, dtype=int)

    def unreachable(self, last: np.ndarray, margin: float, free: np.ndarray | None = None) -> str | None:
        """Why the target cannot be reached from the last observed state, or None."""
        return None


class StateGoal(GoalConstraint):
    """Equality constraint on state coordinates of the last predicted state: X[D-1, coords] = target.

    Args:
        target: (g,) goal values, state units.
        coords: the constrained coordinates (a slice or g indices).
        arm_coords: for the ``arm`` representation, (shoulder slice, elbow slice): the up-front reach check
            compares ``|target - shoulder|`` with the segment lengths of the last observed state.
    """

    def __init__(self, target: Any, coords: slice | Sequence[int], arm_coords: tuple[slice, slice] | None = None):
        self.coords = coords
        self.target = check_finite_vector("goal", target)
        self.arm_coords = arm_coords

    def constrained_coords(self, d: int) -> np.ndarray:
        idx = np.arange(d)[self.coords] if isinstance(self.coords, slice) else np.asarray(self.coords, int)
        if idx.size != self.target.size:
            raise InputError(f"goal has {self.target.size} values for {idx.size} constrained coordinates")
        return idx

    def validate(self, d: int) -> None:
        self.constrained_coords(d)

    def last_residual(self, x: np.ndarray) -> np.ndarray:
        return x[self.constrained_coords(x.size)] - self.target

    def last_jacobian(self, x: np.ndarray) -> np.ndarray:
        idx = self.constrained_coords(x.size)
        J = np.zeros((idx.size, x.size))
        J[np.arange(idx.size), idx] = 1.0
        return J

    def unreachable(self, last: np.ndarray, margin: float, free: np.ndarray | None = None) -> str | None:
        if self.arm_coords is None:
            return None
        sh, el = last[self.arm_coords[0]], last[self.arm_coords[1]]
        wr = last[self.constrained_coords(last.size)]
        reach = np.linalg.norm(el - sh) + np.linalg.norm(wr - el)
        dist = float(np.linalg.norm(self.target - sh))
        if dist > reach + margin:
            return (f"goal unreachable: {dist:.3f} m from the shoulder, the arm reaches {reach:.3f} m "
                    f"(+ {margin:.3f} m margin)")
        return None


def state_goal(representation: str, dim: int, target: Any) -> StateGoal:
    """The gp_trajopt goal of a state-space representation (see :func:`goal_slice`)."""
    sl = goal_slice(representation, dim)
    if sl is None:
        raise InputError("joint_angles goals are in task space: use WristGoal (ja_trajopt)")
    arm = (slice(0, 3), slice(3, 6)) if representation == "arm" else None
    goal = StateGoal(target, sl, arm)
    goal.validate(dim)
    return goal


class WristGoal(GoalConstraint):
    """Task-space equality constraint FK_frame(q_{t+D}) = target (3,), metres, reach frame.

    Args:
        target: (3,) wrist position.
        model: the :class:`HumanModel` (default: the bundled one).
        frame: the constrained frame.
    """

    def __init__(self, target: Any, model: HumanModel | None = None, frame: str = "wrist"):
        if model is None:
            from humanpred.representation import default_model

            model = default_model()
        self.model = model
        self.frame = frame
        model.frame_id(frame)
        self.target = check_finite_vector("wrist goal", target, 3)

    def validate(self, d: int) -> None:
        if d != self.model.nq:
            raise InputError(f"a wrist goal needs joint-angle states ({self.model.nq} columns), got {d}")

    def last_residual(self, x: np.ndarray) -> np.ndarray:
        return self.model.frame_position(self.frame, x) - self.target

    def last_jacobian(self, x: np.ndarray) -> np.ndarray:
        return self.model.frame_jacobian(self.frame, x)

    def task_positions(self, X: np.ndarray) -> np.ndarray:
        """The frame's position (D, 3) at every state of X (D, d), m: one batched FK."""
        return self.model.frame_positions(np.asarray(X), (self.frame,))[:, 0]

    def unreachable(self, last: np.ndarray, margin: float, free: np.ndarray | None = None) -> str | None:
        """Why the target cannot be reached from state ``last``, or None.

        With a pelvis translation free (``free`` marks the decision coordinates) the person may lean and
        step, so the test is only against the pelvis bounds: the target must lie within pelvis-to-shoulder
        distance + arm length + margin of the box the pelvis may move in (held translations keep their
        value). Otherwise (pelvis held) the target must lie within arm length + margin of the shoulder.
        """
        lengths = self.model.segment_lengths(last)
        reach = lengths["upper_arm"] + lengths["forearm"]
        pelvis_t = [self.model.joint_index(n) for n in ("pelvis_tx", "pelvis_ty", "pelvis_tz")]
        if free is not None and np.any(free[pelvis_t]):
            movable = free[pelvis_t]  # held translations keep their value
            lo = np.where(movable, self.model.lower[pelvis_t], last[pelvis_t])
            hi = np.where(movable, self.model.upper[pelvis_t], last[pelvis_t])
            p_last = self.model.frame_position("pelvis", last)
            box_lo, box_hi = p_last + (lo - last[pelvis_t]), p_last + (hi - last[pelvis_t])
            outside = float(np.linalg.norm(self.target - np.clip(self.target, box_lo, box_hi)))
            trunk = float(np.linalg.norm(self.model.frame_position("shoulder", last) - p_last))
            if outside > trunk + reach + margin:
                return (f"goal unreachable: {outside:.3f} m beyond where the pelvis may go (joint limits), "
                        f"the trunk and arm reach {trunk + reach:.3f} m (+ {margin:.3f} m margin)")
            return None
        sh = self.model.frame_position("shoulder", last)
        dist = float(np.linalg.norm(self.target - sh))
        if dist > reach + margin:
            return (f"goal unreachable: {dist:.3f} m from the shoulder, the arm reaches {reach:.3f} m "
                    f"(+ {margin:.3f} m margin)")
        return None
