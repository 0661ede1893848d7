"""OnlinePredictor: a stream of frames in, a prediction every few frames out, the goal posterior beside it.

::

    online = OnlinePredictor("model.npz", goals=[[0.5, -0.2, 0.3], ...], every=4)
    for frame, t in stream:                 # frame: {"pelvis": (3,), "wrist": (3,), ...} world, metres
        p = online.push(frame, t)           # a Prediction every 4th frame, else None
        if p is not None and p.ok:
            use(p.states, p.joints["wrist"], p.goal_posterior, p.posterior_age_s)

Per frame: the reach frame (fixed at the first frame after :meth:`reset`), the state (landmark positions in
the reach frame for wrist/arm models; warm-started IK, :class:`~humanpred.online.reach_frame.StreamIK`, for
joint-angle models, or a given joint-angle vector), and the resampling ring buffer
(:class:`~humanpred.online.buffer.ResampledBuffer`). Every ``every`` frames: the GP rollout (eq. 4) of the
newest window, D steps with variance (or, with ``method="ja_trajopt"``, eq. (5) re-planned to the most probable
goal, warm-started from the last plan: :mod:`humanpred.online.replan`), the joint positions by FK, and the newest
goal posterior
(:mod:`humanpred.online.goals`) with its age. Goal inference runs in a worker at its own rate
(``threaded=True``, the default; a thread, or a forked process: :mod:`humanpred.online.worker`) so that a
slow posterior never delays a motion prediction, or in line every ``goal_every`` frames (``threaded=False``:
deterministic, for replays and benchmarks).
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from humanpred.errors import InputError
from humanpred.online.buffer import DEFAULT_MAX_JUMP_S, ResampledBuffer
from humanpred.online.endpoint import resolve_endpoint_model
from humanpred.online.frame_state import NEEDED, FrameState
from humanpred.online.goals import (
    DEFAULT_GOAL_HORIZON,
    DEFAULT_TAU,
    GoalCosts,
    check_goals,
    check_prior,
    posterior,
)
from humanpred.online.plausibility import WORKSPACE_M, Plausibility
from humanpred.online.prediction import Prediction
from humanpred.online.reach_frame import STREAM_IK_EVALUATIONS, ReachFrame, StreamIK
from humanpred.online.replan import OnlineReplanner, check_method
from humanpred.online.stats import StageTimes
from humanpred.online.worker import (
    GOAL_WORKERS,
    ProcessWorker,
    ThreadWorker,
    make_worker,
    resolve_worker,
    wait_idle,
)
from humanpred.representation import joint_positions

#: Wrist speed (m/s) below which the arm counts as at rest: the segmenter's onset rule
#: (:func:`humanpred.data.segmentation.segment_reaches`, ``onset_speed``).
ONSET_SPEED = 0.25


def _metadata(dyn: Any) -> dict[str, Any]:
    """A loaded model's metadata (``extra_``: representation, fps, endpoint model); {} for a fitted one."""
    from humanpred.dynamics.gp import GPDynamics

    if isinstance(dyn, GPDynamics) and "extra_" in vars(dyn):
        return dict(dyn.extra_)
    return {}


def _load_model(model: Any, fps: float | None) -> tuple[Any, str, float, dict[str, Any]]:
    """(dynamics, representation, fps, metadata) of a model file path, a fitted gp predictor or a
    GPDynamics loaded from a model file."""
    from humanpred.dynamics.base import Dynamics
    from humanpred.dynamics.gp import GPDynamics
    from humanpred.predictors.base import Predictor

    if isinstance(model, str | os.PathLike):
        model = GPDynamics.load(model)
    if isinstance(model, Predictor) and model.uses_gp:
        dyn, rep = model.dynamics, model.representation
        meta = _metadata(dyn)
    elif isinstance(model, Dynamics):
        dyn, meta = model, _metadata(model)
        rep = meta.get("representation", "state")
    else:
        raise InputError("model must be a model file written by `humanpred fit`, a GPDynamics loaded from one, or "
                         "a fitted gp_multistep / ja_multistep predictor")
    fps = fps or float(meta.get("fps") or 0) or None
    if not dyn.is_fitted:
        raise InputError("the model is not fitted; call fit(trajectories) first")
    if rep not in NEEDED:
        raise InputError(f"online prediction needs a wrist, arm or joint_angles model, not {rep!r}")
    if fps is None:
        raise InputError("the model does not say its frame rate; give fps=... (Hz)")
    return dyn, rep, float(fps), meta


class OnlinePredictor:
    """Online motion prediction and goal inference (see the module docstring).

    Args:
        model: a model file written by ``humanpred fit``, a fitted GPDynamics (with ``extra_``), or a fitted
            gp_multistep / ja_multistep predictor (then give ``fps``).
        goals: (K, 3) candidate goals (metres), in the reach frame (default) or the world (``goals_in="world"``).
        goal_prior: (K,) prior weights (default uniform).
        every: a Prediction every this many pushed frames.
        reach_frame: (origin (3,), R (3, 3)) world -> reach frame, or None: fixed at the first frame.
        horizon: D, predicted steps (model frames).
        method: ``"multistep"`` (default: the GP rollout), or ``"ja_trajopt"`` / ``"gp_trajopt"`` (needs goals):
            eq. (5) re-planned to the most probable goal, warm-started (:mod:`humanpred.online.replan`).
        fps: the model's frame rate when the model does not carry it (Hz).
        goals_in: ``"reach"`` or ``"world"``.
        goal_likelihood: ``"endpoint"`` (the learned endpoint model, :mod:`humanpred.online.endpoint`),
            ``"cost"`` (Dragan & Srinivasa's over eq. (5) costs, :mod:`humanpred.online.goals`), their product
            ``"endpoint+cost"``, or ``"auto"`` (default): ``"endpoint"`` when there is an endpoint model (the
            model file's, or ``endpoint_model``), else ``"cost"``. benchmarks/goal_inference.py compares them.
        endpoint_model: a fitted EndpointModel (or its ``to_dict()``) instead of the model file's.
        endpoint_tau: the endpoint likelihood's temperature (1 = its fitted Gaussian).
        goal_horizon, tau, goal_method: V_g's horizon, the cost likelihood's temperature, "linearized" or
            "trajopt" (V_g, and the trajectory towards each goal that every likelihood reports).
        onset_normalization: divide by exp(-V_g(S)/tau) as in Dragan & Srinivasa (True), or leave V_g(S) out
            (False, default: better with fixed-horizon costs, benchmarks/goal_inference.py).
        threaded: goal inference in a worker (True) or in line every ``goal_every`` frames.
        goal_worker: that worker: ``"auto"`` (default): the process where the fork is safe (Linux, and no
            other thread running when the worker starts), else the thread; ``"process"``, a forked child
            process that does not share the interpreter lock with ``push`` (:mod:`humanpred.online.worker`;
            needs the "fork" start method: Linux, not Windows); or ``"thread"``. All give the same posteriors.
            With the thread, every frame's IK waits whenever the refresh holds the interpreter lock.
        goal_every: frames between in-line refreshes (threaded=False).
        calibration: {landmark: (n, 3)} positions (reach frame) to calibrate the segment lengths from, else the
            stream's first ``calibration_s`` seconds.
        ik_evaluations: the joint-angle IK's budget of model evaluations per frame (StreamIK's ``max_nfev``).
        max_gap_s: longest sampling gap bridged by interpolation (default 4 model frames).
        max_jump_s: a time step longer than this (s, either direction) starts a new segment: the buffer and
            the IK's warm start start over (``segments`` counts them).
        workspace_m: half-width of the box (world metres) outside which a landmark makes its frame a dropout
            (:mod:`humanpred.online.plausibility`).
        human_model: the HumanModel (default the bundled one).

    Attributes:
        goal_error: None, or the message of the worker's last failed refresh (the posterior then stays the
            last good one, and its age grows).
        goal_worker_kind: the worker that ran (``"thread"`` or ``"process"``), None before the first one.
        frames: the frame -> state rules (:class:`~humanpred.online.frame_state.FrameState`): its
            ``dropouts`` count implausible frames by reason, its ``unknown`` holds ignored landmark names.
        stage_times: the latency records (:class:`~humanpred.online.stats.StageTimes`, bounded).
    """

    def __init__(self, model: Any, goals: Any = None, goal_prior: Any = None, every: int = 4,
                 reach_frame: tuple[np.ndarray, np.ndarray] | None = None, *, horizon: int = 30,
                 fps: float | None = None, goals_in: str = "reach", goal_horizon: int = DEFAULT_GOAL_HORIZON,
                 tau: float = DEFAULT_TAU, goal_method: str = "linearized", onset_normalization: bool = False,
                 threaded: bool = True, goal_every: int = 12, calibration: Mapping[str, np.ndarray] | None = None,
                 calibration_s: float = 1.0, max_gap_s: float | None = None, human_model: Any = None,
                 goal_likelihood: str = "auto", endpoint_model: Any = None, endpoint_tau: float = 1.0,
                 ik_evaluations: int = STREAM_IK_EVALUATIONS, goal_worker: str = "auto",
                 max_jump_s: float = DEFAULT_MAX_JUMP_S, workspace_m: float = WORKSPACE_M,
                 method: str = "multistep") -> None:
        self.dynamics, self.representation, self.fps, meta = _load_model(model, fps)
        self.endpoint = resolve_endpoint_model(endpoint_model, meta, self.fps, goal_likelihood)
        if goal_likelihood == "auto":
            goal_likelihood = "endpoint" if self.endpoint is not None else "cost"
        self.goal_likelihood = goal_likelihood
        if not endpoint_tau > 0:
            raise InputError(f"endpoint_tau must be > 0, got {endpoint_tau}")
        self.endpoint_tau = float(endpoint_tau)
        if int(every) < 1 or int(horizon) < 1 or int(goal_every) < 1:
            raise InputError(f"every, horizon and goal_every must be >= 1, got {every}, {horizon}, {goal_every}")
        if goals_in not in ("reach", "world"):
            raise InputError(f"goals_in must be 'reach' or 'world', got {goals_in!r}")
        if not tau > 0:
            raise InputError(f"tau must be > 0, got {tau}")
        self.every, self.horizon, self.goal_every = int(every), int(horizon), int(goal_every)
        self.T, self.dim = int(self.dynamics.history), int(self.dynamics.dim_)
        self._goals_raw = None if goals is None else check_goals(goals)
        self.goals_in = goals_in
        self.prior = None if goals is None else check_prior(goal_prior, len(self._goals_raw))
        self.tau, self.onset_normalization, self.threaded = float(tau), bool(onset_normalization), bool(threaded)
        if goal_worker not in GOAL_WORKERS:
            raise InputError(f"goal_worker must be one of {', '.join(GOAL_WORKERS)}, got {goal_worker!r}")
        self.goal_worker = goal_worker
        self.goal_worker_kind: str | None = None  # "thread" or "process" once the worker has started
        self.frame_tf = ReachFrame() if reach_frame is None else ReachFrame(*reach_frame)
        self.human_model = human_model
        self.ik: StreamIK | None = None
        if self.representation == "joint_angles":
            from humanpred.representation import default_model

            self.human_model = human_model or default_model()
            self.ik = StreamIK(self.human_model, fps=self.fps, calibration_s=calibration_s, calibration=calibration,
                               max_nfev=ik_evaluations)
        self.method = check_method(method, self.representation, self._goals_raw is not None)
        self.replan = None if method == "multistep" else OnlineReplanner(
            self.dynamics, self.representation, method, self.horizon, self.human_model)
        self.frames = FrameState(self.representation, self.dim, self.frame_tf, self.ik, Plausibility(workspace_m))
        self.goal_costs = None
        if self._goals_raw is not None:
            # its own kinematics buffers: a worker thread's refresh must not write into the stream IK's
            self.goal_costs = GoalCosts(self.dynamics, self.representation, horizon=goal_horizon, method=goal_method,
                                        model=None if self.human_model is None else self.human_model.copy())
        self.buffer = ResampledBuffer(self.fps, self.dim, capacity=max(4 * self.T, 64), max_gap_s=max_gap_s,
                                      max_jump_s=max_jump_s)
        self.stage_times = StageTimes()
        self._lock = threading.Lock()
        self._latest: Prediction | None = None
        self._worker: ThreadWorker | ProcessWorker | None = None
        self._epoch = 0  # counts resets; a worker's job carries it (see _refresh_job)
        self._job_epoch: int | None = None  # the epoch of the worker's last job (in the worker's copy)
        self.reset()

    # ---- state -------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Start over: a new reach frame (unless given), new calibration, empty buffer, prior posterior.
        A worker process stays (forking again would cost a late frame): it resets its goal state at its next
        job, whose epoch differs, and results of the old epoch are dropped."""
        if not isinstance(self._worker, ProcessWorker):
            self.stop()
        self._epoch += 1
        self.frame_tf.reset()
        if self.ik is not None:
            self.ik.reset()
        if self.replan is not None:
            self.replan.reset()
        self.frames.reset()
        self.buffer.reset()
        self.n_frames = 0
        self.goals: np.ndarray | None = None
        self._post: dict[str, Any] | None = None  # the newest posterior and what came with it
        self.goal_error: str | None = None  # the last failed refresh of the worker, if any
        self._reset_goal_state()
        with self._lock:
            self._latest = None

    def _reset_goal_state(self) -> None:
        """What a refresh carries from one to the next: V_g(S), the last refresh's grid frame, the warm starts."""
        self._v_s: np.ndarray | None = None  # V_g(S), the onset window's goal costs
        self._last_goal_grid = -(10**9)
        if self.goal_costs is not None:
            self.goal_costs.reset()

    def stop(self) -> None:
        """Stop the goal-inference worker (it restarts with the next push)."""
        if self._worker is not None:
            self._worker.stop()
            self._worker = None

    def latest(self) -> Prediction | None:
        """The newest Prediction (thread-safe)."""
        with self._lock:
            return self._latest

    def _record(self, stage: str, ms: float) -> None:
        self.stage_times.record(stage, ms)

    def latency_summary(self) -> dict[str, dict[str, float]]:
        """Stage -> {"p50", "p99" (ms, over the newest samples), "n" (all)} since the predictor was made."""
        return self.stage_times.summary()

    @property
    def segments(self) -> int:
        """Segments started by a jump in time since the last reset."""
        return self.buffer.segments

    # ---- one frame ----------------------------------------------------------------------------------
    def push(self, frame: Any, t: float, predict: bool | None = None) -> Prediction | None:
        """Add one frame at time ``t`` (s); a Prediction every ``every`` frames (``predict=None``), at this
        frame (True) or not (False), else None."""
        t_start = time.perf_counter()
        lat: dict[str, float] = {}
        state = self.frames(frame, lat)
        if self.goals is None and self._goals_raw is not None and (self.goals_in == "reach" or self.frame_tf.fixed):
            self.goals = self._goals_raw if self.goals_in == "reach" else self.frame_tf.apply(self._goals_raw)
        t0 = time.perf_counter()
        segments = self.buffer.segments
        self.buffer.push(t, state)
        lat["buffer"] = 1e3 * (time.perf_counter() - t0)
        if self.buffer.segments != segments:  # a jump in time: the warm starts belong to the old segment
            self._new_segment()
        i = self.n_frames
        self.n_frames += 1
        for k, v in lat.items():
            self._record(k, v)
        if predict is False or (predict is None and (i + 1) % self.every):
            return None
        pred = self._predict(i, float(t), lat)
        lat["total"] = 1e3 * (time.perf_counter() - t_start)
        self._record("total", lat["total"])
        pred.latency_ms = lat
        with self._lock:
            self._latest = pred
        return pred

    def _new_segment(self) -> None:
        if self.ik is not None:
            self.ik.restart()
        if self.replan is not None:
            self.replan.reset()
        self._last_goal_grid = -(10**9)

    def _predict(self, i: int, t: float, lat: dict[str, float]) -> Prediction:
        calibrated = self.ik.calibrated if self.ik is not None else True
        window, why = self.buffer.window(self.T)
        if window is None:
            return Prediction(frame=i, t=t, ok=False, message=why, calibrated=calibrated)
        pred = Prediction(frame=i, t=t, ok=True, window=window,
                          window_t=self.buffer.grid_time(self.buffer.n_grid - 1), calibrated=calibrated)
        if self.goals is not None:
            L = self.endpoint.window if self.endpoint is not None and "endpoint" in self.goal_likelihood else 0
            goal_window = window if L <= self.T else self.buffer.window(L)[0]
            if goal_window is not None:  # else the posterior keeps its last refresh (and says its age)
                self._goal_step(goal_window, t)
            self._attach_posterior(pred, lat)
        t0 = time.perf_counter()
        if self.replan is None:
            pred.states, pred.variance = self.dynamics.rollout(window, self.horizon)
            stage = "rollout"
        else:
            assert self.goals is not None and self.prior is not None
            self.replan.predict(pred, window, self.buffer.n_grid - 1, self.goals, self.prior)
            stage = "replan"
        lat[stage] = 1e3 * (time.perf_counter() - t0)
        t0 = time.perf_counter()
        pred.joints = joint_positions(self.representation, pred.states, self.human_model)
        lat["fk"] = 1e3 * (time.perf_counter() - t0)
        for k in (stage, "fk"):
            self._record(k, lat[k])
        return pred

    # ---- goal inference ------------------------------------------------------------------------------
    def _at_rest(self, window: np.ndarray) -> bool:
        w = joint_positions(self.representation, window[-6:], self.human_model)["wrist"]
        return float(np.linalg.norm(w[-1] - w[0])) * self.fps / (len(w) - 1) < ONSET_SPEED

    def _refresh(self, window: np.ndarray, t: float, grid: int) -> dict[str, Any]:
        """One posterior refresh for the window ending at grid frame ``grid`` (time t)."""
        assert self.goal_costs is not None and self.goals is not None and self.prior is not None
        t0 = time.perf_counter()
        shift = max(0, grid - self._last_goal_grid)
        out = self.goal_costs(window, self.goals, shift=shift)
        self._last_goal_grid = grid
        v_q = out["cost"]
        if self._v_s is None or self._at_rest(window):
            self._v_s = v_q.copy()  # at rest the reach has not started: S = Q, posterior = prior
        v_s = self._v_s if self.onset_normalization else np.zeros_like(v_q)
        cost = np.zeros_like(v_q)  # -log likelihood of each goal, temperatures applied
        if "cost" in self.goal_likelihood:
            cost += (v_q - v_s) / self.tau
        if "endpoint" in self.goal_likelihood:
            assert self.endpoint is not None
            wrist = joint_positions(self.representation, window[-self.endpoint.window :], self.human_model)["wrist"]
            cost += self.endpoint.cost(wrist, self.goals) / self.endpoint_tau
        post = posterior(cost, np.zeros_like(cost), self.prior, 1.0)
        trajs = out["trajectories"]
        return {"posterior": post, "t": t, "wall": time.perf_counter(), "trajectories": trajs,
                "map": int(np.argmax(post)), "mixture": np.einsum("k,khd->hd", post, trajs),
                "ms": 1e3 * (time.perf_counter() - t0), "cost": v_q, "neg_log_likelihood": cost}

    def _goal_step(self, window: np.ndarray, t: float) -> None:
        grid = self.buffer.n_grid
        if not self.threaded:
            if self._post is None or grid - self._last_goal_grid >= self.goal_every:
                self._post = self._refresh(window, t, grid)
                self._record("goal_inference", self._post["ms"])
            return
        self.start_worker()
        assert self._worker is not None
        self._worker.submit((window.copy(), t, grid, self.goals, self._epoch))

    def start_worker(self) -> None:
        """Start the goal-inference worker now (else the first refresh starts it): a server calls it before it
        opens sockets, which a forked worker would otherwise inherit (and keep open after the server closes
        them). Nothing happens without goals or with ``threaded=False``."""
        if self._worker is None and self.threaded and self._goals_raw is not None:
            self.goal_worker_kind = resolve_worker(self.goal_worker)
            self._worker = make_worker(self.goal_worker_kind, self._refresh_job)

    def _refresh_job(self, window: np.ndarray, t: float, grid: int, goals: np.ndarray, epoch: int
                     ) -> dict[str, Any]:
        """The worker's refresh: the goal state starts over when the job is of a new epoch (a reset)."""
        if self._job_epoch != epoch:
            self._job_epoch = epoch
            self._reset_goal_state()
        self.goals = goals
        return {**self._refresh(window, t, grid), "epoch": epoch}

    def _collect(self) -> None:
        """Take the worker's newest posterior, if it has one."""
        post = None if self._worker is None else self._worker.poll()
        if post is not None and post.get("epoch", self._epoch) != self._epoch:
            return  # computed before the last reset
        if post is not None and "error" in post:
            self.goal_error = post["error"]  # the posterior stays the last good one (its age says so)
        elif post is not None:
            self._post = post
            self._record("goal_inference", post["ms"])

    def wait_for_posterior(self, timeout_s: float = 10.0) -> bool:
        """Block until the worker has no job pending and a posterior exists (tests, end of a replay)."""
        if self._worker is not None and not wait_idle(self._worker, timeout_s):
            return False
        self._collect()
        return self._post is not None

    def _attach_posterior(self, pred: Prediction, lat: dict[str, float]) -> None:
        self._collect()
        post = self._post
        if post is None:
            return
        pred.goal_posterior = post["posterior"]
        pred.posterior_t = post["t"]
        pred.posterior_age_s = time.perf_counter() - post["wall"]
        pred.goal_trajectories = post["trajectories"]
        pred.map_goal = post["map"]
        pred.mixture = post["mixture"]
        lat["goal_inference"] = post["ms"]
