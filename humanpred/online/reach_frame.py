"""Per-frame state of a landmark stream: the reach frame, and joint angles by warm-started IK.

- :class:`ReachFrame`: world -> reach frame (origin, R), fixed at the first frame after a reset from the
  pelvis position and the hip (or shoulder) heading exactly as the datasets define it
  (:func:`humanpred.data.mocap.reach_frame`), or given.
- :class:`StreamIK`: joint angles of the human model from one frame of joint centres, the bounded
  Levenberg-Marquardt of :mod:`humanpred.kinematics.ik` warm-started from the previous frame (the same
  per-frame problem that :func:`~humanpred.kinematics.ik.fit_ik` solves offline). The two segment lengths
  are calibrated from the first ``calibration_s`` seconds of the stream (median shoulder-elbow and
  elbow-wrist distances, :func:`~humanpred.kinematics.ik.fit_segment_lengths`) or from a given calibration
  clip, and then held. Until then the running median of the frames so far is used and ``calibrated`` is
  False, so that a consumer can tell provisional joint angles from final ones.

  Each warm-started frame has a budget of ``max_nfev`` model evaluations (default
  :data:`STREAM_IK_EVALUATIONS`, 10): a real-time loop needs a bounded cost per frame. The first frame after
  a reset starts cold from the neutral pose and gets fit_ik's 100 (about 20 are used). A frame that has not
  met the stopping test by then keeps its best point (``converged`` 0 in the info) and the next frame,
  warm-started from it, carries on; benchmarks/online_latency.py (results/online_latency.json) compares the
  budgeted IK with the unbudgeted one in accuracy and time.
  The offline :func:`~humanpred.kinematics.ik.fit_ik` keeps its 100 evaluations.
"""

from __future__ import annotations

import time
from collections.abc import Mapping

import numpy as np

from humanpred.data.clip import Clip
from humanpred.data.mocap import reach_frame, to_reach_frame
from humanpred.errors import InputError
from humanpred.kinematics.ik import (
    FIT_IK_EVALUATIONS,
    PELVIS_TRANSLATION,
    SEGMENTS,
    FrameProblem,
    choose_free_joints,
    fit_segment_lengths,
    segment_lengths_from_distances,
)
from humanpred.kinematics.model import HumanModel

#: Landmarks the joint-angle IK fits (the dataset builder's set).
IK_LANDMARKS = ("pelvis", "thorax", "shoulder", "elbow", "wrist")
#: Landmarks used for the reach frame's heading when present.
HEADING_LANDMARKS = ("lhip", "rhip", "lshoulder")
_PROXIMAL = [IK_LANDMARKS.index(a) for a, _, _ in SEGMENTS]  # rows of the segments' ends in a frame
_DISTAL = [IK_LANDMARKS.index(b) for _, b, _ in SEGMENTS]
#: Model evaluations a warm-started stream frame may spend in the IK (see the module docstring).
STREAM_IK_EVALUATIONS = 10
#: ... and the first frame after a reset, which starts from the neutral pose (fit_ik's limit).
COLD_START_EVALUATIONS = FIT_IK_EVALUATIONS


class ReachFrame:
    """The transform world -> reach frame: p_reach = (p - origin) @ R (R's columns: forward, left, up).

    Args:
        origin, R: a fixed transform; None (default) fixes it at the first frame :meth:`observe` sees.
    """

    def __init__(self, origin: np.ndarray | None = None, R: np.ndarray | None = None) -> None:
        self.given = origin is not None
        if (origin is None) != (R is None):
            raise InputError("reach_frame needs both an origin (3,) and a rotation (3, 3), or neither")
        self.origin = None if origin is None else np.asarray(origin, float).reshape(3)
        self.R = None if R is None else np.asarray(R, float).reshape(3, 3)
        if self.R is not None and not np.allclose(self.R.T @ self.R, np.eye(3), atol=1e-6):
            raise InputError("reach_frame rotation is not orthonormal (R^T R != I)")
        self.how = "given" if self.given else ""

    @classmethod
    def identity(cls) -> ReachFrame:
        return cls(np.zeros(3), np.eye(3))

    def reset(self) -> None:
        if not self.given:
            self.origin, self.R, self.how = None, None, ""

    @property
    def fixed(self) -> bool:
        return self.origin is not None

    def observe(self, frame: Mapping[str, np.ndarray]) -> bool:
        """Fix the frame from this landmark frame if not fixed yet; False when it cannot be fixed here
        (no finite pelvis, shoulder or wrist)."""
        if self.fixed:
            return True
        names = [k for k in frame if np.all(np.isfinite(frame[k]))]
        if not names:
            return False
        clip = Clip(np.stack([np.asarray(frame[k], float).reshape(3) for k in names])[None], names, fps=1.0,
                    name="stream", landmarks={k: k for k in names})
        try:
            self.origin, self.R, self.how = reach_frame(clip, 0)
        except InputError:
            return False
        return True

    def apply(self, points: np.ndarray) -> np.ndarray:
        """World points (..., 3) -> reach frame."""
        assert self.origin is not None and self.R is not None
        return to_reach_frame(points, self.origin, self.R)

    def to_world(self, points: np.ndarray) -> np.ndarray:
        assert self.origin is not None and self.R is not None
        return np.asarray(points) @ self.R.T + self.origin


class StreamIK:
    """Warm-started per-frame IK with segment lengths calibrated once (see the module docstring).

    Args:
        model: the HumanModel (default: the bundled one).
        fps: the stream's nominal rate, to count the calibration frames (Hz).
        calibration_s: seconds of the stream whose median segment lengths are then held.
        calibration: optional {landmark: (n, 3)} positions (reach frame) to calibrate from up front.
        posture_weight: metres per radian, as in :func:`humanpred.kinematics.ik.fit_ik` (default 1e-3).
        max_nfev: Levenberg-Marquardt model evaluations per frame, the real-time budget (see the module
            docstring); 100 makes it :func:`~humanpred.kinematics.ik.fit_ik`'s limit.
    """

    def __init__(self, model: HumanModel | None = None, fps: float = 120.0, calibration_s: float = 1.0,
                 calibration: Mapping[str, np.ndarray] | None = None, posture_weight: float = 1e-3,
                 max_nfev: int = STREAM_IK_EVALUATIONS) -> None:
        if int(max_nfev) < 2:
            raise InputError(f"max_nfev must be >= 2 (one evaluation at the warm start, one step), got {max_nfev}")
        self.model = model if model is not None else HumanModel.load()
        self.n_calib = max(1, int(round(calibration_s * fps)))
        self.posture_weight, self.max_nfev = float(posture_weight), int(max_nfev)
        m = self.model
        self.free = np.array(choose_free_joints(m, list(IK_LANDMARKS)), dtype=int)
        is_rev = np.array([m.joint_types[i] == "revolute" for i in self.free], dtype=bool)
        ids = [m.frame_id(f) for f in IK_LANDMARKS]
        self.problem = FrameProblem(m, ids, np.ones(len(IK_LANDMARKS)), self.free, np.flatnonzero(is_rev),
                                     self.posture_weight, 0.0)
        self.lb, self.ub = m.lower[self.free], m.upper[self.free]
        self._length_idx = np.array(m.length_indices)
        self._given = None if calibration is None else {k: np.asarray(v, float) for k, v in calibration.items()}
        self.reset()

    def restart(self) -> None:
        """Drop the warm start (the stream jumped in time): the next frame starts cold; calibration stays."""
        self.q_prev: np.ndarray | None = None
        self._mu = 1e-6

    def reset(self) -> None:
        """Start over: no warm start, the segment lengths calibrated again."""
        self.restart()
        self._distances = np.empty((2, self.n_calib))  # upper-arm and forearm lengths of the calibration frames
        self._n_seen = 0
        self.calibrated = False
        self.q_ref = self.model.neutral()
        self.note = ""
        if self._given is not None:
            self.q_ref[self.model.length_indices], self.note = fit_segment_lengths(self.model, self._given)
            self.calibrated = True

    @property
    def segment_lengths(self) -> dict[str, float]:
        return self.model.segment_lengths(self.q_ref)

    def _calibrate(self, targets: np.ndarray) -> None:
        # this frame's shoulder-elbow and elbow-wrist distances (the values fit_segment_lengths computes for it)
        self._distances[:, self._n_seen] = np.linalg.norm(targets[_DISTAL] - targets[_PROXIMAL], axis=-1)
        self._n_seen += 1
        d = self._distances[:, : self._n_seen]
        lengths, self.note = segment_lengths_from_distances(self.model, {"upper_arm": d[0], "forearm": d[1]})
        self.q_ref[self._length_idx] = lengths
        if self._n_seen >= self.n_calib:
            self.calibrated = True

    def solve(self, frame: Mapping[str, np.ndarray]) -> tuple[np.ndarray | None, dict[str, float]]:
        """Joint angles (nq,) for one frame of landmarks (reach frame, metres), or None when no IK
        landmark is finite; info: residual (m, max over the landmarks), evaluations, time (s), converged."""
        t0 = time.perf_counter()
        T = np.empty((len(IK_LANDMARKS), 3))
        for i, f in enumerate(IK_LANDMARKS):
            if f not in frame:
                T[i] = np.nan
                continue
            v = frame[f]
            if type(v) is np.ndarray and v.shape == (3,):
                T[i] = v
            else:
                T[i] = np.asarray(v, float).reshape(3)
        mask = np.logical_and.reduce(np.isfinite(T), axis=1)
        if not np.count_nonzero(mask):
            return None, {"time_s": time.perf_counter() - t0, "converged": 0.0}
        if not self.calibrated:
            self._calibrate(T)
        m = self.model
        budget = self.max_nfev
        if self.q_prev is None:  # first frame: the pelvis translation starts at the pelvis target
            budget = max(budget, COLD_START_EVALUATIONS)
            q_prev = self.q_ref.copy()
            tr = [m.joint_index(j) for j in PELVIS_TRANSLATION]
            a = next(i for i in range(len(IK_LANDMARKS)) if mask[i])
            p_model = m.frame_position(IK_LANDMARKS[a], q_prev)
            q_prev[tr] = np.clip(q_prev[tr] + T[a] - p_model, m.lower[tr], m.upper[tr])
        else:
            q_prev = self.q_prev.copy()
            q_prev[self._length_idx] = self.q_ref[self._length_idx]
        problem = self.problem
        problem.set_frame(q_prev, T, mask, self.q_ref, q_prev)
        # (solve_lm clips the start into the bounds)
        x, converged, nfev = problem.solve_lm(q_prev[self.free], self.lb, self.ub, budget, mu0=self._mu)
        self._mu = min(max(problem.mu_, 1e-6), 1e2)  # the next frame starts from this frame's damping
        q = problem.q.copy()  # q_prev with x in the free joints
        if np.count_nonzero(np.isfinite(q)) < q.size:
            return None, {"time_s": time.perf_counter() - t0, "converged": 0.0}
        self.q_prev = q
        E = problem.errors_  # P(q) - T of the finite landmarks
        res = float(np.sqrt(np.maximum.reduce(np.add.reduce(E * E, axis=1))))  # the largest distance
        return q, {"time_s": time.perf_counter() - t0, "residual_m": res, "nfev": float(nfev),
                   "converged": float(converged)}
