"""Differential IK: the one damped-least-squares tracker of a frame's position.

Used by lin_pred in joint angles (:class:`humanpred.predictors.baselines.LinearToGoal`), by the feasible
baseline of trajectory optimisation (:func:`humanpred.trajopt.solve.blend_to_goal`) and by the synthetic-reach
generator (:func:`track_frame`).

Each step solves, over the free joints (k of them), ::

    min_dq  |J dq - e|^2 + sum_j w_j dq_j^2 + sum_j c_j (q_j + dq_j - qp_j)^2

(e = target - p(q), metres; J the (3, k) position Jacobian; w_j > 0 the step damping, m^2 per rad^2 or per
m^2; c_j >= 0 an optional pull towards a posture qp), then clips the free joints into their limits. With
A = diag(w + c) and d0 = -c (q - qp) / A the minimiser in its 3 x 3 (dual) form is ::

    dq = d0 + A^-1 J^T (I + J A^-1 J^T)^-1 (e - J d0),

which stays well conditioned for tiny damping (w = 1e-10: the Gauss-Newton step onto the target).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from humanpred.errors import InputError

if TYPE_CHECKING:
    from humanpred.kinematics.model import HumanModel

__all__ = ["dls_step", "track_positions"]


def dls_step(J: np.ndarray, err: np.ndarray, damping: np.ndarray, pull: np.ndarray | None = None) -> np.ndarray:
    """One damped-least-squares step (see the module docstring).

    Args:
        J: (3, k) position Jacobian of the free joints.
        err: (3,) target minus current position, metres.
        damping: (k,) step damping w_j (> 0).
        pull: optional ((k,) posture weights c_j, (k,) q - qp): the posture term.

    Returns:
        dq (k,).
    """
    A = np.asarray(damping, dtype=np.float64)
    d0 = np.zeros(J.shape[1])
    if pull is not None:
        c, dev = pull
        A = A + c
        d0 = -c * dev / A
    JA = J / A  # J A^-1
    y = np.linalg.solve(np.eye(J.shape[0]) + JA @ J.T, err - J @ d0)
    return d0 + JA.T @ y


def track_positions(
    model: HumanModel,
    frame: str,
    targets: np.ndarray,
    q_start: np.ndarray,
    free: Sequence[int] | np.ndarray,
    damping: float | np.ndarray,
    *,
    iterations: int,
    tol: float = 0.0,
    posture_weight: np.ndarray | None = None,
    q_posture: np.ndarray | None = None,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
) -> np.ndarray:
    """Follow target positions (n, 3) of ``frame`` by damped least squares, warm-started sample to sample.

    Args:
        model: the HumanModel.
        frame: the tracked frame ("wrist").
        targets: (n, 3) positions, metres (reach frame).
        q_start: (nq,) starting configuration.
        free: indices (or an (nq,) bool mask) of the joints that move.
        damping: step damping w_j, one number or (k,) per free joint.
        iterations: at most this many steps per target.
        tol: stop a target's steps once ``|e| < tol`` (metres; 0: always take ``iterations`` steps).
        posture_weight: (k,) c_j of the posture term (None: no posture term).
        q_posture: (nq,) the posture qp (default q_start).
        lower, upper: (nq,) joint limits the free joints are clipped to (default the model's).

    Returns:
        (n, nq) configurations, one per target.
    """
    targets = np.asarray(targets, dtype=np.float64)
    if targets.ndim != 2 or targets.shape[1] != 3 or not np.all(np.isfinite(targets)):
        raise InputError(f"target positions must be a finite (n, 3) array, got shape {targets.shape}")
    free = np.asarray(free)
    free = np.flatnonzero(free) if free.dtype == bool else free.astype(int)
    damp = np.broadcast_to(np.asarray(damping, dtype=np.float64), free.shape)
    lo = (model.lower if lower is None else np.asarray(lower, dtype=np.float64))[free]
    hi = (model.upper if upper is None else np.asarray(upper, dtype=np.float64))[free]
    q = np.array(q_start, dtype=np.float64)
    qp = q.copy() if q_posture is None else np.asarray(q_posture, dtype=np.float64)
    frames = (frame,)
    out = np.empty((len(targets), q.size))
    for i, target in enumerate(targets):
        for _ in range(iterations):
            P, J = model.positions_and_jacobians(frames, q)
            err = target - P[0]
            if tol > 0 and np.linalg.norm(err) < tol:
                break
            pull = None if posture_weight is None else (posture_weight, q[free] - qp[free])
            q[free] = np.clip(q[free] + dls_step(J[0][:, free], err, damp, pull), lo, hi)
        out[i] = q
    return out


def track_frame(
    model: HumanModel,
    frame: str,
    path: np.ndarray,
    q_start: np.ndarray,
    *,
    free_joints: Sequence[str],
    joint_weights: Mapping[str, float] | None = None,
    posture_weight: float | Mapping[str, float] = 1e-2,
    q_posture: np.ndarray | None = None,
    iterations: int = 2,
) -> np.ndarray:
    """Fast differential IK: follow a smooth path (n, 3) of one frame, one damped Gauss-Newton step or two
    per sample, warm-started from the previous sample.

    Each step solves ``min |J dq - e|^2 + sum_j w_j dq_j^2 + sum_j c_j^2 (q_j + dq_j - q_posture_j)^2``
    over ``free_joints`` (e = path[i] - p(q); step damping w_j from ``joint_weights``, default 1e-4,
    m^2 per rad^2; posture weights c_j in m per rad: ``posture_weight``, one number or per joint name,
    default 1e-2 for joints not named), then clips to the joint limits. Joint trajectories come out
    smooth because the path is smooth and every step is small. Meant for generating data (see
    :mod:`humanpred.data.synthetic.reaches`), where a path is followed exactly only as far as it is reachable.
    Returns (n, nq).
    """
    path = np.asarray(path, dtype=np.float64)
    if path.ndim != 2 or path.shape[1] != 3 or not np.all(np.isfinite(path)):
        raise InputError(f"path must be a finite (n, 3) array, got shape {path.shape}")
    model.frame_id(frame)  # UnknownNameError lists the frames
    free = np.array([model.joint_index(j) for j in free_joints], dtype=int)
    damp = np.full(free.size, 1e-4)
    for k, v in (joint_weights or {}).items():
        damp[list(free_joints).index(k)] = float(v)
    if isinstance(posture_weight, Mapping):
        c = np.full(free.size, 1e-2)
        for k, v in posture_weight.items():
            c[list(free_joints).index(k)] = float(v)
    else:
        c = np.full(free.size, float(posture_weight))
    q = model.clip_to_limits(model.check_q(q_start))
    qp = q.copy() if q_posture is None else model.check_q(q_posture)
    return track_positions(model, frame, path, q, free, damp, iterations=iterations, posture_weight=c**2,
                           q_posture=qp)
