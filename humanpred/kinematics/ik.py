"""Inverse kinematics: joint angles of :class:`~humanpred.kinematics.model.HumanModel` from joint-centre positions.

:func:`fit_ik` fits a trajectory of joint-centre positions (pelvis, thorax, shoulder, elbow, wrist; any
model frame works) frame by frame:

1. Segment lengths, once per subject: the two prismatic length joints are set from the median
   shoulder-elbow and elbow-wrist distances of the targets (in this model those distances are exactly
   default length + offset), then held fixed.
2. Per frame, bounded least squares (joint limits as bounds, analytic Jacobian from Pinocchio frame
   Jacobians), warm-started from the previous frame's solution: a bounded Levenberg-Marquardt in numpy by
   default, or ``scipy.optimize.least_squares`` (trust-region reflective) with ``solver="scipy"``.
   Residual rows:

       w_f * (p_f(q) - target_f)                   3 per target frame f (metres)
       posture_weight * (q_r - q_ref_r)            per free revolute joint r (q_ref = q0 or neutral)
       smooth_weight * (q_j - q_prev_j)            per free joint j (optional, 0 by default)

   ``posture_weight`` is in metres per radian: a 1 rad deviation from the reference posture costs as
   much as a ``posture_weight``-metre position error. It only decides redundant directions (e.g.
   pelvis yaw against torso axial rotation); on exact data it moves the fit by micrometres.

Which joints are fitted (the others are held at ``q0``, default the neutral posture):

- with a ``"pelvis"`` target: everything but the segment lengths (pelvis translation starts at the
  pelvis target);
- without one (arm-only data), the pelvis translation carries the model to the data, and if there is no
  ``"thorax"`` target either, pelvis yaw, torso and clavicle stay at ``q0`` (a rigid trunk) and only the
  translation, shoulder and elbow are fitted;
- joints that move none of the target frames (forearm pronation and wrist flexion for joint-centre data,
  which carry no hand orientation) stay at ``q0``.

Frames whose targets are all NaN keep the previous solution and count as failed; NaN targets of single
frames are simply left out of that frame's fit.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from humanpred.errors import InputError, UnknownNameError
from humanpred.kinematics.frame_problem import FrameProblem
from humanpred.kinematics.ik_result import IKResult
from humanpred.kinematics.model import LENGTH_JOINTS, HumanModel

__all__ = ["choose_free_joints", "fit_ik", "fit_segment_lengths", "segment_lengths_from_distances", "SEGMENTS",
           "TRUNK_JOINTS", "PELVIS_TRANSLATION", "FIT_IK_EVALUATIONS"]

PELVIS_TRANSLATION = ("pelvis_tx", "pelvis_ty", "pelvis_tz")
#: :func:`fit_ik`'s default limit of model evaluations per frame.
FIT_IK_EVALUATIONS = 100
#: Joints held at q0 for arm-only data without a thorax target.
TRUNK_JOINTS = ("pelvis_yaw", "torso_flexion", "torso_lateral_bending", "torso_axial_rotation",
                "clavicle_elevation_r", "clavicle_protraction_r")


# ---- input checks ----------------------------------------------------------------------------------
def _check_targets(model: HumanModel, targets: Mapping[str, np.ndarray]) -> tuple[list[str], np.ndarray]:
    if not isinstance(targets, Mapping) or not targets:
        raise InputError("targets must be a non-empty dict {frame name: (n_frames, 3) positions}")
    names = list(targets)
    for name in names:
        if name not in model.frame_names:
            raise UnknownNameError("frame", name, model.frame_names)
    arrays = []
    n = None
    for name in names:
        a = np.asarray(targets[name], dtype=np.float64)
        if a.ndim == 1 and a.shape == (3,):
            a = a[None]
        if a.ndim != 2 or a.shape[1] != 3:
            raise InputError(f"target {name!r} has shape {a.shape}; expected (n_frames, 3)")
        if n is None:
            n = a.shape[0]
        elif a.shape[0] != n:
            raise InputError(f"target {name!r} has {a.shape[0]} frames; {names[0]!r} has {n}")
        if np.isinf(a).any():
            raise InputError(f"target {name!r} contains inf")
        arrays.append(a)
    if n == 0:
        raise InputError("targets have 0 frames")
    return names, np.stack(arrays, axis=1)  # (n, k, 3)


#: The two fitted segments: (proximal frame, distal frame, segment name), in the order of the length joints.
SEGMENTS = (("shoulder", "elbow", "upper_arm"), ("elbow", "wrist", "forearm"))


def fit_segment_lengths(
    model: HumanModel,
    targets: Mapping[str, np.ndarray],
    frames_for_lengths: Sequence[int] | np.ndarray | None = None,
    q0: np.ndarray | None = None,
) -> tuple[np.ndarray, str]:
    """Length-joint values (2,) from the median shoulder-elbow and elbow-wrist target distances.

    A length whose two targets are missing keeps its value in ``q0`` (default 0). Values are clipped into
    the joint limits; the returned note says so. ``frames_for_lengths`` selects frames (indices or mask).
    """
    distances = {}
    for a, b, key in SEGMENTS:
        if a in targets and b in targets:
            d = np.linalg.norm(np.asarray(targets[b], float) - np.asarray(targets[a], float), axis=-1).reshape(-1)
            distances[key] = d if frames_for_lengths is None else d[np.asarray(frames_for_lengths)]
    return segment_lengths_from_distances(model, distances, q0)


def segment_lengths_from_distances(
    model: HumanModel, distances: Mapping[str, np.ndarray], q0: np.ndarray | None = None,
) -> tuple[np.ndarray, str]:
    """:func:`fit_segment_lengths` from the per-frame distances: ``distances`` maps "upper_arm" and "forearm"
    to (n,) shoulder-elbow and elbow-wrist distances (NaN where a target is missing); a segment left out has
    no targets. For a stream, which keeps the distances of its calibration frames as they come."""
    idx = model.length_indices
    base = np.zeros(2) if q0 is None else np.asarray(q0, dtype=np.float64)[idx].copy()
    default = model.default_segment_lengths()
    notes = []
    for k, (a, b, key) in enumerate(SEGMENTS):
        if key not in distances:
            notes.append(f"{key} length not fitted (needs {a!r} and {b!r} targets)")
            continue
        d = np.asarray(distances[key], dtype=np.float64)
        d = d[np.isfinite(d)]
        if d.size == 0:
            notes.append(f"{key} length not fitted (no frame with finite {a!r} and {b!r})")
            continue
        d = np.sort(d)  # np.median's value without its overhead: a stream calls this every frame
        med = 0.5 * float(d[(d.size - 1) // 2] + d[d.size // 2])
        off = med - default[key]
        j = idx[k]
        lo, hi = model.lower[j], model.upper[j]
        if not lo <= off <= hi:
            notes.append(f"{key} length {med:.4f} m is outside the model's range "
                         f"[{default[key] + lo:.4f}, {default[key] + hi:.4f}] m; clipped")
            off = float(np.clip(off, lo, hi))
        base[k] = off
    return base, "; ".join(notes)


def choose_free_joints(model: HumanModel, names: list[str]) -> list[int]:
    """Indices of the joints fitted per frame for targets on the frames ``names`` (see the module docstring):
    not the segment lengths, not the trunk without pelvis or thorax targets, and none that moves no target.
    Shared by :func:`fit_ik` and the stream IK of :mod:`humanpred.online.reach_frame`."""
    fixed = set(LENGTH_JOINTS)
    if "pelvis" not in names and "thorax" not in names:
        fixed |= set(TRUNK_JOINTS)
    # joints that move none of the targets: structurally (not an ancestor of the target's joint) or
    # geometrically (pronation turns about the forearm axis, on which the wrist lies); checked on the
    # Jacobian at three fixed configurations
    ids = [model.frame_id(f) for f in names]
    rng = np.random.default_rng(0)
    moving = np.zeros(model.nq, dtype=bool)
    for q in (model.neutral(), *rng.uniform(model.lower, model.upper, (2, model.nq))):
        _, J = model.positions_and_jacobians_at_ids(ids, np.clip(q, model.lower, model.upper))
        moving |= np.abs(J).max(axis=(0, 1)) > 1e-9
    free = [i for i, jn in enumerate(model.joint_names) if jn not in fixed and moving[i]]
    return sorted(free)


def fit_ik(
    model: HumanModel,
    targets: Mapping[str, np.ndarray],
    *,
    fit_lengths: bool = True,
    posture_weight: float = 1e-3,
    q0: np.ndarray | None = None,
    frames_for_lengths: Sequence[int] | np.ndarray | None = None,
    weights: Mapping[str, float] | None = None,
    smooth_weight: float = 0.0,
    max_nfev: int = FIT_IK_EVALUATIONS,
    solver: str = "lm",
    progress: bool = False,
) -> IKResult:
    """Fit joint angles to joint-centre positions, frame by frame (see the module docstring).

    Args:
        model: the HumanModel.
        targets: frame name (e.g. "pelvis", "thorax", "shoulder", "elbow", "wrist") -> (n, 3) positions in
            metres in the model world (the reach frame). NaN entries are left out.
        fit_lengths: fit the two segment lengths once from the median distances (else keep q0's).
        posture_weight: metres per radian of the pull of revolute joints towards ``q0``/neutral.
        q0: (nq,) reference posture, start of the first frame and value of the joints not fitted.
        frames_for_lengths: indices (or a boolean mask) of the frames used to fit the lengths.
        weights: optional per-frame-name weights of the position rows (default 1).
        smooth_weight: metres per radian (or per metre) of the pull towards the previous frame.
        max_nfev: evaluation limit per frame.
        solver: "lm" (default: bounded Levenberg-Marquardt in numpy; per-frame time in
            benchmarks/results/online_latency.json) or "scipy" (``scipy.optimize.least_squares``,
            trust-region reflective; the same minimum, slower on noisy data because its trust region crawls
            along the near-redundant trunk directions).
        progress: show a tqdm progress bar.

    Returns:
        IKResult with q (n, nq) and residuals in mm per target frame.
    """
    t_start = time.perf_counter()
    names, T = _check_targets(model, targets)
    n = T.shape[0]
    if solver not in ("lm", "scipy"):
        raise UnknownNameError("IK solver", solver, ["lm", "scipy"])
    if posture_weight < 0 or smooth_weight < 0:
        raise InputError("posture_weight and smooth_weight must be >= 0")
    q_ref = model.neutral() if q0 is None else model.clip_to_limits(model.check_q(q0))
    w = _row_weights(names, weights)
    notes = []
    if fit_lengths:
        lengths, note = fit_segment_lengths(model, targets, frames_for_lengths, q_ref)
        q_ref = q_ref.copy()
        q_ref[model.length_indices] = lengths
        if note:
            notes.append(note)
    free = np.array(choose_free_joints(model, names), dtype=int)
    is_rev = np.array([model.joint_types[i] == "revolute" for i in free], dtype=bool)
    prob = FrameProblem(model, [model.frame_id(f) for f in names], w, free, np.flatnonzero(is_rev),
                        posture_weight, smooth_weight)
    Q, failed, nfev = _solve_frames(prob, T, _first_start(model, names, T, q_ref), q_ref, solver, max_nfev,
                                    progress)
    err = 1e3 * np.linalg.norm(model.frame_positions(Q, names) - T, axis=2)  # (n, k) mm
    residual = {f: err[:, k] for k, f in enumerate(names)}
    lengths = model.segment_lengths(Q[0]) if n else model.default_segment_lengths()
    n_failed = int(failed.sum())
    if n_failed:
        notes.append(f"{n_failed} of {n} frames failed (no finite target or no convergence in {max_nfev} "
                     "evaluations)")
    return IKResult(
        q=Q, residual_mm=residual, success=n_failed == 0, n_failed=n_failed, segment_lengths=lengths,
        time_s=time.perf_counter() - t_start, failed_frames=np.flatnonzero(failed),
        free_joints=[model.joint_names[i] for i in free], nfev=nfev, message="; ".join(notes),
    )


def _row_weights(names: list[str], weights: Mapping[str, float] | None) -> np.ndarray:
    """(k,) weights of the target frames' position rows: 1, or as given by frame name."""
    w = np.ones(len(names))
    for k, v in (weights or {}).items():
        if k not in names:
            raise UnknownNameError("target frame", k, names)
        w[names.index(k)] = float(v)
    return w


def _first_start(model: HumanModel, names: list[str], T: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """The first frame's start: ``q_ref`` with the pelvis translation moved so that the anchor frame (pelvis,
    else thorax, else the first target) sits on its target at the first frame with any finite target."""
    q_start = q_ref.copy()
    first = int(np.argmax(np.isfinite(T).all(axis=2).any(axis=1)))
    tr = [model.joint_index(j) for j in PELVIS_TRANSLATION]
    anchor = "pelvis" if "pelvis" in names else ("thorax" if "thorax" in names else names[0])
    a = names.index(anchor)
    if np.isfinite(T[first, a]).all():
        p_model = model.frame_position(anchor, q_ref)
        q_start[tr] = np.clip(q_ref[tr] + T[first, a] - p_model, model.lower[tr], model.upper[tr])
    return q_start


def _solve_frames(prob: FrameProblem, T: np.ndarray, q_start: np.ndarray, q_ref: np.ndarray, solver: str,
                  max_nfev: int, progress: bool) -> tuple[np.ndarray, np.ndarray, int]:
    """(Q (n, nq), failed (n,) bool, model evaluations): each frame of targets T (n, k, 3) solved from the
    previous frame's solution (the first from ``q_start``); a frame without finite targets, with a non-finite
    solution or without convergence counts as failed (and the first two keep the previous solution)."""
    model, free = prob.model, prob.free
    lb, ub = model.lower[free], model.upper[free]
    n = T.shape[0]
    Q = np.empty((n, model.nq))
    failed = np.zeros(n, dtype=bool)
    nfev = 0
    q_prev = q_start
    iterator: Any = range(n)
    if progress:
        from tqdm.auto import tqdm

        iterator = tqdm(iterator, desc="IK", unit="frame")
    for i in iterator:
        mask = np.isfinite(T[i]).all(axis=1)
        if not mask.any():
            Q[i] = q_prev
            failed[i] = True
            continue
        prob.set_frame(q_prev, T[i], mask, q_ref, q_prev)
        x0 = np.clip(q_prev[free], lb, ub)
        if solver == "lm":
            x, converged, k = prob.solve_lm(x0, lb, ub, max_nfev)
        else:
            sol = least_squares(prob.fun, x0, jac=prob.jac, bounds=(lb, ub), method="trf",
                                max_nfev=max_nfev, xtol=1e-8, ftol=1e-8, gtol=1e-8)
            x, converged, k = sol.x, sol.status >= 1, int(sol.nfev)
        nfev += k
        q = q_prev.copy()
        q[free] = x
        if not np.all(np.isfinite(q)):
            failed[i] = True
            q = q_prev.copy()
        elif not converged:
            failed[i] = True
        Q[i] = q
        q_prev = q
    return Q, failed, nfev
