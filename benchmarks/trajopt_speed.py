"""Trajectory optimisation (eq. 5) speed: analytic gradients against SLSQP's own finite differences.

The same ja_trajopt problem (joint angles, d = 17, T = 10, GP on N training windows of synthetic reaches,
wrist goal in task space, joint limits) is solved twice from the same gp_multistep initialisation:
with the analytic cost gradient and constraint Jacobians, and with no Jacobians (SLSQP's 2-point finite
differences). Reported: wall time, iterations, final cost, constraint violation, and the ratio, for
D = 30 (0.25 s) and D = 120 (1 s). Finite differences at D = 120 are slow (one cost evaluation per
variable per gradient), so ``--fd-max-iter-120`` caps them and the table then also gives the time per
iteration (``--fd-max-iter-30`` does the same at D = 30 on a busy machine).
Finally the median time of one ja_trajopt prediction at D = 30 and its split into GP
evaluations, constraint evaluations (kinematics) and SLSQP's own work.

    python benchmarks/trajopt_speed.py [--quick] [--out benchmarks/results/trajopt_speed.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from typing import Any

from humanpred import predictors
from humanpred.data.dataset import atomic_write_text
from humanpred.data.synthetic.reaches import synthetic_reaches
from humanpred.dynamics.gp import GPDynamics
from humanpred.representation import goal_of
from humanpred.trajopt.core import DEFAULT_GAMMA, TrajOptProblem, WristGoal, solve

HISTORY = 10


def _row(label: str, res: Any) -> dict[str, Any]:
    return {
        "gradients": label, "time_s": res.time_s, "n_iter": res.n_iter, "n_fev": res.n_fev, "n_jev": res.n_jev,
        "cost": res.cost, "initial_cost": res.initial_cost, "violation": res.constraint_violation["max"],
        "success": bool(res.success), "message": res.message, "gp_time_s": res.gp_time_s,
        "time_per_iter_s": res.time_s / max(res.n_iter, 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="N = 300 windows, capped finite differences")
    ap.add_argument("--n-windows", type=int, default=1000, help="GP training windows (default 1000)")
    ap.add_argument("--gp-iter", type=int, default=30, help="hyperparameter optimiser iterations")
    ap.add_argument("--fd-max-iter-30", type=int, default=200, help="SLSQP iterations for FD at D = 30")
    ap.add_argument("--fd-max-iter-120", type=int, default=10, help="SLSQP iterations for FD at D = 120")
    ap.add_argument("--max-iter", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=5, help="ja_trajopt predictions for the median time")
    ap.add_argument("--horizons", default="30,120")
    ap.add_argument("--out", default=os.path.join("benchmarks", "results", "trajopt_speed.json"))
    args = ap.parse_args()
    n_windows = 300 if args.quick else args.n_windows
    fd_cap_120 = 3 if args.quick else args.fd_max_iter_120

    data = synthetic_reaches(60, seed=0, representation="joint_angles")
    train = [t for t, a in zip(data.trajectories, data.actors, strict=True) if a not in ("s4", "s5")]
    test = [t for t, a in zip(data.trajectories, data.actors, strict=True) if a in ("s4", "s5")]
    t0 = time.perf_counter()
    dyn = GPDynamics(history=HISTORY, max_windows=n_windows, gp_options={"max_iter": args.gp_iter}).fit(train)
    fit_s = time.perf_counter() - t0
    print(f"GP fit on {dyn.n_windows_} windows: {fit_s:.1f} s", flush=True)

    rows: list[dict[str, Any]] = []
    for D in (int(h) for h in args.horizons.split(",")):
        traj = next(t for t in test if len(t) >= HISTORY + D + 20)
        past, future = traj[20 : 20 + HISTORY], traj[20 + HISTORY : 20 + HISTORY + D]
        goal = WristGoal(goal_of("joint_angles", future[-1]))
        res = {}
        for label, analytic in (("analytic", True), ("finite differences", False)):
            problem = TrajOptProblem(dyn, past, D, gamma=DEFAULT_GAMMA, goal=goal)
            cap = args.max_iter if analytic else (args.fd_max_iter_30 if D <= 30 else fd_cap_120)
            r = solve(problem, max_iter=cap, analytic=analytic)
            res[label] = _row(label, r)
            res[label].update(horizon=D, n_var=problem.n_var, max_iter=cap)
            print(f"D={D} {label}: {r.time_s:.2f} s, {r.n_iter} it, cost {r.cost:.6g}, {r.message}", flush=True)
        a, f = res["analytic"], res["finite differences"]
        complete = f["n_iter"] < f["max_iter"] or f["success"]
        for r_ in (a, f):
            r_["ratio_time"] = f["time_s"] / a["time_s"]
            r_["ratio_time_per_iter"] = f["time_per_iter_s"] / a["time_per_iter_s"]
            r_["fd_complete"] = bool(complete)
            r_["cost_rel_diff"] = abs(f["cost"] - a["cost"]) / max(abs(a["cost"]), 1e-300)
        rows += [a, f]

    # one ja_trajopt prediction at D = 30: median time and its split
    pred = predictors.from_dynamics("ja_trajopt", dyn, representation="joint_angles")
    splits = []
    for i, traj in enumerate(test[: args.repeats]):
        s = 15 + i
        r = pred.predict_result(traj[s : s + HISTORY], 30, goal_of("joint_angles", traj[s + HISTORY + 29])).solver
        splits.append({"time_s": r.time_s, "gp_time_s": r.gp_time_s, "constraint_time_s": r.constraint_time_s,
                       "solver_time_s": r.solver_time_s, "n_iter": r.n_iter, "success": bool(r.success)})
    med = {k: statistics.median(s[k] for s in splits) for k in ("time_s", "gp_time_s", "constraint_time_s",
                                                                 "solver_time_s", "n_iter")}

    lines = [
        f"GP: N = {dyn.n_windows_} windows, T = {HISTORY}, d = 17, gamma = {DEFAULT_GAMMA}; fit {fit_s:.1f} s", "",
        "| D | gradients | n_var | time (s) | iterations | time/iter (s) | final cost | violation | success | ratio |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ratio = "" if r["gradients"] == "analytic" else (
            f"{r['ratio_time']:.1f}x" if r["fd_complete"]
            else f"{r['ratio_time_per_iter']:.1f}x per iteration (FD capped at {r['max_iter']} it)")
        lines.append(
            f"| {r['horizon']} | {r['gradients']} | {r['n_var']} | {r['time_s']:.2f} | {r['n_iter']} | "
            f"{r['time_per_iter_s']:.3f} | {r['cost']:.6g} | {r['violation']:.1e} | {r['success']} | {ratio} |")
    lines += ["", f"ja_trajopt at D = 30, median of {len(splits)}: {med['time_s']:.3f} s "
              f"(GP {med['gp_time_s']:.3f} s, constraints {med['constraint_time_s']:.3f} s, "
              f"SLSQP and Python {med['solver_time_s']:.3f} s), {med['n_iter']:.0f} iterations"]
    table = "\n".join(lines)
    print(table)
    out = {
        "config": {"n_windows": dyn.n_windows_, "history": HISTORY, "dim": 17, "gamma": DEFAULT_GAMMA,
                   "fit_s": fit_s, "quick": args.quick, "machine": platform.platform(),
                   "cpu_count": os.cpu_count()},
        "solves": rows, "ja_trajopt_d30": {"median": med, "runs": splits}, "markdown": table,
    }
    atomic_write_text(args.out, json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
