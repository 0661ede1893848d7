"""Trajectory optimisation (eq. 5) speed: the structured SQP against SLSQP on the same problems, same start.

For each dataset (the synthetic reaches, HDM05 grabHighR; standard actor split), each method (ja_trajopt:
joint angles, wrist goal through FK, joint limits; gp_trajopt on ``arm``: the wrist coordinates), each GP
training size N and each horizon D, test windows are drawn (seeded) from the test actors' reaches, the goal
is the true wrist at the last predicted step, and each window is solved from the bounded gp_multistep
rollout by SQP (``--sqp-windows``) and, on the first ``--slsqp-windows`` of them, by SLSQP. Reported:
convergence rate (SQP: its stopping test, strict or at the measured noise floor of the GP's gradient; SLSQP:
its own test), iterations, time per window (median, p95), time per phase, final cost, violation, and on the
windows both solved the cost difference (SQP - SLSQP) / |SLSQP| where SLSQP converged.

The windows' solves are tasks of :class:`humanpred.evaluation.parallel.Executor` (``--jobs``, ``--scheduler``;
default: one after another in this process). Parallel solves share the machine, so their times are not those of
a solve alone: time per window is meant to be measured without them.

    python benchmarks/trajopt_speed.py [--data synthetic-reaches --data PATH] [--sizes 300,1000]
        [--gp exact|sparse] [--horizons 30,120] [--sqp-windows 50] [--slsqp-windows 10] [--long-windows]
        [--jobs N] [--scheduler ADDRESS|local]
        [--out benchmarks/results/trajopt_speed.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from typing import Any

import numpy as np

from humanpred._io import atomic_write_text
from humanpred.cli.options import add_scheduler_options
from humanpred.data.windows import make_windows
from humanpred.dynamics.encoding import resolve_window_encoding
from humanpred.dynamics.gp import GPDynamics
from humanpred.evaluation.parallel import Executor, current
from humanpred.evaluation.reproduce import dataset_label, load_reaches, resolve_data
from humanpred.evaluation.runner import standard_split
from humanpred.representation import goal_of
from humanpred.trajopt import DEFAULT_GAMMA, TrajOptProblem, WristGoal, solve, state_goal
from humanpred.trajopt.optimality import kkt_residual, scaled_gradient, scaled_jacobian

HISTORY = 10
METHODS = {"ja_trajopt": "joint_angles", "gp_trajopt": "arm"}


def _problem(dyn: GPDynamics, method: str, past: np.ndarray, future: np.ndarray) -> TrajOptProblem:
    rep = METHODS[method]
    target = goal_of(rep, future[-1])
    goal = WristGoal(target) if rep == "joint_angles" else state_goal(rep, past.shape[1], target)
    return TrajOptProblem(dyn, past, len(future), gamma=DEFAULT_GAMMA, goal=goal)


def _row(res: Any) -> dict[str, Any]:
    return {"success": bool(res.success), "strict": res.message == "converged", "n_iter": res.n_iter,
            "time_s": res.time_s, "times": res.times, "cost": res.cost, "violation": res.constraint_violation["max"],
            "kkt": res.kkt_residual, "kkt_tol": res.kkt_tolerance, "message": res.message}


def _solve_window(dyn: GPDynamics, method: str, past: np.ndarray, future: np.ndarray, slsqp: bool
                  ) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """One window (one Executor task): the SQP solve's row and, with ``slsqp``, SLSQP's on the same problem."""
    pb = _problem(dyn, method, past, future)
    a = solve(pb, solver="sqp")
    if not slsqp:
        return _row(a), None
    b = solve(pb, solver="slsqp")
    row = _row(b)
    # SLSQP stops with the goal met to ~1e-7 m: its cost is then lower by ~ -lam^T c than at c = 0. The
    # Lagrangian at SQP's (least-squares) multipliers compares the two at first order in the violation.
    _, G = pb.cost_and_grad(a.states)
    A = scaled_jacobian(pb, pb.jacobians(a.states, pb.equalities()))
    C = scaled_jacobian(pb, pb.jacobians(a.states, pb.inequalities()))
    lam = kkt_residual(pb, a.states, scaled_gradient(pb, G), A, C, pb.residuals(a.states, pb.inequalities()))[1]
    row["lagrangian"] = float(b.cost + lam @ pb.residuals(b.states, pb.equalities()))
    return _row(a), row


def _long_windows(reaches: dict[str, Any], method: str, D: int, n: int, seed: int) -> Any:
    """``n`` windows (evenly spread) of the 1 s study's kind: whole test clips, from the reach onset every 6th
    frame to mid-reach (:mod:`humanpred.evaluation.long_reach`); the cut reaches are too short for D = 120."""
    from humanpred.data.windows import Windows
    from humanpred.evaluation.long_reach import onset_windows, whole_test_clips

    tests = {rep: standard_split(reaches[rep], seed)[1] for rep in ("arm", "joint_angles")}
    clips, spans = whole_test_clips(tests)
    w = onset_windows(clips, spans, HISTORY, D)[METHODS[method]]
    keep = np.unique(np.linspace(0, len(w) - 1, min(n, len(w))).round().astype(int))
    return Windows(w.past[keep], w.future[keep], w.trajectory[keep], w.start[keep])


def _summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    t = np.array([r["time_s"] for r in rows])
    return {"n": len(rows), "converged": float(np.mean([r["success"] for r in rows])),
            "strict": float(np.mean([r["strict"] for r in rows])),
            "iter_median": float(np.median([r["n_iter"] for r in rows])),
            "time_median_s": float(np.median(t)), "time_p95_s": float(np.percentile(t, 95)),
            "phase_median_s": {k: float(np.median([r["times"][k] for r in rows])) for k in ("gp", "kinematics", "qp")},
            "violation_max": float(max(r["violation"] for r in rows))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", action="append", help="synthetic-reaches or a reach folder (repeat)")
    ap.add_argument("--methods", default="ja_trajopt,gp_trajopt")
    ap.add_argument("--sizes", default="300", help="GP training windows N (comma-separated); with --gp sparse the "
                    "inducing windows M (the sparse GP trains on every window)")
    ap.add_argument("--gp", default="exact", choices=["exact", "sparse"], help="the paper's exact GP or the sparse "
                    "GP (humanpred.gp.SparseTrajectoryGP)")
    ap.add_argument("--horizons", default="30,120")
    ap.add_argument("--sqp-windows", type=int, default=50)
    ap.add_argument("--slsqp-windows", type=int, default=10)
    ap.add_argument("--sqp-windows-120", type=int, default=None, help="SQP windows at D > 30 (default as D = 30)")
    ap.add_argument("--slsqp-windows-120", type=int, default=None)
    ap.add_argument("--long-windows", action="store_true",
                    help="at D > 30, windows from whole test clips (the 1 s study's) instead of the cut reaches")
    ap.add_argument("--gp-iter", type=int, default=30, help="hyperparameter optimiser iterations")
    ap.add_argument("--window-encoding", default="absolute", choices=["absolute", "relative", "auto"],
                    help="the GP's windows (default absolute, GPDynamics' default; auto: relative for mocap, as the "
                    "CLI and the predictors choose)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=os.path.join("benchmarks", "results", "trajopt_speed.json"))
    add_scheduler_options(ap, work="the windows' solves")
    args = ap.parse_args()
    with Executor(args.jobs, args.scheduler) as ex:
        _sweep(args, ex.describe())


def _sweep(args: argparse.Namespace, where: dict[str, Any]) -> None:
    """Every (data, method, N, D) configuration, its windows solved on the active Executor."""
    args.where = where
    specs = args.data or ["synthetic-reaches"]
    results: list[dict[str, Any]] = []
    for spec in specs:
        label = dataset_label(resolve_data(spec))
        reaches = load_reaches(resolve_data(spec), args.seed)
        for method in args.methods.split(","):
            train, test, _ = standard_split(reaches[METHODS[method]], args.seed)
            for size in (int(s) for s in args.sizes.split(",")):
                t0 = time.perf_counter()
                sizing = {"gp": "sparse", "n_inducing": size} if args.gp == "sparse" else {"max_windows": size}
                dyn = GPDynamics(history=HISTORY, seed=args.seed, **sizing,
                                 window_encoding=resolve_window_encoding(args.window_encoding, METHODS[method]),
                                 gp_options={"max_iter": args.gp_iter}).fit(train.trajectories)
                gp_label = f"sparse M={size}" if args.gp == "sparse" else "exact"
                fit_s = time.perf_counter() - t0
                for D in (int(h) for h in args.horizons.split(",")):
                    n_sqp = args.sqp_windows if D <= 30 or args.sqp_windows_120 is None else args.sqp_windows_120
                    n_sl = args.slsqp_windows if D <= 30 or args.slsqp_windows_120 is None else args.slsqp_windows_120
                    try:
                        wins = (_long_windows(reaches, method, D, n_sqp, args.seed) if D > 30 and args.long_windows
                                else make_windows(test.trajectories, HISTORY, D, n_sqp, args.seed))
                    except Exception as err:  # noqa: BLE001 (no test reach long enough: reported)
                        print(f"{label} {method} N={size} D={D}: no windows ({err})", flush=True)
                        continue
                    items = [(method, wins.past[b], wins.future[b], b < n_sl) for b in range(len(wins.past))]
                    rows = current().map(_solve_window, dyn, items)
                    sqp, sl = [r[0] for r in rows], [r[1] for r in rows if r[1] is not None]
                    rel = [(a["cost"] - s["cost"]) / abs(s["cost"]) for a, s in zip(sqp, sl, strict=False)
                           if s["success"]]
                    rel_l = [(a["cost"] - s["lagrangian"]) / abs(s["lagrangian"])
                             for a, s in zip(sqp, sl, strict=False) if s["success"]]
                    entry = {"data": label, "method": method, "gp": gp_label, "N": dyn.n_windows_, "D": D,
                             "fit_s": fit_s,
                             "n_var": D * _problem(dyn, method, wins.past[0], wins.future[0]).n_free,
                             "sqp": _summary(sqp), "slsqp": _summary(sl) if sl else None,
                             "cost_rel_diff_where_slsqp_converged": rel,
                             "cost_within_1e-6_or_lower": float(np.mean([r <= 1e-6 for r in rel])) if rel else None,
                             "cost_vs_slsqp_lagrangian": rel_l,
                             "lagrangian_within_1e-6_or_lower": (float(np.mean([r <= 1e-6 for r in rel_l]))
                                                                 if rel_l else None),
                             "solves": {"sqp": sqp, "slsqp": sl}}
                    results.append(entry)
                    s = entry["sqp"]
                    print(f"{label} {method} ({gp_label}) N={dyn.n_windows_} D={D}: SQP {s['n']} windows, "
                          f"converged {s['converged']:.0%} "
                          f"(strict {s['strict']:.0%}), median {s['time_median_s']:.3f} s, p95 {s['time_p95_s']:.3f} s"
                          + (f"; SLSQP {entry['slsqp']['n']}: converged {entry['slsqp']['converged']:.0%}, median "
                             f"{entry['slsqp']['time_median_s']:.2f} s" if sl else ""), flush=True)
                    _write(args, results)
    _write(args, results)


def _write(args: argparse.Namespace, results: list[dict[str, Any]]) -> None:
    """Print the table and write the JSON (after every configuration, so that a cut run keeps what it did)."""
    lines = ["| data | method | N | D | solver | windows | converged (strict) | iterations (median) | "
             "time median (s) | time p95 (s) | GP / kin. / QP median (s) | max violation | cost vs SLSQP |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for e in results:
        for solver in ("sqp", "slsqp"):
            s = e[solver]
            if not s:
                continue
            ph = s["phase_median_s"]
            cmp = ""
            if solver == "sqp" and e["cost_rel_diff_where_slsqp_converged"]:
                r = np.array(e["cost_rel_diff_where_slsqp_converged"])
                rl = np.array(e["cost_vs_slsqp_lagrangian"])
                cmp = (f"{e['cost_within_1e-6_or_lower']:.0%} within 1e-6 or lower (max {r.max():+.1e}, n={r.size}); "
                       f"vs its Lagrangian {e['lagrangian_within_1e-6_or_lower']:.0%} (max {rl.max():+.1e})")
            strict = f" ({s['strict']:.0%})" if solver == "sqp" else ""
            method = e["method"] + (f" ({e['gp']})" if e.get("gp", "exact") != "exact" else "")
            lines.append(f"| {e['data']} | {method} | {e['N']} | {e['D']} | {solver} | {s['n']} | "
                         f"{s['converged']:.0%}{strict} | {s['iter_median']:.0f} | {s['time_median_s']:.3f} | "
                         f"{s['time_p95_s']:.3f} | {ph['gp']:.3f} / {ph['kinematics']:.3f} / {ph['qp']:.3f} | "
                         f"{s['violation_max']:.1e} | {cmp} |")
    table = "\n".join(lines)
    if len(results) and results[-1] is not None:
        print(table, flush=True)
    out = {"config": {"history": HISTORY, "gamma": DEFAULT_GAMMA, "sizes": args.sizes, "horizons": args.horizons,
                      "sqp_windows": args.sqp_windows, "slsqp_windows": args.slsqp_windows,
                      "sqp_windows_120": args.sqp_windows_120, "slsqp_windows_120": args.slsqp_windows_120,
                      "gp_iter": args.gp_iter, "long_windows": args.long_windows,
                      "window_encoding": args.window_encoding, "gp": args.gp, "seed": args.seed,
                      "machine": platform.platform(),
                      "cpu_count": os.cpu_count(), "scheduler": args.where},
           "results": results, "markdown": table}
    atomic_write_text(args.out, json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
