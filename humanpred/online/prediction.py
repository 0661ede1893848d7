"""Prediction: what :meth:`humanpred.online.OnlinePredictor.push` returns every few frames."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Prediction"]


@dataclass
class Prediction:
    """What :meth:`humanpred.online.OnlinePredictor.push` returns every ``every`` frames.

    Attributes:
        frame: index of the pushed frame since the last reset; t: its time (s).
        ok: False when there was not enough clean history (``message`` says why; the arrays are None).
        states: (D, d) predicted states (the GP rollout's mean, eq. 4, or the eq. (5) plan of an OnlinePredictor
            with ``method="ja_trajopt"``), reach frame; variance: (D,) eq. (3) of each predicted state.
        joints: {"shoulder", "elbow", "wrist"} -> (D, 3) predicted positions (reach frame, metres).
        window: (T, d) the observed states the prediction started from; window_t: the time (s) of its newest
            state on the model's grid (older than ``t`` when the newest frames could not be used).
        goal_posterior: (K,) or None (no goals, or none computed yet); posterior_t: the stream time of the
            window it was computed on; posterior_age_s: wall seconds since it was computed.
        goal_trajectories: (K, H, d) the eq. (5) trajectory towards each goal (from the posterior's refresh);
            map_goal: index of the most probable goal; mixture: (H, d) the posterior-weighted mean trajectory.
        solver: the :class:`~humanpred.trajopt.TrajOptResult` of an eq. (5) plan (None for the rollout): its
            ``success`` and ``message`` (an unconverged plan keeps its states), ``n_iter``, ``warm_started``,
            ``stopped_by``; replan_goal: the index of the goal it was planned to.
        latency_ms: stage -> milliseconds ("ik", "buffer", "rollout" or "replan", "fk", "total";
            "goal_inference" of the refresh the posterior came from).
        calibrated: False while the IK segment lengths are still provisional (first second).
    """

    frame: int
    t: float
    ok: bool
    message: str = ""
    states: np.ndarray | None = None
    variance: np.ndarray | None = None
    joints: dict[str, np.ndarray] = field(default_factory=dict)
    window: np.ndarray | None = None
    window_t: float | None = None
    goal_posterior: np.ndarray | None = None
    posterior_t: float | None = None
    posterior_age_s: float | None = None
    goal_trajectories: np.ndarray | None = None
    map_goal: int | None = None
    mixture: np.ndarray | None = None
    latency_ms: dict[str, float] = field(default_factory=dict)
    calibrated: bool = True
    solver: Any = None
    replan_goal: int | None = None
