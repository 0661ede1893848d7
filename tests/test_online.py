"""humanpred.online: the resampling buffer, the stream IK, goal inference, the OnlinePredictor, the protocol."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from humanpred.data.sources import open_dataset
from humanpred.errors import InputError, NumericalError
from humanpred.kinematics.ik import fit_ik
from humanpred.online import OnlinePredictor, ResampledBuffer, calibrate_tau, posterior
from humanpred.online.goals import GoalCosts, distractor_goals, nearest_goal, velocity_ray_goal
from humanpred.online.plausibility import WORKSPACE_M, Plausibility
from humanpred.online.protocol import (
    MAX_ABS_TIME_S,
    MAX_LINE_BYTES,
    MESSAGE_TYPES,
    ProtocolError,
    decode,
    encode,
    frame_message,
    nesting_depth,
    parse_address,
)
from humanpred.online.reach_frame import IK_LANDMARKS, ReachFrame, StreamIK
from humanpred.online.replay import clip_frames, state_frames
from humanpred.representation import default_model, joint_positions
from humanpred.trajopt import TrajOptProblem, solve, state_goal

FPS = 120.0
IDENTITY = (np.zeros(3), np.eye(3))


@pytest.fixture(scope="module")
def fitted(small_gps) -> dict:
    """gp_multistep on a few synthetic reaches per representation (tests/conftest.py: small_gps)."""
    return small_gps


def _replay(online: OnlinePredictor, frames) -> list:
    out = []
    for f, t in frames:
        r = online.push(f, t)
        if r is not None:
            out.append(r)
    return out


# ---- buffer ----------------------------------------------------------------------------------------
def test_buffer_passes_grid_samples_exactly_and_interpolates_irregular_ones():
    buf = ResampledBuffer(FPS, 2)
    x = np.random.default_rng(0).normal(size=(30, 2))
    for i, s in enumerate(x):
        buf.push(i / FPS, s)
    w, why = buf.window(10)
    assert why == "" and np.array_equal(w, x[-10:])
    # a linear motion sampled at jittered times: resampled values are exact on the grid
    buf = ResampledBuffer(FPS, 2)
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.5, 1.5, 60)) / FPS
    t -= t[0]
    for ti in t:
        buf.push(ti, np.array([2.0 * ti + 1.0, -ti]))
    w, _ = buf.window(12)
    tg = buf.grid_time(buf.n_grid - 1) - np.arange(11, -1, -1) / FPS
    np.testing.assert_allclose(w, np.column_stack([2 * tg + 1, -tg]), atol=1e-12)


def test_buffer_bridges_a_dropped_frame_but_reports_a_long_gap_and_rejects_nan_and_time_reversal():
    buf = ResampledBuffer(FPS, 1)
    for i in range(20):
        if i != 12:  # one dropped frame: interpolated
            buf.push(i / FPS, [float(i)])
    w, _ = buf.window(10)
    np.testing.assert_allclose(w[:, 0], np.arange(10, 20))
    buf.push(40 / FPS, [40.0])  # 20 frames of silence, then frames again
    w, why = buf.window(10)
    assert w is None and "not enough history" in why and "gap" in why
    for i in range(41, 49):
        buf.push(i / FPS, [float(i)])
    assert buf.window(10)[0] is None  # 9 frames after the gap
    buf.push(49 / FPS, [49.0])
    np.testing.assert_allclose(buf.window(10)[0][:, 0], np.arange(40, 50))
    assert buf.push(49.5 / FPS, [np.nan]) == 0 and buf.push(45 / FPS, [1.0]) == 0
    assert buf.rejected == {"NaN or inf in the state": 1, "time not increasing": 1}
    with pytest.raises(InputError, match="1 values|holds 1"):
        buf.push(60 / FPS, [1.0, 2.0])


# ---- reach frame and stream IK ----------------------------------------------------------------------
def test_reach_frame_is_the_datasets(hdm05_dir):
    from humanpred.data.mocap import load_clips, reach_frame

    clip = load_clips(hdm05_dir / "grabHighR" / "HDM_mm_grabHighR_018_120.amc")[0]
    frame = next(clip_frames(clip))[0]
    rf = ReachFrame()
    assert rf.observe(frame)
    o, R, _ = reach_frame(clip, 0)
    assert np.array_equal(rf.origin, o) and np.array_equal(rf.R, R)
    with pytest.raises(InputError, match="orthonormal"):
        ReachFrame(np.zeros(3), 2 * np.eye(3))


def test_stream_ik_matches_offline_fit_ik_after_calibration():
    model = default_model()
    data = open_dataset("synthetic-reaches", "joint_angles", n_trajectories=3)
    Q = data.trajectories[0]
    P = model.frame_positions(Q, IK_LANDMARKS)
    targets = {f: P[:, k] for k, f in enumerate(IK_LANDMARKS)}
    offline = fit_ik(model, targets).q
    ik = StreamIK(model, fps=FPS, calibration_s=0.1)
    online = np.array([ik.solve({f: P[i, k] for k, f in enumerate(IK_LANDMARKS)})[0] for i in range(len(Q))])
    assert ik.calibrated
    n = ik.n_calib
    # the same per-frame problem warm-started the same way: differences only from the lengths' median set
    np.testing.assert_allclose(online[n:], offline[n:], atol=1e-4)
    wrist_on = model.frame_positions(online, ("wrist",))[:, 0]
    assert np.abs(wrist_on - P[:, IK_LANDMARKS.index("wrist")]).max() < 2e-3
    q, info = ik.solve({f: np.full(3, np.nan) for f in IK_LANDMARKS})
    assert q is None and info["converged"] == 0.0


def test_stream_ik_keeps_its_evaluation_budget_after_the_cold_first_frame():
    model = default_model()
    data = open_dataset("synthetic-reaches", "joint_angles", n_trajectories=9)
    P = model.frame_positions(data.trajectories[8], IK_LANDMARKS)
    frames = [{f: P[i, k] for k, f in enumerate(IK_LANDMARKS)} for i in range(len(P))]
    ik = StreamIK(model, fps=FPS, calibration_s=0.05, max_nfev=3)
    infos = [ik.solve(f)[1] for f in frames]
    assert infos[0]["nfev"] > 3  # the cold start from the neutral pose is not cut short
    assert max(i["nfev"] for i in infos[1:]) <= 3
    # cut short at the start, the warm start catches up: the wrist tracks its target within 1 mm later on
    assert max(i["residual_m"] for i in infos[20:]) < 1e-3
    assert not all(i["converged"] for i in infos)  # some frame did stop at the budget
    with pytest.raises(InputError, match="max_nfev"):
        StreamIK(model, max_nfev=1)


# ---- replay equals the offline predictor -------------------------------------------------------------
@pytest.mark.parametrize("rep", ["wrist", "arm"])
def test_replay_predictions_equal_the_offline_predictor_exactly(fitted, rep):
    pred, data = fitted[rep]
    traj = data.trajectories[8]
    online = OnlinePredictor(pred, fps=data.fps, reach_frame=IDENTITY, every=3)
    out = _replay(online, state_frames(rep, traj, data.fps))
    assert len(out) == len(traj) // 3
    assert [r.ok for r in out[:3]] == [False, False, False] and "not enough history" in out[0].message
    ok = [r for r in out if r.ok]
    assert len(ok) == len(out) - 3
    for r in ok:
        past = traj[r.frame - 9 : r.frame + 1]
        assert np.array_equal(r.window, past)
        assert np.array_equal(r.states, pred.predict(past, 30))
    assert online.latest() is out[-1]


def test_replay_of_an_hdm05_clip_equals_the_dataset_windows(hdm05_dir, fitted):
    from humanpred.data.mocap import build_dataset, load_clips

    pred, _ = fitted["arm"]
    clip = load_clips(hdm05_dir / "grabHighR" / "HDM_mm_grabHighR_018_120.amc")[0]
    ds = build_dataset([clip], "arm")
    info = ds.meta["trajectories"][0]
    online = OnlinePredictor(pred, fps=clip.fps, every=4)  # the reach frame fixed at the first pushed frame
    out = _replay(online, clip_frames(clip, info["start"], info["stop"]))
    traj = ds.trajectories[0]
    ok = [r for r in out if r.ok]
    assert len(ok) > 10
    for r in ok:
        past = traj[r.frame - 9 : r.frame + 1]
        # equal to rounding: the dataset moves the whole clip into the reach frame in one matrix product,
        # the stream one frame at a time (BLAS may round the last bit differently)
        np.testing.assert_allclose(r.window, past, rtol=0, atol=1e-12)
        np.testing.assert_allclose(r.states, pred.predict(past, 30), rtol=0, atol=1e-9)


def test_joint_angle_replay_matches_offline_within_tolerance(fitted):
    """Landmarks in, warm-started IK: the predicted wrist is within 5 mm of the offline prediction made on the
    offline IK of the same landmarks (fit_ik, what the dataset builder does; it takes the segment lengths from
    the whole reach, the stream from its first 0.05 s here)."""
    pred, data = fitted["joint_angles"]
    model = default_model()
    P = model.frame_positions(data.trajectories[8], IK_LANDMARKS)
    Q = fit_ik(model, {f: P[:, k] for k, f in enumerate(IK_LANDMARKS)}).q
    online = OnlinePredictor(pred, fps=data.fps, reach_frame=IDENTITY, every=4, calibration_s=0.05)
    ok = [r for r in _replay(online, state_frames("joint_angles", data.trajectories[8], data.fps)) if r.ok]
    assert len(ok) > 10 and all(r.calibrated for r in ok)
    worst = 0.0
    for r in ok:
        off = joint_positions("joint_angles", pred.predict(Q[r.frame - 9 : r.frame + 1], 30))["wrist"]
        worst = max(worst, float(np.abs(off - r.joints["wrist"]).max()))
    assert worst < 5e-3, worst
    # goal inference (maybe in a worker thread) evaluates kinematics in buffers of its own, not the IK's
    with_goals = OnlinePredictor(pred, goals=[[0.4, -0.2, 0.3]], fps=data.fps, every=4)
    assert with_goals.goal_costs.model.data is not with_goals.ik.model.data
    assert with_goals.goal_costs.model.model is with_goals.ik.model.model  # the same (read-only) URDF model
    # a joint-angle vector stream is the offline predictor exactly
    online = OnlinePredictor(pred, fps=data.fps, every=4)
    for r in [r for r in _replay(online, ((q, i / data.fps) for i, q in enumerate(Q))) if r.ok]:
        assert np.array_equal(r.states, pred.predict(Q[r.frame - 9 : r.frame + 1], 30))


# ---- bad streams --------------------------------------------------------------------------------------
def test_irregular_dropped_and_nan_frames_never_crash_nor_give_a_wrong_window(fitted):
    pred, data = fitted["arm"]
    traj = data.trajectories[8]
    rng = np.random.default_rng(3)
    online = OnlinePredictor(pred, fps=data.fps, reach_frame=IDENTITY, every=2)
    out, used_t, used_x, source = [], [], [], []
    for i, (f, t) in enumerate(state_frames("arm", traj, data.fps)):
        if 40 <= i < 60:
            continue  # a 20-frame dropout
        t = t + rng.uniform(-0.2, 0.2) / data.fps  # jittered timestamps
        if i % 7 == 3:
            f = {**f, "elbow": np.array([np.nan, 0.0, 0.0])}  # a NaN joint: the frame is not used
        else:
            used_t.append(t)
            used_x.append(traj[i])
        if i == 80:
            r = online.push(f, t - 0.2)  # a small step back in time: ignored
            source.append(i)
            if r is not None:
                assert not r.ok or r.window_t < t
                out.append(r)
        r = online.push(f, t)
        source.append(i)
        if r is not None:
            out.append(r)
    assert online.buffer.rejected["time not increasing"] == 1 and online.buffer.rejected["NaN or inf in the state"] > 5
    after_gap = [r for r in out if 60 <= source[r.frame] < 69]
    assert after_gap and all(not r.ok and "not enough history" in r.message for r in after_gap)
    ok = [r for r in out if r.ok]
    assert len(ok) > 20
    used_t, used_x = np.array(used_t), np.array(used_x)
    ref = ResampledBuffer(data.fps, 9, capacity=1000)
    for t, x in zip(used_t, used_x, strict=True):
        ref.push(t, x)
    reference = np.array([np.full(9, np.nan) if s is None else s for s in ref.states])
    for r in ok:
        assert np.all(np.isfinite(r.states))
        # the window is the accepted samples resampled at the grid times, exactly: the dropped, NaN and
        # out-of-order frames left no trace (a buffer given only the accepted samples has the same window)
        assert r.t - 4 / data.fps < r.window_t <= r.t + 1e-9  # never more than the bridged gap behind
        k = int(round((r.window_t - used_t[0]) * data.fps))
        np.testing.assert_allclose(r.window, reference[k - 9 : k + 1], rtol=0, atol=1e-12)
        tg = r.window_t - np.arange(9, -1, -1) / data.fps  # and near the samples
        linear = np.column_stack([np.interp(tg, used_t, used_x[:, j]) for j in range(9)])
        assert np.abs(r.window - linear).max() < 0.02  # this noisy, jittered arm: splines ring by ~1 cm
    n = online.frames.dropouts["a needed landmark missing"]
    online.push({"wrist": np.zeros(3), "nose": np.zeros(3)}, 99.0)  # no shoulder, elbow: a dropout
    assert online.frames.dropouts["a needed landmark missing"] == n + 1 and online.frames.unknown == {"nose"}
    with pytest.raises(InputError, match="joint_angles model only"):
        online.push(np.zeros(17), 99.0)


# ---- goal inference -------------------------------------------------------------------------------------
def test_linearized_goal_cost_reaches_the_goal_and_is_close_to_the_full_trajopt(fitted):
    pred, data = fitted["wrist"]
    traj, goal = data.trajectories[8], data.goals[8]
    past = traj[: len(traj) // 2]
    goals = distractor_goals(goal, 4, np.random.default_rng(0))
    lin = GoalCosts(pred.dynamics, "wrist", horizon=20)(past, goals)
    np.testing.assert_allclose(lin["trajectories"][:, -1, :], goals, atol=1e-9)  # linear constraint: exact
    # a goal where the rollout ends costs what the rollout costs (no step needed), in both methods
    end = pred.dynamics.rollout(past, 20)[0][-1]
    goals = np.vstack([goals, end])
    lin = GoalCosts(pred.dynamics, "wrist", horizon=20)(past, goals)
    full = GoalCosts(pred.dynamics, "wrist", horizon=20, method="trajopt")(past, goals)
    assert full["success"].all()
    assert np.argmin(lin["cost"]) == np.argmin(full["cost"]) == 5
    assert lin["cost"][5] == pytest.approx(full["cost"][5], rel=1e-3)
    assert np.all(full["cost"][:5] > full["cost"][5]) and np.all(lin["cost"][:5] > lin["cost"][5])
    ref = solve(TrajOptProblem(pred.dynamics, past, 20, goal=state_goal("wrist", 3, goals[0])))
    assert full["cost"][0] == pytest.approx(ref.cost, rel=1e-6)


def test_posterior_formula_prior_and_tau_calibration():
    v_q, v_s = np.array([1.0, 2.0, 4.0]), np.array([0.5, 0.5, 3.0])
    prior = np.array([0.5, 0.25, 0.25])
    p = posterior(v_q, v_s, prior, tau=2.0)
    ref = prior * np.exp(-(v_q - v_s) / 2.0)
    np.testing.assert_allclose(p, ref / ref.sum())
    np.testing.assert_allclose(posterior(v_q, v_s, prior, 1e6), prior, atol=1e-5)
    # cases where the true goal's cost is lower by a margin of about 2: the best tau is of that order
    rng = np.random.default_rng(0)
    cases = [rng.normal(0, 1, 5) + np.r_[0.0, 2.0, 2.0, 2.0, 2.0] for _ in range(300)]
    tau, taus, score = calibrate_tau(cases, [0] * len(cases))
    assert 0.3 < tau < 3.0 and score.max() > score[0] and score.max() > score[-1]
    with pytest.raises(InputError, match="tau"):
        posterior(v_q, v_s, prior, 0.0)


def test_baselines():
    goals = np.array([[1.0, 0, 0], [0, 1.0, 0], [0.2, 0.1, 0]])
    assert nearest_goal(np.zeros(3), goals) == 2
    assert velocity_ray_goal(np.zeros(3), np.array([0, 1.0, 0]), goals) == 1
    assert velocity_ray_goal(np.zeros(3), np.zeros(3), goals) == 2


def test_online_goal_posterior_in_a_worker_thread_finds_the_true_goal(fitted):
    pred, data = fitted["wrist"]
    traj, goal = data.trajectories[8], data.goals[8]
    goals = distractor_goals(goal, 4, np.random.default_rng(5))
    online = OnlinePredictor(pred, goals=goals, fps=data.fps, reach_frame=IDENTITY, every=4, threaded=True)
    seen, done = [], threading.Event()

    def read() -> None:
        while not done.is_set():
            seen.append(online.latest())
            done.wait(0.001)

    reader = threading.Thread(target=read)
    reader.start()
    out = _replay(online, state_frames("wrist", traj, data.fps))
    done.set()
    reader.join()
    assert online.wait_for_posterior(10.0)
    online.stop()
    last = online.latest()
    assert last is out[-1] and any(s is not None for s in seen)
    with_post = [r for r in out if r.goal_posterior is not None]
    assert with_post and all(r.posterior_age_s >= 0 and abs(r.goal_posterior.sum() - 1) < 1e-9 for r in with_post)
    sync = OnlinePredictor(pred, goals=goals, fps=data.fps, reach_frame=IDENTITY, every=4, threaded=False)
    final = [r for r in _replay(sync, state_frames("wrist", traj, data.fps)) if r.goal_posterior is not None][-1]
    assert final.map_goal == 0 and final.goal_trajectories.shape == (5, 30, 3)
    np.testing.assert_allclose(final.mixture, np.einsum("k,khd->hd", final.goal_posterior, final.goal_trajectories))


@pytest.mark.parametrize("worker", ["thread", "process"])
def test_goal_worker_thread_and_process_give_the_in_line_posteriors(fitted, worker):
    """Waiting for the worker after each prediction makes it deterministic: each refresh is then the in-line
    refresh of the same window (threaded=False, goal_every = every)."""
    import os

    pred, data = fitted["wrist"]
    traj, goal = data.trajectories[8], data.goals[8]
    goals = distractor_goals(goal, 4, np.random.default_rng(5))
    frames = list(state_frames("wrist", traj, data.fps))
    online = OnlinePredictor(pred, goals=goals, fps=data.fps, reach_frame=IDENTITY, every=4, goal_worker=worker)

    def run() -> list[np.ndarray]:
        got = []
        for f, t in frames:
            r = online.push(f, t)
            if r is not None and r.ok:
                assert online.wait_for_posterior(20.0)
                got.append(online._post["posterior"])
                if worker == "process":
                    assert online._worker._proc.pid != os.getpid() and online._worker._proc.is_alive()
        return got

    got = run()
    pid = online._worker._proc.pid if worker == "process" else None
    online.reset()  # a process worker stays, and starts its goal state over at the next job
    again = run()
    if worker == "process":
        assert online._worker._proc.pid == pid
    online.stop()
    sync = OnlinePredictor(pred, goals=goals, fps=data.fps, reach_frame=IDENTITY, every=4, threaded=False,
                           goal_every=4)
    want = [r.goal_posterior for r in _replay(sync, frames) if r.ok]
    assert len(got) == len(want) > 10
    np.testing.assert_allclose(np.array(got), np.array(want), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.array(again), np.array(want), rtol=1e-12, atol=1e-15)
    assert online.goal_worker_kind == worker
    with pytest.raises(InputError, match="goal_worker"):
        OnlinePredictor(pred, goals=goals, fps=data.fps, goal_worker="gpu")


def _slow_refresh(x: np.ndarray, i: int) -> dict:
    import time as _time

    _time.sleep(0.3)
    return {"i": i, "n": int(x.size)}


@pytest.mark.parametrize("kind", ["thread", "process"])
def test_a_slow_worker_never_blocks_submit_and_computes_the_newest_job(kind):
    import time as _time

    from humanpred.online.worker import make_worker, wait_idle

    w = make_worker(kind, _slow_refresh)
    big = np.zeros(20_000)  # 160 kB a job: 400 of them would fill any pipe many times over
    t0 = _time.perf_counter()
    for i in range(400):
        w.submit((big, i))
    assert _time.perf_counter() - t0 < 0.5  # a pipe that filled up would block here for minutes
    assert wait_idle(w, 5.0)
    out = w.poll()
    w.stop()
    assert out == {"i": 399, "n": 20_000}  # the first job, then only the newest: never a backlog


def test_the_auto_worker_forks_only_a_single_threaded_process(monkeypatch):
    import threading as th

    from humanpred.online import worker as wk

    monkeypatch.setattr(wk.mp, "get_all_start_methods", lambda: ["fork", "spawn"])
    monkeypatch.setattr(th, "active_count", lambda: 1)
    assert wk.resolve_worker("auto") == "process"
    monkeypatch.setattr(th, "active_count", lambda: 2)  # e.g. stream --publish's thread
    assert wk.resolve_worker("auto") == "thread"
    monkeypatch.setattr(th, "active_count", lambda: 1)
    monkeypatch.setattr(wk.mp, "get_all_start_methods", lambda: ["spawn"])  # Windows
    assert wk.resolve_worker("auto") == "thread"
    assert wk.resolve_worker("process") == "process" and wk.resolve_worker("thread") == "thread"
    with pytest.raises(InputError, match="fork"):
        wk.ProcessWorker(lambda: {})


@pytest.mark.parametrize("worker", ["thread", "process"])
def test_a_failing_refresh_in_the_worker_is_reported_not_raised(fitted, worker):
    pred, data = fitted["wrist"]
    traj, goal = data.trajectories[8], data.goals[8]
    online = OnlinePredictor(pred, goals=distractor_goals(goal, 4, np.random.default_rng(5)), fps=data.fps,
                             reach_frame=IDENTITY, every=4, goal_worker=worker)

    class Broken:  # GoalCosts whose every refresh fails (inherited by the forked process)
        def reset(self) -> None:
            pass

        def __call__(self, *args, **kwargs):
            raise NumericalError("the kernel matrix is not positive definite")

    online.goal_costs = Broken()
    out = _replay(online, state_frames("wrist", traj, data.fps))
    assert online.wait_for_posterior(20.0) is False  # no posterior ever came
    assert "NumericalError" in online.goal_error and "positive definite" in online.goal_error
    assert all(r.goal_posterior is None for r in out) and sum(r.ok for r in out) > 10
    online.stop()


# ---- protocol --------------------------------------------------------------------------------------------
def test_protocol_round_trip_versions_and_loopback_only():
    line = frame_message(0.5, {"wrist": np.array([0.1, np.nan, 0.3])})
    msg = decode(line)
    assert msg["type"] == "frame" and msg["t"] == 0.5 and np.isnan(msg["landmarks"]["wrist"][1])
    assert decode(encode({"type": "reset"}))["type"] == "reset"
    with pytest.raises(ProtocolError, match="line 7.*'v'"):
        decode(b'{"v": 2, "type": "frame"}', 7)
    with pytest.raises(ProtocolError, match="'t'"):
        decode(b'{"v": 1, "type": "frame", "landmarks": {"wrist": [0, 0, 0]}}')
    with pytest.raises(ProtocolError, match="landmarks.wrist"):
        decode(b'{"v": 1, "type": "frame", "t": 0, "landmarks": {"wrist": [0, 0]}}')
    with pytest.raises(ProtocolError, match="not JSON"):
        decode(b"{nope")
    assert parse_address("127.0.0.1:5555") == ("127.0.0.1", 5555)
    with pytest.raises(InputError, match="loopback"):
        parse_address("0.0.0.0:5555")
    with pytest.raises(InputError, match="HOST:PORT"):
        parse_address("5555")


# ---- strict decoding, segments, plausibility, staying current ---------------------------------------------
_json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**30, 10**30) | st.floats(allow_nan=False) | st.text(max_size=8),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=4),
    max_leaves=30)


@settings(max_examples=300, deadline=None)
@given(body=st.dictionaries(st.sampled_from(["v", "type", "t", "landmarks", "q", "x"]), _json_values, max_size=6))
def test_decode_accepts_only_valid_frames_and_raises_only_protocol_errors(body):
    line = json.dumps(body).encode()
    try:
        msg = decode(line, 3, "conn 1")
    except ProtocolError as exc:
        assert "conn 1 message line 3" in str(exc)
        return
    assert type(body["v"]) is int and body["v"] == 1 and body["type"] in MESSAGE_TYPES
    if msg["type"] == "frame":
        assert isinstance(msg["t"], float) and abs(msg["t"]) <= MAX_ABS_TIME_S
        for v in msg.get("landmarks", {}).values():
            assert v.shape == (3,) and v.dtype == np.float64


@settings(max_examples=200, deadline=None)
@given(raw=st.binary(max_size=300))
def test_decode_of_arbitrary_bytes_raises_only_protocol_errors(raw):
    try:
        decode(raw)
    except ProtocolError:
        pass


def test_decode_refuses_what_is_not_strictly_version_1():
    good = {"v": 1, "type": "frame", "t": 0.5, "landmarks": {"wrist": [0.1, None, 3]}}
    assert np.isnan(decode(json.dumps(good))["landmarks"]["wrist"][1])
    bad = [({**good, "v": True}, "'v'"), ({**good, "v": 1.0}, "'v'"), ({**good, "t": True}, "'t'"),
           ({**good, "t": 2e12}, "'t'"), ({**good, "landmarks": {"wrist": ["0.3", 0, 0]}}, "landmarks.wrist"),
           ({**good, "landmarks": {"wrist": [False, 0, 0]}}, "landmarks.wrist"),
           ({**good, "landmarks": {"wrist": [[0], 0, 0]}}, "landmarks.wrist")]
    for msg, field in bad:
        with pytest.raises(ProtocolError, match=field):
            decode(json.dumps(msg), 4, "c")
    for text, why in [(b"[" * 50_000, "nested"), (b'{"v": 1, "t": ' + b"1" * 400 + b"}", "digits"),
                      (b'{"v": 1, "type": "frame", "t": NaN}', "not JSON"), (b" " * (MAX_LINE_BYTES + 1), "bytes"),
                      (b'{"v": 1, "type": "frame", "t": 1e999, "q": []}', "range")]:
        with pytest.raises(ProtocolError, match=why):
            decode(text)
    assert nesting_depth(b'{"a": "[[[[[[[[", "b": [[1]]}') == 3  # brackets in strings do not count


def test_a_jump_in_time_starts_a_new_segment_and_never_fills_a_grid():
    buf = ResampledBuffer(120.0, 3)
    for k in range(120):
        buf.push(k / 120, np.full(3, k / 120))
    assert buf.push(1e9, np.zeros(3)) == 1 and buf.segments == 1 and buf.n_grid == 1
    assert buf.push(1e9 - 0.1, np.zeros(3)) == 0 and buf.rejected["time not increasing"] == 1
    assert buf.push(5.0, np.zeros(3)) == 1 and buf.segments == 2  # a long way back: another segment
    for k in range(1, 200):  # a long dropout (NaN), then a sample: a new segment, not 200 missing grid points
        buf.push(5.0 + k / 120, np.full(3, np.nan))
    assert buf.push(5.0 + 200 / 120, np.zeros(3)) == 1 and buf.segments == 3 and buf.n_missing == 0


def test_implausible_frames_are_dropouts_and_the_reach_frame_waits_for_a_plausible_one(fitted):
    pred, data = fitted["arm"]
    online = OnlinePredictor(pred, fps=data.fps, every=4)
    frames = list(state_frames("arm", data.trajectories[8], data.fps))
    pelvis = {"pelvis": np.zeros(3), "lhip": np.array([0.0, 0.1, 0.0]), "rhip": np.array([0.0, -0.1, 0.0])}
    bad = {**frames[0][0], **pelvis, "wrist": np.array([1e6, 0.0, 0.0])}
    assert online.push(bad, 0.0) is None and not online.frame_tf.fixed
    assert online.frames.dropouts[f"a landmark outside the {WORKSPACE_M:g} m workspace"] == 1
    swapped = {**frames[1][0], **pelvis}
    swapped["elbow"] = swapped["shoulder"] + [0.0, 0.0, 0.02]  # a 2 cm upper arm
    online.push(swapped, 1 / data.fps)
    assert sum(online.frames.dropouts.values()) == 2 and not online.frame_tf.fixed
    for f, t in frames[2:40]:
        online.push({**f, **pelvis}, t)
    assert online.frame_tf.fixed and np.allclose(online.frame_tf.origin, 0.0)
    p = Plausibility()
    for f, _ in frames[:20]:
        assert p.why_not(f) == ""
    far = {**frames[20][0]}
    far["wrist"] = far["elbow"] + 1.5 * (far["wrist"] - far["elbow"])  # forearm 50 % longer than the reference
    assert "elbow-wrist" in p.why_not(far)


def test_newest_frames_keep_the_last_window_and_every_control_message():
    from humanpred.online.server import Inbound, newest_frames

    def frame(t):
        return Inbound({"type": "frame", "t": t}, 0.0, 0, 1)

    msgs = [frame(k / 100) for k in range(50)] + [Inbound({"type": "reset"}, 0.0, 0, 1)] + [frame(1.0), frame(1.01)]
    out = newest_frames(msgs, keep_s=0.1)
    ts = [m.message.get("t") for m, _ in out]
    assert ts == [k / 100 for k in range(39, 50)] + [None, 1.0, 1.01]
    assert [s for _, s in out] == [39] + [0] * 13
    assert len(newest_frames(msgs, None)) == len(msgs)


def test_a_turn_of_queued_frames_gives_one_prediction_at_the_newest_and_counts_the_skipped(fitted):
    from humanpred.online.server import Inbound
    from humanpred.online.session import StreamSessions

    pred, data = fitted["arm"]
    online = OnlinePredictor(pred, fps=data.fps, reach_frame=IDENTITY, every=4, threaded=False)
    out: list = []
    sessions = StreamSessions(online, [lambda p, line: out.append((p, decode(line)))])
    frames = list(state_frames("arm", data.trajectories[8], data.fps))
    sessions.act([Inbound({"type": "frame", "t": t, "landmarks": f}, 0.0, k, 1)
                  for k, (f, t) in enumerate(frames[:60])])
    assert len(out) == 1 and out[0][0].ok and out[0][0].t == frames[59][1]
    assert out[0][1]["skipped"] == [[0, 60 - (online.T + 1) - 1]]  # the newest window's T + 1 frames are kept
    assert out[0][1]["received"] == 59
    assert out[0][1]["session"] == 1 and out[0][1]["lag_s"] >= 0
    for k, (f, t) in enumerate(frames[60:80]):  # one frame a turn: the every-4 cadence
        sessions.act([Inbound({"type": "frame", "t": t, "landmarks": f}, 0.0, 60 + k, 1)])
    assert len(out) == 1 + 20 // 4 and all(m["skipped"] == [] for _, m in out[1:])
    assert [m["received"] for _, m in out[1:]] == [60, 64, 68, 72, 76]  # 11 frames pushed before: every 4th
    sessions.act([Inbound({"type": "end"}, 0.0, 80, 1)])
    assert sessions.session is None and sessions.summary()["counts"]["skipped"] == 60 - (online.T + 1)
