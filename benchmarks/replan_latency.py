"""Warm-started re-planning of a 1 s prediction (eq. 5, ja_trajopt): time and iterations per re-plan against
cold solves of the same windows, and whether the warm start reaches the same prediction.

A joint-angle GP (ja_trajopt, N = --max-windows, the predictor's default window encoding) is fitted on the
HDM05 training actors' reaches (bd, bk, dg), resampled to ``--rate`` Hz by ``open_dataset(..., rate=...)``
(the IK at 120 Hz, then the zero-phase low-pass and spline of :mod:`humanpred.data.resample`); D =
``--horizon`` model steps (30 at 30 Hz: 1 s). Along each test reach (actors mm, tr) the prediction is re-planned
at every model frame (every 4th frame of a 120 Hz stream) with the goal fixed at the reach's end (its last wrist
position, the object), by :class:`humanpred.predictors.trajopt.Replanner` (SQP task tolerance ``--task-tol``):
the first window of a reach cold, each later one warm-started from the last solution. Each re-planned window is
also solved cold with the strict test (SQP(): KKT and constraint tolerances 1e-6) and cold with the task
tolerance. Reported: median and p99 re-plan time and iterations, the cold solves' times and iterations, and the
fraction of re-plans whose wrist is within 1 mm of the strict cold solve's at every step, the whole re-plan call's
time (problem, warm start and solve) beside the solver's, and each prediction's mean wrist error against the
observed future it covers. A re-plan that is not
is polished by a strict solve from its own states: if the polished wrist is still more than 1 mm from the cold
solve's, the warm start found another local optimum of eq. (5), and its cost is compared with the cold one's.
``--settings`` adds the strict cold solve with a plain Gauss-Newton model at every iterate
(SQP(reuse_step=0, variance_curvature=0)), against the defaults of :func:`humanpred.trajopt.sqp.short_horizon_defaults`.

``--reuse-step`` sets the re-plans' SQP ``reuse_step`` (default :data:`humanpred.predictors.trajopt.REPLAN_REUSE_STEP`);
``--beside-reuse-step`` re-plans the same windows with another one in the same run (a ratio on one machine
state; nan: the SQP's horizon default).

``--agreement`` says where the re-plans' disagreement with the strict cold solve comes from: each re-planned window
is also warm-started from the strict cold solution of the window before and solved strictly (eq. (5)'s own basins
between consecutive windows) and with the task tolerance (its share), and a chain of strict re-plans, each from its
own last solution, runs beside (the basin a chain keeps).

``--d120-windows N`` adds the 120 Hz path: a model fitted at the data's own rate, D = 120 (1 s), N consecutive
windows of the first test reaches re-planned every 4 frames, cold (strict) and warm.

    python benchmarks/replan_latency.py [--data PATH] [--rate 30] [--max-windows 300] [--horizon 30]
        [--task-tol 1e-3] [--reuse-step X] [--beside-reuse-step X] [--settings] [--max-test-windows N]
        [--agreement] [--d120-windows N] [--quick]
        [--out benchmarks/results/replan_latency.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from typing import Any

import numpy as np

from humanpred._io import atomic_write_text
from humanpred.data import open_dataset
from humanpred.evaluation.runner import standard_split
from humanpred.predictors import Replanner, get
from humanpred.predictors.trajopt import REPLAN_REUSE_STEP
from humanpred.representation import default_model, goal_of
from humanpred.trajopt import SQP, solve
from humanpred.trajopt.warm import warm_start

HISTORY = 10  # T, the predictor's default window (0.33 s at 30 Hz)
AGREE_M = 1e-3  # the wrist agreement asked of a re-plan against the strict cold solve, m


def _wrist(X: np.ndarray) -> np.ndarray:
    """(D, 17) joint angles -> (D, 3) wrist positions (reach frame, m)."""
    return goal_of("joint_angles", X, default_model())


def _gap(A: np.ndarray, B: np.ndarray) -> float:
    """The largest wrist distance between two predictions (D, 17) over their steps, m."""
    return float(np.linalg.norm(_wrist(A) - _wrist(B), axis=1).max())


def _truth_error(X: np.ndarray, future: np.ndarray) -> float:
    """The mean wrist error (m) of a prediction X (D, 17) against the observed future (<= D, 17) it covers."""
    k = min(len(X), len(future))
    return float(np.linalg.norm(_wrist(X[:k]) - _wrist(future[:k]), axis=1).mean()) if k else float("nan")


def _agreement(problem: Any, cold: Any, anchor: dict[str, Any], shift: int | None, options: Any) -> dict[str, Any]:
    """Where a re-plan's disagreement with the strict cold solve comes from, on one window: re-plans warm-started
    from the *strict cold* solution of the window before (``anchor["cold"]``), strict and with the re-plans' task
    tolerance (``options``): eq. (5)'s own basins between consecutive windows, and the task tolerance's share; and
    a chain of strict re-plans (``anchor["chain"]``, its own last solution): the basin a chain keeps. ``anchor``
    is updated for the next window."""
    row: dict[str, Any] = {}
    if shift is not None and anchor.get("cold") is not None:
        start = warm_start(problem, anchor["cold"], shift, keep_memory=False)
        strict = solve(problem, SQP(), warm=start)
        task = solve(problem, options, warm=start)
        chain = solve(problem, SQP(), warm=warm_start(problem, anchor["chain"], shift))
        row.update(anchored_strict_gap_m=_gap(strict.states, cold.states),
                   anchored_strict_cost_lower=bool(strict.cost < cold.cost), anchored_strict_n_iter=strict.n_iter,
                   anchored_task_gap_m=_gap(task.states, cold.states), anchored_task_n_iter=task.n_iter,
                   chain_strict_gap_m=_gap(chain.states, cold.states), chain_strict_n_iter=chain.n_iter)
        anchor["chain"] = chain
    else:
        anchor["chain"] = cold
    anchor["cold"] = cold
    return row


def _window(pred: Any, replanner: Replanner, past: np.ndarray, future: np.ndarray, goal: np.ndarray, D: int,
            shift: int | None, settings: bool, task_cold: bool = True, beside: Replanner | None = None,
            anchor: dict[str, Any] | None = None) -> dict[str, Any]:
    """One re-planned window: the re-plan (and ``beside``'s, another re-planner along the same windows), the strict
    (and the task-tolerance) cold solves, their comparison with each other and with the observed ``future``;
    with ``anchor``, the re-plans of :func:`_agreement`."""
    plan = replanner.plan(past, D, goal, shift=shift)
    other = beside.plan(past, D, goal, shift=shift) if beside is not None else None
    problem = pred.problem(past[-pred.history:], D, goal)
    cold = solve(problem, SQP())
    row: dict[str, Any] = {
        "warm": plan.warm_started, "n_iter": plan.solver.n_iter, "time_s": plan.solver.time_s,
        "call_s": plan.timings["predict_s"], "success": bool(plan.solver.success),
        "stopped_by": plan.solver.stopped_by,
        "cold_n_iter": cold.n_iter, "cold_time_s": cold.time_s, "cold_success": bool(cold.success),
        "gap_m": _gap(plan.states, cold.states), "cost": plan.solver.cost, "cold_cost": cold.cost,
        "error_m": _truth_error(plan.states, future), "cold_error_m": _truth_error(cold.states, future)}
    if other is not None:
        row.update(beside_time_s=other.solver.time_s, beside_call_s=other.timings["predict_s"],
                   beside_n_iter=other.solver.n_iter, beside_gap_m=_gap(other.states, cold.states))
    if task_cold:
        cold_task = solve(problem, replanner.options)
        row.update(cold_task_n_iter=cold_task.n_iter, cold_task_time_s=cold_task.time_s,
                   cold_task_gap_m=_gap(cold_task.states, cold.states))
    if row["gap_m"] > AGREE_M:  # polish: the same optimum not yet reached, or another one?
        pol = solve(problem, SQP(), x0=plan.states)
        row.update(polished_gap_m=_gap(pol.states, cold.states), polished_cost=pol.cost,
                   other_optimum=_gap(pol.states, cold.states) > AGREE_M)
    if settings:
        plain = solve(problem, SQP(reuse_step=0.0, variance_curvature=0.0))
        row.update(plain_n_iter=plain.n_iter, plain_time_s=plain.time_s, plain_success=bool(plain.success))
    if anchor is not None:
        row.update(_agreement(problem, cold, anchor, shift, replanner.warm_options))
    return row


def _stats(v: list[float]) -> dict[str, float]:
    a = np.asarray(v, dtype=float)
    if a.size == 0:
        return {"median": float("nan"), "p90": float("nan"), "p99": float("nan"), "max": float("nan")}
    return {"median": float(np.median(a)), "p90": float(np.percentile(a, 90)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


def _summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    warm = [r for r in rows if r["warm"]]
    cold = [r for r in rows if not r["warm"]]
    if not warm:
        return {"n_replans": 0, "n_windows": len(rows)}
    other = [r for r in warm if r.get("other_optimum")]
    out = {"n_replans": len(warm), "n_windows": len(rows),
           "replan_time_s": _stats([r["time_s"] for r in warm]), "replan_iter": _stats([r["n_iter"] for r in warm]),
           "replan_call_s": _stats([r["call_s"] for r in warm]),
           "replan_success": float(np.mean([r["success"] for r in warm])),
           "replan_stopped_by": {k: int(sum(r["stopped_by"] == k for r in warm)) for k in
                                 sorted({r["stopped_by"] for r in warm})},
           "first_plan_time_s": _stats([r["time_s"] for r in cold]),
           "first_plan_iter": _stats([r["n_iter"] for r in cold]),
           "cold_strict_time_s": _stats([r["cold_time_s"] for r in rows]),
           "cold_strict_iter": _stats([r["cold_n_iter"] for r in rows]),
           "cold_strict_success": float(np.mean([r["cold_success"] for r in rows])),
           "within_1mm_of_strict_cold": float(np.mean([r["gap_m"] <= AGREE_M for r in warm])),
           "gap_m": _stats([r["gap_m"] for r in warm]),
           "other_optimum": len(other),
           "other_optimum_cost_lower": int(sum(r["polished_cost"] < r["cold_cost"] for r in other)),
           "other_optimum_cost_higher": int(sum(r["polished_cost"] >= r["cold_cost"] for r in other)),
           "error_m": float(np.nanmean([r["error_m"] for r in warm])),
           "cold_error_m": float(np.nanmean([r["cold_error_m"] for r in warm])),
           "other_optimum_error_m": float(np.nanmean([r["error_m"] for r in other])) if other else float("nan"),
           "other_optimum_cold_error_m": float(np.nanmean([r["cold_error_m"] for r in other])) if other else
           float("nan")}
    if "cold_task_n_iter" in rows[0]:
        out.update(cold_task_time_s=_stats([r["cold_task_time_s"] for r in rows]),
                   cold_task_iter=_stats([r["cold_task_n_iter"] for r in rows]),
                   cold_task_within_1mm=float(np.mean([r["cold_task_gap_m"] <= AGREE_M for r in rows])))
    if "beside_n_iter" in rows[0]:
        out["beside"] = {"replan_time_s": _stats([r["beside_time_s"] for r in warm]),
                         "replan_call_s": _stats([r["beside_call_s"] for r in warm]),
                         "replan_iter": _stats([r["beside_n_iter"] for r in warm]),
                         "within_1mm_of_strict_cold": float(np.mean([r["beside_gap_m"] <= AGREE_M for r in warm])),
                         "time_ratio_to_replan_median": float(np.median([r["beside_time_s"] / r["time_s"]
                                                                         for r in warm]))}
    anchored = [r for r in warm if "anchored_strict_gap_m" in r]
    if anchored:
        within = lambda key: float(np.mean([r[key] <= AGREE_M for r in anchored]))  # noqa: E731
        apart = [r for r in anchored if r["anchored_strict_gap_m"] > AGREE_M]
        out["agreement"] = {
            "n": len(anchored), "replan_within_1mm": within("gap_m"),
            "anchored_strict_within_1mm": within("anchored_strict_gap_m"),
            "anchored_strict_other_cost_lower": int(sum(r["anchored_strict_cost_lower"] for r in apart)),
            "anchored_strict_other_cost_higher": int(sum(not r["anchored_strict_cost_lower"] for r in apart)),
            "anchored_task_within_1mm": within("anchored_task_gap_m"),
            "chain_strict_within_1mm": within("chain_strict_gap_m"),
            "anchored_strict_iter": _stats([r["anchored_strict_n_iter"] for r in anchored]),
            "anchored_task_iter": _stats([r["anchored_task_n_iter"] for r in anchored]),
            "chain_strict_iter": _stats([r["chain_strict_n_iter"] for r in anchored])}
    if "plain_n_iter" in rows[0]:
        out.update(plain_time_s=_stats([r["plain_time_s"] for r in rows]),
                   plain_iter=_stats([r["plain_n_iter"] for r in rows]),
                   plain_success=float(np.mean([r["plain_success"] for r in rows])))
    return out


def _lines(s: dict[str, Any], label: str) -> list[str]:
    ms = lambda d: f"{1e3 * d['median']:.0f} / {1e3 * d['p99']:.0f}"  # noqa: E731
    it = lambda d: f"{d['median']:.0f} / {d['p99']:.0f}"  # noqa: E731
    lines = [f"| {label} warm re-plan (solver) | {ms(s['replan_time_s'])} | {it(s['replan_iter'])} | "
             f"{s['replan_success']:.0%} | {s['within_1mm_of_strict_cold']:.1%} |",
             f"| {label} warm re-plan (whole call: problem, start, solve) | {ms(s['replan_call_s'])} | | | |"]
    if "cold_task_iter" in s:
        lines.append(f"| {label} cold (task_tol) | {ms(s['cold_task_time_s'])} | {it(s['cold_task_iter'])} | | "
                     f"{s['cold_task_within_1mm']:.1%} |")
    lines.append(f"| {label} cold (strict) | {ms(s['cold_strict_time_s'])} | {it(s['cold_strict_iter'])} | "
                 f"{s['cold_strict_success']:.0%} | |")
    if "plain_iter" in s:
        lines.append(f"| {label} cold (strict, reuse_step = variance_curvature = 0) | {ms(s['plain_time_s'])} | "
                     f"{it(s['plain_iter'])} | {s['plain_success']:.0%} | |")
    return lines


def _table(s: dict[str, Any], d120: dict[str, Any] | None, args: argparse.Namespace) -> str:
    lines = [f"re-plans every model frame, task_tol {args.task_tol:g} m; {s['n_replans']} re-plans of "
             f"{s['n_windows']} windows at {args.rate:g} Hz",
             "| solve | time median / p99 (ms) | iterations median / p99 | converged | "
             "wrist within 1 mm of strict cold |",
             "|---|---|---|---|---|", *_lines(s, f"{args.rate:g} Hz, D = {args.horizon}")]
    if "beside" in s:
        b = s["beside"]
        lines.append(f"| {args.rate:g} Hz, D = {args.horizon} warm re-plan, reuse_step {args.beside_reuse_step:g} "
                     f"(the same windows, beside) | {1e3 * b['replan_time_s']['median']:.0f} / "
                     f"{1e3 * b['replan_time_s']['p99']:.0f} | {b['replan_iter']['median']:.0f} / "
                     f"{b['replan_iter']['p99']:.0f} | | {b['within_1mm_of_strict_cold']:.1%} |")
    if d120 is not None and d120.get("n_replans"):
        lines += _lines(d120, "120 Hz, D = 120")
    lines.append(f"another local optimum on {s['other_optimum']} of {s['n_replans']} re-plans (cost lower on "
                 f"{s['other_optimum_cost_lower']}, higher on {s['other_optimum_cost_higher']}); largest wrist gap "
                 f"{1e3 * s['gap_m']['max']:.2f} mm")
    if "agreement" in s:
        a = s["agreement"]
        lines += ["", f"where the re-plans' disagreement with the strict cold solve comes from ({a['n']} re-plans; "
                  "wrist within 1 mm of the strict cold solve of the same window):",
                  "| warm start from | stopping test | within 1 mm | iterations median / p99 |", "|---|---|---|---|",
                  f"| the strict cold solution of the window before | strict | {a['anchored_strict_within_1mm']:.1%} "
                  f"(other optima: cost lower on {a['anchored_strict_other_cost_lower']}, higher on "
                  f"{a['anchored_strict_other_cost_higher']}) | {a['anchored_strict_iter']['median']:.0f} / "
                  f"{a['anchored_strict_iter']['p99']:.0f} |",
                  f"| the strict cold solution of the window before | task_tol {args.task_tol:g} m | "
                  f"{a['anchored_task_within_1mm']:.1%} | {a['anchored_task_iter']['median']:.0f} / "
                  f"{a['anchored_task_iter']['p99']:.0f} |",
                  f"| its own last solution (a chain of strict re-plans) | strict | "
                  f"{a['chain_strict_within_1mm']:.1%} | {a['chain_strict_iter']['median']:.0f} / "
                  f"{a['chain_strict_iter']['p99']:.0f} |",
                  f"| its own last solution (the re-plans above) | task_tol {args.task_tol:g} m | "
                  f"{a['replan_within_1mm']:.1%} | |", ""]
    lines.append(f"wrist error against the observed future, re-plans: warm {1e3 * s['error_m']:.1f} mm, strict cold "
                 f"{1e3 * s['cold_error_m']:.1f} mm; on the other optima: warm {1e3 * s['other_optimum_error_m']:.1f} "
                 f"mm, cold {1e3 * s['other_optimum_cold_error_m']:.1f} mm")
    return "\n".join(lines)


def _run(ds: Any, args: argparse.Namespace, D: int, shift: int, max_windows: int | None, settings: bool,
         task_cold: bool, label: str, agreement: bool = False) -> tuple[Any, list[dict[str, Any]], float]:
    """Fit ja_trajopt on the training reaches of ``ds`` and re-plan along its test reaches."""
    t0 = time.perf_counter()
    train, test, split = standard_split(ds, 0)
    pred = get("ja_trajopt", history=HISTORY, max_windows=args.max_windows, seed=0,
               gp_options={"max_iter": args.gp_iter})
    pred.fit(train.trajectories)
    fit_s = time.perf_counter() - t0
    def replanner_with(step: float | None) -> Replanner:  # nan: the SQP's horizon default
        reuse = REPLAN_REUSE_STEP if step is None else None if np.isnan(step) else step
        return Replanner(pred, task_tol=args.task_tol, keep_memory=not args.no_memory, reuse_step=reuse)

    replanner = replanner_with(args.reuse_step)
    beside = replanner_with(args.beside_reuse_step) if args.beside_reuse_step is not None and D == args.horizon \
        else None
    rows: list[dict[str, Any]] = []
    for r, traj in enumerate(test.trajectories):
        goal = _wrist(traj[-1:])[0]
        replanner.reset()
        if beside is not None:
            beside.reset()
        anchor: dict[str, Any] | None = {} if agreement else None
        for i, t in enumerate(range(HISTORY, traj.shape[0] - shift + 1, shift)):
            if max_windows is not None and len(rows) >= max_windows:
                break
            row = _window(pred, replanner, traj[:t], traj[t : t + D], goal, D, None if i == 0 else shift, settings,
                          task_cold, beside, anchor)
            rows.append({"reach": r, "frame": t, **row})
        print(f"{label} reach {r}: {sum(x['reach'] == r for x in rows)} windows", file=sys.stderr, flush=True)
    return pred, rows, fit_s


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=os.path.join(os.environ.get("HUMANPRED_DATA", "../shared/data"),
                                                   "hdm05_reach"))
    ap.add_argument("--rate", type=float, default=30.0, help="the model's frame rate, Hz")
    ap.add_argument("--max-windows", type=int, default=300, help="GP training windows N")
    ap.add_argument("--gp-iter", type=int, default=200, help="hyperparameter optimiser iterations")
    ap.add_argument("--horizon", type=int, default=30, help="D, model steps")
    ap.add_argument("--task-tol", type=float, default=1e-3, help="the re-plans' SQP task tolerance, m")
    ap.add_argument("--no-memory", action="store_true", help="re-plans keep only the states, not the SQP memory")
    ap.add_argument("--reuse-step", type=float, default=None, help="the re-plans' SQP reuse_step (default: "
                    "Replanner's, REPLAN_REUSE_STEP; nan: the SQP's horizon default)")
    ap.add_argument("--beside-reuse-step", type=float, default=None, help="also re-plan the same windows with this "
                    "reuse_step, side by side (nan: the SQP's horizon default)")
    ap.add_argument("--settings", action="store_true", help="also the strict cold solve with a plain Gauss-Newton "
                    "model every iterate")
    ap.add_argument("--agreement", action="store_true", help="also re-plan each window from the strict cold "
                    "solution of the window before (strict, and with --task-tol) and along a chain of strict "
                    "re-plans: where the disagreement with the strict cold solve comes from")
    ap.add_argument("--max-test-windows", type=int, default=None, help="stop after this many test windows")
    ap.add_argument("--d120-windows", type=int, default=0, help="windows of the 120 Hz, D = 120 path (0: none)")
    ap.add_argument("--quick", action="store_true", help="a small run for tests: N = 60, 6 windows")
    ap.add_argument("--out", default=os.path.join("benchmarks", "results", "replan_latency.json"))
    args = ap.parse_args(argv)
    if args.quick:
        args.max_windows, args.gp_iter, args.max_test_windows = 60, 20, 6
    ds = open_dataset(args.data, representation="joint_angles", rate=args.rate)
    pred, rows, fit_s = _run(ds, args, args.horizon, 1, args.max_test_windows, args.settings, True, f"{args.rate:g} Hz",
                           args.agreement)
    s = _summary(rows)
    d120, rows120, fit120_s = None, [], 0.0
    if args.d120_windows:
        ds120 = open_dataset(args.data, representation="joint_angles")
        _, rows120, fit120_s = _run(ds120, args, 120, 4, args.d120_windows, False, False, "120 Hz")
        d120 = _summary(rows120)
    table = _table(s, d120, args) if s["n_replans"] else "no re-plans"
    print(table)
    out = {"command": " ".join(["python", *(sys.argv if argv is None else [__file__, *argv])]),
           "config": {**{k: v for k, v in vars(args).items() if k != "out"}, "history": HISTORY,
                      "horizon_s": args.horizon / args.rate, "N": int(pred.dynamics.n_windows_),
                      "window_encoding": pred.dynamics.window_encoding, "fit_s": fit_s, "fit_120hz_s": fit120_s,
                      "machine": platform.platform(), "cpu_count": os.cpu_count(), "load_avg": os.getloadavg()},
           "summary": s, "summary_120hz_d120": d120, "markdown": table, "windows": rows, "windows_120hz": rows120}
    atomic_write_text(args.out, json.dumps(out, indent=1, default=str) + "\n")
    print(f"wrote {args.out}")
    return out


if __name__ == "__main__":
    main()
