"""Terms of the trajectory-optimisation problem (:mod:`humanpred.trajopt`): goals, smoothness, obstacles.

Every term works on the decision states X (D, d) (the predicted states s_{t+1..t+D}, state units) or on
the full sequence S (T + D, d) = (observed past window, X). Constraint terms give values and dense
analytic Jacobians w.r.t. X; cost terms give a value and its gradient w.r.t. S.

- :class:`StateGoal` (equality): X[D-1, coords] = target (gp_trajopt: all of the 1-D state, the wrist
  coordinates 0:3 of ``wrist``, 6:9 of ``arm``).
- :class:`WristGoal` (equality): FK_wrist(q_{t+D}) = target (ja_trajopt), the Jacobian from
  :meth:`HumanModel.frame_jacobian`.
- :class:`Jerk` (cost): weight * sum ||third difference of S / scale||^2 over every third difference that
  contains a decision state (the observed past enters at the boundary).
- :class:`SphereObstacles` (inequality): ||p_f(s_k) - c||^2 - r^2 >= 0 for every decision state k, frame f
  and sphere; positions by FK (joint angles) or read from the state (wrist, arm).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from humanpred.errors import InputError, UnknownNameError
from humanpred.representation import check_representation, goal_slice

if TYPE_CHECKING:
    from humanpred.kinematics.model import HumanModel

__all__ = ["StateGoal", "WristGoal", "Jerk", "SphereObstacles", "frame_coords", "state_goal"]

#: What the shoulder may add to the arm's reach within one horizon (clavicle and a little trunk motion), m.
REACH_MARGIN_M = 0.1


def _finite_vector(name: str, value: Any, size: int | None = None) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be numeric, got {value!r}") from None
    if size is not None and v.size != size:
        raise InputError(f"{name} has {v.size} values; expected {size}")
    if not np.all(np.isfinite(v)):
        raise InputError(f"{name} contains NaN or inf: {v}")
    return v


def frame_coords(representation: str) -> dict[str, slice]:
    """Where the joint-centre positions sit in a state-space representation's state.

    ``wrist``: {"wrist": 0:3}; ``arm``: shoulder 0:3, elbow 3:6, wrist 6:9; ``state`` and ``joint_angles``
    have none (joint angles go through FK: give the model instead).
    """
    check_representation(representation)
    if representation == "wrist":
        return {"wrist": slice(0, 3)}
    if representation == "arm":
        return {"shoulder": slice(0, 3), "elbow": slice(3, 6), "wrist": slice(6, 9)}
    return {}


class _Frames:
    """Positions (D, nf, 3) and Jacobians (D, nf, 3, d) of named frames for states X (D, d)."""

    def __init__(self, frames: Sequence[str], model: HumanModel | None, coords: Mapping[str, slice] | None):
        self.frames = tuple(frames)
        self.model = model
        self.coords = dict(coords or {})
        if model is not None:
            for f in self.frames:
                model.frame_id(f)  # UnknownNameError lists the frames
        else:
            missing = [f for f in self.frames if f not in self.coords]
            if missing:
                raise UnknownNameError("frame", missing[0], list(self.coords) or ["(none: give a model)"])

    def positions_and_jacobians(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        D, d = X.shape
        nf = len(self.frames)
        if self.model is not None:
            if d != self.model.nq:
                raise InputError(f"states have {d} columns; the human model needs {self.model.nq}")
            P, J = np.empty((D, nf, 3)), np.empty((D, nf, 3, d))
            for k in range(D):  # one kinematics pass per state (Pinocchio, ~10 us)
                P[k], J[k] = self.model.positions_and_jacobians(self.frames, X[k])
            return P, J
        P = np.stack([X[:, self.coords[f]] for f in self.frames], axis=1)
        J = np.zeros((D, nf, 3, d))
        for i, f in enumerate(self.frames):
            cols = np.arange(d)[self.coords[f]]
            J[:, i, np.arange(3), cols] = 1.0
        return P, J


class StateGoal:
    """Equality constraint on state coordinates of the last predicted state: X[D-1, coords] = target.

    Args:
        target: (g,) goal values, state units.
        coords: the constrained coordinates (a slice or g indices).
        arm_coords: for the ``arm`` representation, (shoulder slice, elbow slice): the up-front reach check
            compares ``|target - shoulder|`` with the segment lengths of the last observed state.
    """

    kind = "eq"
    model = None

    def __init__(self, target: Any, coords: slice | Sequence[int], arm_coords: tuple[slice, slice] | None = None):
        self.coords = coords
        self.target = _finite_vector("goal", target)
        self.arm_coords = arm_coords

    def _idx(self, d: int) -> np.ndarray:
        idx = np.arange(d)[self.coords] if isinstance(self.coords, slice) else np.asarray(self.coords, int)
        if idx.size != self.target.size:
            raise InputError(f"goal has {self.target.size} values for {idx.size} constrained coordinates")
        return idx

    def bind(self, d: int) -> None:
        self._i = self._idx(d)

    def fun(self, X: np.ndarray) -> np.ndarray:
        return X[-1, self._i] - self.target

    def jac(self, X: np.ndarray) -> np.ndarray:
        """(g, D, d)."""
        J = np.zeros((self._i.size,) + X.shape)
        J[np.arange(self._i.size), -1, self._i] = 1.0
        return J

    def unreachable(self, last: np.ndarray, margin: float, free: np.ndarray | None = None) -> str | None:
        if self.arm_coords is None:
            return None
        sh, el = last[self.arm_coords[0]], last[self.arm_coords[1]]
        wr = last[self._i]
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
    goal.bind(dim)
    return goal


class WristGoal:
    """Task-space equality constraint FK_frame(q_{t+D}) = target (3,), metres, reach frame.

    Args:
        target: (3,) wrist position.
        model: the :class:`HumanModel` (default: the bundled one).
        frame: the constrained frame.
    """

    kind = "eq"

    def __init__(self, target: Any, model: HumanModel | None = None, frame: str = "wrist"):
        if model is None:
            from humanpred.representation import default_model

            model = default_model()
        self.model = model
        self.frame = frame
        model.frame_id(frame)
        self.target = _finite_vector("wrist goal", target, 3)

    def bind(self, d: int) -> None:
        if d != self.model.nq:
            raise InputError(f"a wrist goal needs joint-angle states ({self.model.nq} columns), got {d}")

    def fun(self, X: np.ndarray) -> np.ndarray:
        return self.model.frame_position(self.frame, X[-1]) - self.target

    def jac(self, X: np.ndarray) -> np.ndarray:
        J = np.zeros((3,) + X.shape)
        J[:, -1, :] = self.model.frame_jacobian(self.frame, X[-1])
        return J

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


class Jerk:
    """Smoothness cost: weight * sum_i ||(s_{i+3} - 3 s_{i+2} + 3 s_{i+1} - s_i) / scale||^2.

    The sum runs over every third difference of S = (past window, X) that contains at least one decision
    state, so the observed past fixes the boundary. ``scale`` is the problem's metric scale (the GP's
    output scale in the default normalised metric), the same as the mean term's.
    """

    kind = "cost"
    name = "jerk"
    model = None

    def __init__(self, weight: float = 1.0):
        if not (np.isfinite(weight) and weight >= 0):
            raise InputError(f"jerk weight must be finite and >= 0, got {weight}")
        self.weight = float(weight)

    def value_and_grad(self, S: np.ndarray, T: int, scale: np.ndarray) -> tuple[float, np.ndarray]:
        """S (T + D, d) -> cost and its gradient (T + D, d)."""
        g = np.zeros_like(S)
        if len(S) < 4:
            return 0.0, g
        J = S[3:] - 3 * S[2:-1] + 3 * S[1:-2] - S[:-3]  # (T + D - 3, d)
        start = max(T - 3, 0)  # rows before touch only the observed past
        J = J[start:] / scale
        val = self.weight * float(np.sum(J * J))
        Gj = 2.0 * self.weight * J / scale
        n = len(Gj)
        g[start + 3 : start + 3 + n] += Gj
        g[start + 2 : start + 2 + n] -= 3 * Gj
        g[start + 1 : start + 1 + n] += 3 * Gj
        g[start : start + n] -= Gj
        return val, g

    @staticmethod
    def total(S: np.ndarray, T: int) -> float:
        """Unweighted sum of squared third differences (state units) over the same rows."""
        J = np.diff(S, n=3, axis=0)[max(T - 3, 0) :]
        return float(np.sum(J * J))


class SphereObstacles:
    """Spheres that frames must stay out of: ||p_f(s_k) - c_o||^2 - r_o^2 >= 0 for all k, f, o.

    Args:
        centers: (n, 3) sphere centres, metres (reach frame for joint angles; state coordinates otherwise).
        radii: (n,) radii, metres.
        frames: the frames kept out (default wrist and elbow).
        model: HumanModel for joint-angle states (positions by FK); None for wrist/arm states.
        coords: {frame: slice} for state-space states (:func:`frame_coords`); ignored with a model.
    """

    kind = "ineq"

    def __init__(
        self,
        centers: Any,
        radii: Any,
        frames: Sequence[str] = ("wrist", "elbow"),
        model: HumanModel | None = None,
        coords: Mapping[str, slice] | None = None,
    ):
        c = np.asarray(centers, dtype=np.float64)
        c = c.reshape(1, 3) if c.shape == (3,) else c
        r = _finite_vector("radii", radii)
        if c.ndim != 2 or c.shape[1] != 3 or len(c) != r.size or not np.all(np.isfinite(c)):
            raise InputError(f"centers must be finite (n, 3) with n = len(radii) = {r.size}, got {c.shape}")
        if np.any(r <= 0):
            raise InputError(f"radii must be positive, got {r}")
        self.centers, self.radii = c, r
        self.model = model
        self._frames = _Frames(frames, model, coords)
        self.frames = self._frames.frames

    def bind(self, d: int) -> None:
        if self.model is not None and d != self.model.nq:
            raise InputError(f"obstacles with a model need joint-angle states ({self.model.nq}), got {d}")

    def fun(self, X: np.ndarray) -> np.ndarray:
        """(D * nf * n,) values, >= 0 outside."""
        P, _ = self._frames.positions_and_jacobians(X)
        diff = P[:, :, None, :] - self.centers  # (D, nf, n, 3)
        return (np.sum(diff * diff, axis=-1) - self.radii**2).reshape(-1)

    def jac(self, X: np.ndarray) -> np.ndarray:
        """(D * nf * n, D, d)."""
        P, J = self._frames.positions_and_jacobians(X)
        D, d = X.shape
        diff = P[:, :, None, :] - self.centers  # (D, nf, n, 3)
        rows = 2.0 * np.einsum("kfoc,kfcj->kfoj", diff, J)  # (D, nf, n, d)
        out = np.zeros(rows.shape[:3] + (D, d))
        k = np.arange(D)
        out[k, :, :, k, :] = rows
        return out.reshape(-1, D, d)

    def distances(self, X: np.ndarray) -> np.ndarray:
        """(D, nf, n) distance from each frame to each sphere surface (negative inside), metres."""
        P, _ = self._frames.positions_and_jacobians(X)
        return np.linalg.norm(P[:, :, None, :] - self.centers, axis=-1) - self.radii
