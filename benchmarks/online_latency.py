"""Online latency: the stages of humanpred.online.OnlinePredictor at 120 Hz input, a prediction every 4 frames.

1. Replay (as fast as possible, goal inference in line): HDM05 grabHighR test clips (actors mm, tr; world
   landmarks, so the reach frame and the warm-started IK run on real data) through a joint-angle model
   (ja_multistep's GP, N = ``--max-windows`` exact, T = 10, fitted on the synthetic reaches' training side),
   D = 30, 5 goals (the reach end + 4 distractors 0.2-0.4 m away). Stages: ik (per frame), buffer, rollout
   (ja_multistep D = 30), fk, goal_inference (one posterior refresh over the 5 goals, linearized V_g, H = 30),
   total (push of a predicting frame, goal inference in line included). Goal likelihood: the endpoint model
   (fitted on the same training reaches), the library's default for a model file fitted on reaches; the
   refresh also computes the linearised eq. (5) trajectory towards each goal. The stream IK is timed once
   more on its own, its calibration frames (the first second of each clip) apart from the rest.
2. The exact alternative: the full eq. (5) solve per goal (GoalCosts method="trajopt", the default SQP,
   warm-started from the previous refresh), a few refreshes.
3. Real time (``--realtime-s`` seconds): frames pushed at 120 Hz wall-clock pace, goal inference in a
   worker thread, a worker process, and with ``goal_worker="auto"`` (the default); how often the posterior is
   refreshed, its age at each prediction, and how many frames were pushed late (the 8.3 ms budget of a frame
   exceeded).
4. The 1 s prediction (``--no-one-second`` leaves it out): a 30 Hz joint-angle model (fitted on the HDM05
   grabHighR training actors' reaches, resampled by ``open_dataset(..., rate=30)``, N = ``--max-windows``),
   ``OnlinePredictor(method="ja_trajopt", horizon=30)`` (D = 30: 1 s) fed the same 120 Hz test clips, a
   prediction every 4th frame (every model frame), the goal fixed at the clip's object (one goal: where the
   wrist comes farthest from its start): the
   "replan" stage (eq. 5 warm-started from the last plan, SQP task tolerance) and "total", p50 / p99, with the
   plans' iterations and how many were warm-started and converged, for the approach (up to the frame nearest the
   object) and after it. benchmarks/replan_latency.py compares re-plans along the reaches with cold solves.

    python benchmarks/online_latency.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from humanpred import predictors
from humanpred._io import atomic_write_text
from humanpred.data.mocap import load_clips
from humanpred.data.sources import open_dataset
from humanpred.evaluation.runner import standard_split
from humanpred.online import OnlinePredictor
from humanpred.online.endpoint import fit_on_reaches
from humanpred.online.goals import GoalCosts, distractor_goals
from humanpred.online.replay import clip_frames

RESULTS = Path(__file__).resolve().parent / "results"
#: (goal_worker, JSON key) of the real-time runs: the thread, the forked process, then "auto" (the default)
REALTIME_RUNS = (("thread", "realtime"), ("process", "realtime_process_worker"), ("auto", "realtime_default_worker"))


def pct(v: list[float]) -> dict[str, float]:
    return {"p50": float(np.percentile(v, 50)), "p99": float(np.percentile(v, 99)), "n": len(v)}


def realtime(model: Any, endpoint: Any, clip: Any, goals: np.ndarray, worker: str, seconds: float) -> dict[str, Any]:
    """Frames pushed at the clip's rate by the wall clock for ``seconds``, goal inference in a ``worker``."""
    frames = list(clip_frames(clip))
    online = OnlinePredictor(model, goals=goals, fps=clip.fps, every=4, threaded=True, endpoint_model=endpoint,
                             goal_worker=worker)
    late, ages, n = 0, [], 0
    t_start = time.perf_counter()
    period = 1.0 / clip.fps
    while time.perf_counter() - t_start < seconds:
        online.reset()
        for f, _ in frames:
            due = t_start + n * period
            now = time.perf_counter()
            if now < due:
                time.sleep(due - now)
            elif now - due > period:
                late += 1
            p = online.push(f, n * period)
            n += 1
            if p is not None and p.goal_posterior is not None:
                ages.append(1e3 * p.posterior_age_s)
            if time.perf_counter() - t_start >= seconds:
                break
    online.stop()
    wall = time.perf_counter() - t_start
    refreshes = online.stage_times.counts.get("goal_inference", 0)
    return {"goal_worker": worker, "goal_worker_kind": online.goal_worker_kind, "seconds": wall, "frames": n,
            "frames_late_over_one_period": late, "posterior_refresh_hz": refreshes / wall,
            "posterior_age_ms": pct(ages) if ages else None, "stages_ms": online.latency_summary()}


def one_second(root: Path, clips: list[Any], args: argparse.Namespace) -> dict[str, Any]:
    """Section 4 of the module docstring: the 1 s ja_trajopt prediction re-planned along the test clips towards the
    object (where the wrist comes farthest from its start: each clip reaches up, grabs and returns), the plans of
    the approach (up to that frame) apart from those after it (the hand leaves the object, the goal stays there:
    eq. (5) then pulls against the observed motion)."""
    data = open_dataset(str(root / "hdm05_reach"), "joint_angles", rate=30.0)
    train, _, _ = standard_split(data)
    model = predictors.get("ja_multistep", history=10, max_windows=args.max_windows, seed=0,
                           gp_options={"max_iter": 200})
    model.fit(train.trajectories)
    plans: dict[str, list[dict[str, float]]] = {"approach": [], "after": []}
    for clip in clips:
        frames = list(clip_frames(clip))
        wr = np.array([f["wrist"] for f, _ in frames])
        at = int(np.argmax(np.linalg.norm(wr - wr[0], axis=1)))  # the object: the wrist farthest from its start
        online = OnlinePredictor(model, goals=[wr[at]], goals_in="world", fps=30.0, every=4, threaded=False,
                                 horizon=30, method="ja_trajopt")
        for k, (f, t) in enumerate(frames):
            p = online.push(f, t)
            if p is not None and p.ok and p.solver is not None and p.latency_ms is not None:
                plans["approach" if k <= at else "after"].append({
                    "replan_ms": p.latency_ms["replan"], "total_ms": p.latency_ms["total"],
                    "n_iter": p.solver.n_iter, "warm": bool(p.solver.warm_started), "ok": bool(p.solver.success)})
    out: dict[str, Any] = {"model": f"ja_multistep GP, exact, N = {model.dynamics.n_windows_} windows, T = 10, "
                                    "30 Hz (HDM05 grabHighR training actors)", "model_fps": 30.0, "horizon": 30,
                           "horizon_s": 1.0, "every": 4}
    for phase, rows in plans.items():
        warm = [r for r in rows if r["warm"]]
        out[phase] = {"plans": len(rows), "warm_started": len(warm),
                      "converged": float(np.mean([r["ok"] for r in rows])) if rows else float("nan"),
                      **({"replan_ms": pct([r["replan_ms"] for r in warm]),
                          "total_ms": pct([r["total_ms"] for r in warm]),
                          "iterations": pct([r["n_iter"] for r in warm])} if warm else {})}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--max-windows", type=int, default=300)
    ap.add_argument("--clips", type=int, default=6, help="HDM05 test clips replayed")
    ap.add_argument("--realtime-s", type=float, default=10.0)
    ap.add_argument("--trajopt-refreshes", type=int, default=3)
    ap.add_argument("--no-one-second", action="store_true", help="leave out the 1 s (ja_trajopt) rows")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=str(RESULTS / "online_latency.json"))
    args = ap.parse_args()
    if args.quick:
        args.clips, args.realtime_s, args.trajopt_refreshes = 2, 3.0, 1
    root = Path(os.environ.get("HUMANPRED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
    data = open_dataset("synthetic-reaches", "joint_angles")
    train, _, _ = standard_split(data)
    model = predictors.get("ja_multistep", max_windows=args.max_windows, gp_options={"max_iter": 50})
    model.fit(train.trajectories)
    # the goal likelihood the library defaults to with a model file fitted on reaches (humanpred fit stores it)
    endpoint = fit_on_reaches(train)
    amcs = sorted(p for a in ("mm", "tr") for p in (root / "hdm05_reach" / "grabHighR").glob(f"HDM_{a}_*.amc"))
    clips = [load_clips(p)[0] for p in amcs[: args.clips]]
    rng = np.random.default_rng(0)
    out: dict[str, Any] = {"command": " ".join(["python", "benchmarks/online_latency.py", *sys.argv[1:]]), "config": {
        "model": f"ja_multistep GP, exact, N = {model.dynamics.n_windows_} windows, T = 10, D = 30",
        "input": "HDM05 grabHighR test clips (mm, tr), 120 Hz, world landmarks", "every": 4, "goals": 5,
        "goal_method": "linearized, H = 30", "clips": [c.name for c in clips],
        "machine": f"{platform.node()} ({os.cpu_count()} cores, shared with other jobs: timings are noisy)"}}

    # 1. replay, goal inference in line
    stages: dict[str, list[float]] = {}
    last_windows = []
    for clip in clips:
        frames = list(clip_frames(clip))
        wr = [f["wrist"] for f, _ in frames]
        # goals: where the wrist is slowest in the clip's second half stands in for the object (world frame)
        goal_world = wr[len(wr) // 2 + int(np.argmin(np.linalg.norm(np.diff(wr[len(wr) // 2 :], axis=0), axis=1)))]
        goals = distractor_goals(np.asarray(goal_world), 4, rng)
        online = OnlinePredictor(model, goals=goals, goals_in="world", fps=clip.fps, every=4, threaded=False,
                                 goal_every=12, endpoint_model=endpoint)
        for f, t in frames:
            p = online.push(f, t)
            if p is not None and p.ok:
                last_windows.append((p.window, online.goals))
        for k, v in online.stage_times.items():
            stages.setdefault(k, []).extend(v)
    out["replay_ms"] = {k: pct(v) for k, v in stages.items()}
    # the same work done offline, in the same run (the machine is shared: ratios are what to trust)
    from humanpred.kinematics.ik import fit_ik
    from humanpred.online.reach_frame import COLD_START_EVALUATIONS, IK_LANDMARKS, ReachFrame, StreamIK

    ref_ik = []
    for clip in clips[:2]:
        rf = ReachFrame()
        frames = [f for f, _ in clip_frames(clip)]
        rf.observe(frames[0])
        res = fit_ik(online.human_model, {k: rf.apply(np.array([f[k] for f in frames]))
                                                              for k in IK_LANDMARKS})
        ref_ik.append(res.ms_per_frame)
    ref_roll = []
    for window, _ in last_windows[:: max(1, len(last_windows) // 50)]:
        t0 = time.perf_counter()
        model.predict(window, 30)
        ref_roll.append(1e3 * (time.perf_counter() - t0))
    # the stream IK alone, its frames split into the calibration second and the rest; beside it the same
    # stream without the per-frame evaluation budget (fit_ik's 100), to see what the budget costs in accuracy
    ik_rows, q_budget, q_full, budget = [], [], [], None
    for clip in clips:
        rf, ik = ReachFrame(), StreamIK(online.human_model, fps=clip.fps)
        full = StreamIK(online.human_model, fps=clip.fps, max_nfev=COLD_START_EVALUATIONS)
        budget = ik.max_nfev
        frames = [f for f, _ in clip_frames(clip)]
        rf.observe(frames[0])
        for f in frames:
            calibrated = ik.calibrated
            local = {k: rf.apply(np.asarray(v)) for k, v in f.items()}
            t0 = time.perf_counter()
            q, info = ik.solve(local)
            ik_rows.append((1e3 * (time.perf_counter() - t0), calibrated, info.get("nfev", 0.0)))
            q_budget.append(q)
            q_full.append(full.solve(local)[0])
    ik_ms = np.array([r[0] for r in ik_rows])
    ik_cal = np.array([r[1] for r in ik_rows], bool)
    out["stream_ik_ms"] = {"all": pct(list(ik_ms)), "calibrated": pct(list(ik_ms[ik_cal])),
                           "calibrating": pct(list(ik_ms[~ik_cal]))}
    both = [i for i, (a, b) in enumerate(zip(q_budget, q_full, strict=True)) if a is not None and b is not None]
    hm = online.human_model
    gap = np.linalg.norm(hm.frame_positions(np.array([q_budget[i] for i in both]))
                         - hm.frame_positions(np.array([q_full[i] for i in both])), axis=2)  # (n, 3 arm joints)
    out["stream_ik_budget"] = {
        "evaluations": budget, "frames": len(ik_rows),
        "fraction_at_budget": float(np.mean([r[2] >= budget for r in ik_rows])),
        "arm_joint_gap_to_unbudgeted_mm": {"mean": 1e3 * float(gap.mean()), "p99": 1e3 * float(np.percentile(gap, 99)),
                                           "max": 1e3 * float(gap.max())}}
    out["offline_reference_ms"] = {"fit_ik_per_frame_mean": float(np.mean(ref_ik)),
                                   "ja_multistep_predict_D30": pct(ref_roll)}

    # 2. the exact eq. (5) solve per goal, warm-started
    exact = GoalCosts(model.dynamics, "joint_angles", horizon=30, method="trajopt", max_iter=50)
    ts = []
    for window, goals in last_windows[len(last_windows) // 2 : len(last_windows) // 2 + args.trajopt_refreshes]:
        t0 = time.perf_counter()
        exact(window, goals, shift=4)
        ts.append(1e3 * (time.perf_counter() - t0))
    out["trajopt_refresh_ms"] = pct(ts)

    # 3. real time, goal inference in the worker: a thread (the default), a forked process, "auto"
    for kind, key in REALTIME_RUNS:
        out[key] = realtime(model, endpoint, clips[0], last_windows[0][1], kind, args.realtime_s)
    # 4. the 1 s prediction, eq. (5) re-planned at every model frame of a 30 Hz model
    if not args.no_one_second:
        out["one_second"] = one_second(root, clips, args)
    print(f"{'stage (replay)':>16} {'p50 ms':>8} {'p99 ms':>8} {'n':>6}")
    for k, v in out["replay_ms"].items():
        print(f"{k:>16} {v['p50']:8.2f} {v['p99']:8.2f} {v['n']:6d}")
    ref = out["offline_reference_ms"]
    print(f"offline, same run: fit_ik {ref['fit_ik_per_frame_mean']:.2f} ms/frame (mean); ja_multistep.predict D=30 "
          f"p50 {ref['ja_multistep_predict_D30']['p50']:.2f} p99 {ref['ja_multistep_predict_D30']['p99']:.2f} ms")
    for k, v in out["stream_ik_ms"].items():
        print(f"{'stream ik ' + k:>22} {v['p50']:8.2f} {v['p99']:8.2f} {v['n']:6d}")
    b = out["stream_ik_budget"]
    g = b["arm_joint_gap_to_unbudgeted_mm"]
    print(f"stream ik budget {b['evaluations']} evaluations: {100 * b['fraction_at_budget']:.1f} % of frames reach it; "
          f"shoulder/elbow/wrist vs unbudgeted: mean {g['mean']:.2f} mm, p99 {g['p99']:.2f} mm, max {g['max']:.1f} mm")
    v = out["trajopt_refresh_ms"]
    print(f"{'goal (trajopt)':>16} {v['p50']:8.1f} {v['p99']:8.1f} {v['n']:6d}")
    for (_, key), tag in zip(REALTIME_RUNS, ("rt", "rt/p", "rt/a"), strict=True):
        r = out[key]
        print(f"real time, goal_worker={r['goal_worker']!r} (ran: {r['goal_worker_kind']}): {r['frames']} frames in "
              f"{r['seconds']:.1f} s, "
              f"{r['frames_late_over_one_period']} late; posterior refreshed at {r['posterior_refresh_hz']:.1f} Hz, "
              f"age p50 {(r['posterior_age_ms'] or {}).get('p50', float('nan')):.0f} ms")
        for k, v in r["stages_ms"].items():
            print(f"{tag + ' ' + k:>18} {v['p50']:8.2f} {v['p99']:8.2f} {v['n']:6d}")
    if "one_second" in out:
        o = out["one_second"]
        print(f"1 s (ja_trajopt, {o['model_fps']:g} Hz model, D = {o['horizon']}), warm re-plans:")
        for phase in ("approach", "after"):
            v = o[phase]
            if "replan_ms" in v:
                r = v["replan_ms"]
                print(f"{'1 s ' + phase:>18} replan p50 {r['p50']:.1f} p99 {r['p99']:.1f} ms, "
                      f"iterations p50 {v['iterations']['p50']:.0f} p99 {v['iterations']['p99']:.0f}, "
                      f"{v['warm_started']} of {v['plans']} plans warm, {100 * v['converged']:.1f} % converged")
    path = Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
