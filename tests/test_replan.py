"""Warm-started re-planning of eq. (5): the SQP's task tolerance, the shifted start and memory
(humanpred.trajopt.warm), the predictors' Replanner, and OnlinePredictor(method="ja_trajopt")."""

from __future__ import annotations

import numpy as np
import pytest

from humanpred import predictors
from humanpred.data.synthetic.reaches import synthetic_reaches
from humanpred.dynamics.gp import GPDynamics
from humanpred.errors import InputError, UnknownNameError
from humanpred.online import OnlinePredictor
from humanpred.predictors import Replanner
from humanpred.predictors.gp import from_dynamics
from humanpred.representation import goal_of
from humanpred.trajopt import SLSQP, SQP, SQPMemory, TrajOptProblem, WristGoal, solve
from humanpred.trajopt.warm import last_residuals, shift_memory, shifted_states, warm_start

T, D = 6, 12


@pytest.fixture(scope="module")
def reaches():
    return synthetic_reaches(7, seed=0, representation="joint_angles")


@pytest.fixture(scope="module")
def dyn(reaches):
    d = reaches.trajectories[0].shape[1]
    opts = {"alpha1": 1.3, "alpha2": 0.7, "theta": np.full((T, d), 1.0 / (T * d)), "beta": 1e3}
    return GPDynamics(history=T, max_windows=80, optimize=False, gp_options=opts).fit(reaches.trajectories[:5])


def _problem(dyn, traj, t, goal, horizon=D):
    return TrajOptProblem(dyn, traj[t - T : t], horizon, gamma=0.1, goal=WristGoal(goal))


def _wrist_gap(A, B):
    return float(np.linalg.norm(goal_of("joint_angles", A) - goal_of("joint_angles", B), axis=1).max())


# ---- the task tolerance -----------------------------------------------------------------------------------
def test_task_tolerance_stops_earlier_and_reports_it(dyn, reaches):
    traj = reaches.trajectories[6]
    pb = _problem(dyn, traj, 30, goal_of("joint_angles", traj[30 + D]))
    strict = solve(pb, SQP())
    task = solve(pb, SQP(task_tol=1e-3))
    assert strict.success and strict.stopped_by in ("kkt", "noise_floor") and strict.task_tol is None
    assert task.success and task.stopped_by == "task" and task.task_tol == 1e-3, task.message
    assert task.n_iter < strict.n_iter
    assert task.task_step < 1e-3 and "settled" in task.message
    assert task.constraint_violation["max"] <= 1e-3
    assert _wrist_gap(task.states, strict.states) < 1e-2  # settled near the strict optimum, not elsewhere
    # a looser tolerance stops no later; SLSQP says its own test stopped it
    assert solve(pb, SQP(task_tol=1e-2)).n_iter <= task.n_iter
    assert solve(pb, SLSQP(max_iter=300)).stopped_by == "slsqp"
    with pytest.raises(InputError, match="task_tol"):
        SQP(task_tol=0.0)


def test_the_wrist_goals_task_positions_are_the_fk_of_every_state(reaches):
    X = reaches.trajectories[6][20:32]
    goal = WristGoal(goal_of("joint_angles", X[-1:])[0])
    P = goal.task_positions(X)
    assert P.shape == (12, 3)
    np.testing.assert_allclose(P, goal_of("joint_angles", X), atol=1e-12)
    np.testing.assert_allclose(P, [goal.last_residual(x) + goal.target for x in X], atol=1e-12)
    assert np.linalg.norm(P[-1] - P[0]) > 1e-3  # the wrist moved: positions per state, not one repeated


def test_an_unconverged_solve_keeps_its_states_and_says_why(dyn, reaches):
    traj = reaches.trajectories[6]
    pb = _problem(dyn, traj, 30, goal_of("joint_angles", traj[30 + D]))
    res = solve(pb, SQP(max_iter=1, task_tol=1e-3))
    assert not res.success and res.stopped_by == "" and "did not converge in 1" in res.message
    assert res.states.shape == (D, pb.dim) and np.all(np.isfinite(res.states))


# ---- the warm start ---------------------------------------------------------------------------------------
def test_shifted_states_keep_the_last_solutions_residuals_against_the_new_rollout(dyn, reaches):
    traj = reaches.trajectories[6]
    goal = goal_of("joint_angles", traj[45])
    old = _problem(dyn, traj, 30, goal)
    prev = solve(old).states
    np.testing.assert_allclose(shifted_states(old, prev, 0), np.clip(prev, old.lower, old.upper), atol=1e-9)
    for shift in (2, T + 2):  # within the window, and beyond it
        pb = _problem(dyn, traj, 30 + shift, goal)
        X = shifted_states(pb, prev, shift)
        # the residuals of the kept states, against the windows of the old problem, ...
        S_old = np.vstack([old.window, prev])
        E_old = np.array([prev[k] - old.dynamics.predict_next(S_old[None, k : k + T])[0][0] for k in range(D)])
        np.testing.assert_allclose(last_residuals(pb, prev, shift), E_old[shift:], atol=1e-10)
        # ... are the new start's against its own windows; the steps beyond are the plain rollout
        S = np.vstack([pb.window, X])
        E = np.array([X[k] - pb.dynamics.predict_next(S[None, k : k + T])[0][0] for k in range(D)])
        inside = np.all((X > pb.lower + 1e-9) & (X < pb.upper - 1e-9), axis=1)
        n = D - shift
        np.testing.assert_allclose(E[:n][inside[:n]][:, pb.free], E_old[shift:][inside[:n]][:, pb.free], atol=1e-9)
        np.testing.assert_allclose(E[n:][inside[n:]][:, pb.free], 0.0, atol=1e-9)
    assert np.array_equal(pb.rollout_with_residuals(np.zeros((0, pb.dim))), pb.initial_states())
    with pytest.raises(InputError, match="shift"):
        shifted_states(pb, prev, -1)
    with pytest.raises(InputError, match="finite"):
        shifted_states(pb, prev[:, :3], 1)


def test_shift_memory_moves_each_vector_by_the_steps_and_drops_what_left(dyn, reaches):
    traj = reaches.trajectories[6]
    pb = _problem(dyn, traj, 30, goal_of("joint_angles", traj[42]), horizon=4)
    nf = pb.n_free
    s = np.arange(4 * nf, dtype=float) + 1
    only_first = np.r_[np.ones(nf), np.zeros(3 * nf)]
    lo = np.zeros(4 * nf, bool)
    lo[2 * nf] = True
    mem = SQPMemory(((s, 2 * s), (only_first, only_first)), lo, ~lo, 3.0, 0.1, nf)
    out = shift_memory(mem, 1, pb)
    assert len(out.pairs) == 1  # the pair that lived in the step that left is gone
    np.testing.assert_array_equal(out.pairs[0][0], np.r_[s[nf:], np.zeros(nf)])
    np.testing.assert_array_equal(out.pairs[0][1], np.r_[2 * s[nf:], np.zeros(nf)])
    assert out.at_lo[nf] and out.at_lo.sum() == 1 and not out.at_hi[-nf:].any()
    assert (out.mu, out.variance_curvature) == (3.0, 0.1)
    assert shift_memory(SQPMemory((), None, None, 1.0, 0.0, nf + 1), 1, pb) is None


def test_warm_and_cold_strict_solves_of_the_next_window_agree(dyn, reaches):
    traj = reaches.trajectories[6]
    goal = goal_of("joint_angles", traj[44])
    first = solve(_problem(dyn, traj, 30, goal))
    assert first.success and first.memory is not None and first.memory.n_free == _problem(dyn, traj, 30, goal).n_free
    for shift in (1, 3):
        pb = _problem(dyn, traj, 30 + shift, goal)
        cold = solve(pb, SQP())
        for keep, pairs in ((True, False), (False, False), (True, True)):
            ws = warm_start(pb, first, shift, keep_memory=keep, keep_pairs=pairs)
            assert (ws.memory is not None) == keep and (not keep or bool(ws.memory.pairs) == (pairs and bool(
                first.memory.pairs)))
            warm = solve(pb, SQP(), warm=ws)
            assert warm.success and warm.warm_started and not cold.warm_started
            assert _wrist_gap(warm.states, cold.states) < 1e-4
            np.testing.assert_allclose(warm.cost, cold.cost, rtol=1e-6)
    with pytest.raises(InputError, match="not both"):
        solve(pb, SQP(), x0=cold.states, warm=warm_start(pb, first, 1))


# ---- the re-plan API -----------------------------------------------------------------------------------
def test_replanner_warm_starts_each_plan_and_agrees_with_cold_solves(dyn, reaches):
    pred = from_dynamics("ja_trajopt", dyn, representation="joint_angles", gamma=0.1)
    traj = reaches.trajectories[6]
    goal = goal_of("joint_angles", traj[46])
    rp = Replanner(pred, task_tol=1e-4)
    plans = [rp.plan(traj[:t], D, goal, shift=None if t == 30 else 1) for t in range(30, 34)]
    assert [p.warm_started for p in plans] == [False, True, True, True]
    assert all(p.solver.stopped_by == "task" for p in plans[1:]) and "replan_s" in plans[1].timings
    for t, p in zip(range(30, 34), plans, strict=True):
        cold = solve(pred.problem(traj[t - T : t], D, goal), SQP())
        assert _wrist_gap(p.states, cold.states) < 1e-3
    summ = rp.summary()
    assert summ["cold"]["n"] == 1 and summ["warm"]["n"] == 3 and summ["warm"]["success"] == 1.0
    assert summ["warm"]["iter_median"] == np.median([p.solver.n_iter for p in plans[1:]])
    rp.reset()
    assert not rp.plan(traj[:34], D, goal).warm_started  # nothing to start from after a reset
    assert not rp.plan(traj[:35], D, goal, shift=None).warm_started  # shift=None: cold on request
    with pytest.raises(InputError, match="gp_trajopt or ja_trajopt"):
        Replanner(from_dynamics("ja_multistep", dyn, representation="joint_angles"))
    slsqp = from_dynamics("ja_trajopt", dyn, representation="joint_angles", solver="slsqp")
    with pytest.raises(InputError, match="task_tol"):
        Replanner(slsqp)
    assert Replanner(slsqp, task_tol=None).options.name == "slsqp"


def test_solve_runs_blas_single_threaded_and_restores_it(dyn, reaches, monkeypatch):
    import importlib

    from threadpoolctl import threadpool_info

    solve_module = importlib.import_module("humanpred.trajopt.solve")  # the module, not the function

    def blas_threads() -> list[int]:
        return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]

    seen: list[list[int]] = []
    vjp = dyn.predict_next_vjp

    def watched(*args, **kwargs):
        seen.append(blas_threads())
        return vjp(*args, **kwargs)

    monkeypatch.setattr(dyn, "predict_next_vjp", watched)
    traj = reaches.trajectories[6]
    before = blas_threads()
    for t in (30, 31):
        solve(_problem(dyn, traj, t, goal_of("joint_angles", traj[46])), SQP(task_tol=1e-3))
    assert seen and all(n == [1] * len(before) for n in seen)  # inside: one thread per BLAS library
    assert blas_threads() == before  # restored after each solve
    assert solve_module._blas.cache_info().currsize == 1  # the libraries inspected once, not at every solve


def test_warm_plans_keep_their_gauss_newton_model_and_cold_ones_do_not(dyn, reaches):
    pred = from_dynamics("ja_trajopt", dyn, representation="joint_angles", gamma=0.1)
    traj = reaches.trajectories[6]
    goal = goal_of("joint_angles", traj[46])
    kept, fresh = Replanner(pred, task_tol=None), Replanner(pred, task_tol=None, reuse_step=0.0)  # the end game too
    assert kept.warm_options.reuse_step == np.inf and kept.options.reuse_step is None  # cold: the horizon default
    assert fresh.warm_options.reuse_step == 0.0 and Replanner(pred, reuse_step=None).warm_options.reuse_step is None
    models = {"kept": 0, "fresh": 0}
    for name, rp in (("kept", kept), ("fresh", fresh)):
        for t in range(30, 35):
            p = rp.plan(traj[:t], D, goal, shift=None if t == 30 else 1)
            if t > 30:
                cold = solve(pred.problem(traj[t - T : t], D, goal), SQP())
                assert p.solver.success and _wrist_gap(p.states, cold.states) < 1e-3
                models[name] += p.solver.n_models
    assert models["kept"] < models["fresh"]  # fewer Gauss-Newton models, the same predictions
    assert SQP(reuse_step=np.inf).reuse_step == np.inf
    with pytest.raises(InputError, match="reuse_step"):
        SQP(reuse_step=-1.0)


# ---- online ----------------------------------------------------------------------------------------------
def test_online_ja_trajopt_replans_to_the_goal_as_the_offline_replanner(dyn, reaches):
    traj = reaches.trajectories[6]
    goal = goal_of("joint_angles", traj[-1])
    pred = from_dynamics("ja_multistep", dyn, representation="joint_angles")
    online = OnlinePredictor(pred, goals=[goal], fps=reaches.fps, every=2, horizon=D, method="ja_trajopt",
                             threaded=False, goal_likelihood="cost")
    out = [online.push(q, i / reaches.fps) for i, q in enumerate(traj[:24])]
    ok = [p for p in out if p is not None and p.ok]
    assert len(ok) >= 8
    offline = Replanner(from_dynamics("ja_trajopt", dyn, representation="joint_angles"))
    for k, p in enumerate(ok):
        ref = offline.plan(traj[: p.frame + 1], D, goal, shift=None if k == 0 else 2)
        np.testing.assert_allclose(p.states, ref.states, atol=1e-9)
        assert p.solver.warm_started == (k > 0) and p.replan_goal == 0 and p.variance.shape == (D,)
        assert np.linalg.norm(p.joints["wrist"][-1] - goal) <= 1.1e-3  # the goal met to the task tolerance
        assert "replan" in p.latency_ms and "rollout" not in p.latency_ms
    online.reset()
    first = next(p for p in (online.push(q, i / reaches.fps) for i, q in enumerate(traj[:24])) if p and p.ok)
    assert not first.solver.warm_started  # a reset starts cold


def test_online_method_is_checked(dyn):
    pred = from_dynamics("ja_multistep", dyn, representation="joint_angles")
    with pytest.raises(InputError, match="goals"):
        OnlinePredictor(pred, fps=120.0, method="ja_trajopt")
    with pytest.raises(InputError, match="ja_trajopt"):
        OnlinePredictor(pred, goals=[[0.4, 0.0, 0.2]], fps=120.0, method="gp_trajopt")
    with pytest.raises(UnknownNameError):
        OnlinePredictor(pred, goals=[[0.4, 0.0, 0.2]], fps=120.0, method="trajopt")
    assert predictors.get("ja_trajopt").name == "ja_trajopt"


def test_goal_costs_trajopt_warm_starts_each_goal_from_its_last_solve(dyn, reaches):
    from humanpred.online.goals import GoalCosts

    traj = reaches.trajectories[6]
    goals = np.vstack([goal_of("joint_angles", traj[44]), goal_of("joint_angles", traj[40]) + [0.0, 0.05, 0.0]])
    gc = GoalCosts(dyn, "joint_angles", horizon=D, gamma=0.1, method="trajopt")
    gc(traj[:30], goals)
    assert not any(r.warm_started for r in gc._warm.values())
    out = gc(traj[:31], goals, shift=1)
    assert all(gc._warm[i].warm_started for i in range(2)) and out["success"].all()
    cold = GoalCosts(dyn, "joint_angles", horizon=D, gamma=0.1, method="trajopt")(traj[:31], goals)
    np.testing.assert_allclose(out["cost"], cold["cost"], rtol=1e-5)
    gc.reset()
    gc(traj[:32], goals, shift=1)
    assert not any(r.warm_started for r in gc._warm.values())


def test_replan_benchmark_splits_the_disagreement_by_start_and_stopping_test(hdm05_dir, tmp_path, monkeypatch):
    import importlib
    import json
    import sys
    from pathlib import Path

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "benchmarks"))
    monkeypatch.delitem(sys.modules, "replan_latency", raising=False)
    bench = importlib.import_module("replan_latency")
    out = tmp_path / "agreement.json"
    res = bench.main(["--quick", "--agreement", "--data", str(hdm05_dir), "--out", str(out)])
    saved = json.loads(out.read_text())
    rows = [r for r in saved["windows"] if r["warm"]]
    a = saved["summary"]["agreement"]
    assert a["n"] == len(rows) == res["summary"]["n_replans"] > 0
    for key in ("anchored_strict", "anchored_task", "chain_strict"):
        assert a[f"{key}_within_1mm"] == pytest.approx(np.mean([r[f"{key}_gap_m"] <= 1e-3 for r in rows]))
    assert a["replan_within_1mm"] == pytest.approx(saved["summary"]["within_1mm_of_strict_cold"])
    apart = [r for r in rows if r["anchored_strict_gap_m"] > 1e-3]
    assert a["anchored_strict_other_cost_lower"] + a["anchored_strict_other_cost_higher"] == len(apart)
    first = next(r for r in saved["windows"] if not r["warm"])
    assert "anchored_strict_gap_m" not in first  # a reach's first window has no window before it
    assert "where the re-plans' disagreement" in saved["markdown"]
