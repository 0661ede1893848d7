"""Goal inference over candidate objects: the endpoint likelihood and Dragan & Srinivasa's posterior over eq. (5)
costs vs two baselines.

Protocol: each test reach gets its true goal (the wrist at the reach end, reach frame) plus 4
distractors 0.2-0.4 m from it in seeded random directions, ``--draws`` draws per reach. At each fraction
f = 10 %, ..., 90 % of the reach observed (window = the T frames up to frame round(f * n)):

- ``endpoint``: P(g | xi) = N(g; predicted reach end, Sigma) of the learned endpoint model
  (humanpred.online.endpoint, fitted on the training reaches' wrist tracks; tau = 1, its fitted Gaussian);
- ``endpoint+cost``: the product of the endpoint likelihood and the ``posterior`` one (each its own tau);
- ``posterior``: P(g | xi) with V_g = eq. (5)'s cost towards g over ``--goal-horizon`` steps (linearized,
  humanpred.online.goals.GoalCosts), V_g(S) left out (the library default);
- ``dragan``: the same with Dragan & Srinivasa's onset normalisation exp(+V_g(S)/tau) (S = the reach's first
  window: the reach onset for HDM05, the rest posture before the movement for the synthetic reaches);
- ``nearest``: the goal nearest the wrist; ``ray``: the goal nearest the wrist's velocity ray (velocity over
  the last 5 frames).

Top-1 accuracy with a 95 % interval (bootstrap over reaches: draws of one reach are not independent), and
the true goal's mean posterior (tau calibrated on training reaches by calibrate_tau, same protocol). Wrist
error at half of the reach, predicting to the reach end (D = the remaining frames): the eq. (5) trajectory
towards the MAP goal (of ``endpoint``, and of ``posterior``) vs towards the true goal vs the gp_multistep
rollout (no goal); with ``--trajopt-reaches N`` also ja_trajopt on the first N test reaches, one draw each,
towards the endpoint MAP goal and the true goal. Model:
ja_multistep's GP (relative windows, T = 10) on the training side of each data set's standard split.

    python benchmarks/goal_inference.py [--quick] [--data synthetic-reaches,hdm05]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from humanpred import predictors
from humanpred._io import atomic_write_text
from humanpred.data.sources import open_dataset
from humanpred.evaluation.runner import standard_split
from humanpred.online.endpoint import EndpointModel, fit_on_reaches
from humanpred.online.goals import (
    GoalCosts,
    calibrate_tau,
    distractor_goals,
    nearest_goal,
    posterior,
    velocity_ray_goal,
)
from humanpred.representation import joint_positions
from humanpred.trajopt import SQP

FRACTIONS = np.round(np.arange(0.1, 0.91, 0.1), 2)
METHODS = ("endpoint", "endpoint+cost", "posterior", "dragan", "nearest", "ray")
T = 10
RESULTS = Path(__file__).resolve().parent / "results"


def load(name: str) -> Any:
    if name == "hdm05":
        root = Path(os.environ.get("HUMANPRED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
        return open_dataset(root / "hdm05_reach", "joint_angles")
    return open_dataset(name, "joint_angles")


def reach_cases(dyn: Any, trajs: list, goals_true: list, draws: int, seed: int, horizon: int,
                endpoint: EndpointModel) -> list[dict]:
    """Per reach, per fraction: V_g(Q) and V_g(S) for all draws' goals at once (one linearisation a window),
    and the endpoint model's cost c_g."""
    costs = GoalCosts(dyn, "joint_angles", horizon=horizon)
    rng = np.random.default_rng(seed)
    out = []
    for r, (Q, g) in enumerate(zip(trajs, goals_true, strict=True)):
        sets = np.stack([distractor_goals(g, 4, rng) for _ in range(draws)])  # (draws, 5, 3)
        flat = sets.reshape(-1, 3)
        v_s = costs(Q[:T], flat)["cost"].reshape(draws, 5)
        wrist = joint_positions("joint_angles", Q)["wrist"]
        n = len(Q)
        for f in FRACTIONS:
            q = int(np.clip(round(f * n), T, n - 1))
            res = costs(Q[q - T : q], flat)
            c_end = endpoint.cost(wrist[max(0, q - endpoint.window) : q], flat).reshape(draws, 5)
            vel = (wrist[q - 1] - wrist[q - 6]) / 5.0
            out.append({"reach": r, "fraction": float(f), "v_q": res["cost"].reshape(draws, 5), "v_s": v_s,
                        "endpoint": c_end,
                        "nearest": np.array([nearest_goal(wrist[q - 1], s) for s in sets]),
                        "ray": np.array([velocity_ray_goal(wrist[q - 1], vel, s) for s in sets]),
                        "time_s": res["time_s"], "sets": sets, "q": q})
    return out


def calibrate(cases: list[dict]) -> dict[str, float]:
    """tau per method on training reaches. The endpoint model's Gaussian was fitted on those same reaches, so
    calibrating its tau there would be in-sample: it keeps tau = 1 (the fitted Gaussian itself)."""
    taus = {"endpoint": 1.0, "endpoint+cost": 1.0}
    for method, norm in (("posterior", False), ("dragan", True)):
        dv = [c["v_q"][k] - (c["v_s"][k] if norm else 0.0) for c in cases for k in range(len(c["v_q"]))]
        taus[method] = calibrate_tau(dv, [0] * len(dv))[0]
    return taus


def bootstrap_ci(per_reach: np.ndarray, n_boot: int = 2000, seed: int = 0) -> tuple[float, float]:
    """95 % interval of the mean over reaches (each reach's own mean over draws), resampling reaches."""
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(per_reach), (n_boot, len(per_reach)))
    m = per_reach[idx].mean(axis=1)
    return float(np.percentile(m, 2.5)), float(np.percentile(m, 97.5))


def top1(scores: np.ndarray) -> np.ndarray:
    """Per row of (n, K) scores, the credit of the true goal (column 0) being the top: 1 when it is alone at the
    top, 1 / m when m goals tie there (so that a tie never favours the true goal's place in the list)."""
    top = scores >= scores.max(axis=1, keepdims=True)
    return top[:, 0] / top.sum(axis=1)


def method_costs(c: dict, method: str, taus: dict[str, float]) -> np.ndarray:
    """(draws, 5) costs whose softmax(-cost / tau) is the method's posterior, tau = taus[method]."""
    if method == "posterior":
        return c["v_q"]
    if method == "dragan":
        return c["v_q"] - c["v_s"]
    if method == "endpoint":
        return c["endpoint"]
    return c["endpoint"] + c["v_q"] / taus["posterior"]  # endpoint+cost: both likelihoods, each its own tau


def posteriors(c: dict, method: str, taus: dict[str, float]) -> np.ndarray:
    cost = method_costs(c, method, taus)
    return np.stack([posterior(cost[k], np.zeros(5), np.full(5, 0.2), taus[method]) for k in range(len(cost))])


def score(cases: list[dict], taus: dict[str, float]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for method in METHODS:
        rows = []
        for f in FRACTIONS:
            cs = [c for c in cases if c["fraction"] == float(f)]
            hits, ptrue = [], []
            for c in cs:
                if method in ("nearest", "ray"):
                    hits.append((c[method] == 0).mean())
                    continue
                post = posteriors(c, method, taus)
                hits.append(top1(np.log(post)).mean())
                ptrue.append(post[:, 0].mean())
            hits_a = np.array(hits)
            lo, hi = bootstrap_ci(hits_a)
            rows.append({"fraction": float(f), "top1": float(hits_a.mean()), "ci95": [lo, hi],
                         "true_goal_posterior": float(np.mean(ptrue)) if ptrue else None})
        out[method] = rows
    return out


def wrist_errors(dyn: Any, test_trajs: list, cases: list[dict], taus: dict, n_trajopt: int, quiet: bool) -> dict:
    """At half the reach, to its end: eq. (5) towards the MAP goal (of the endpoint likelihood, and of the cost
    posterior) / the true goal; gp_multistep; ja_trajopt (towards the endpoint likelihood's MAP goal)."""
    err = {"map_goal": [], "map_goal_cost_posterior": [], "true_goal": [], "gp_multistep": []}
    top = {"ja_trajopt_map_goal": [], "ja_trajopt_true_goal": []}
    ja = predictors.from_dynamics("ja_trajopt", dyn, representation="joint_angles", solver=SQP(max_iter=100))
    for c in [c for c in cases if c["fraction"] == 0.5]:
        Q = test_trajs[c["reach"]]
        q = c["q"]
        D = len(Q) - q
        if D < 2:
            continue
        truth = joint_positions("joint_angles", Q[q:])["wrist"]
        gc = GoalCosts(dyn, "joint_angles", horizon=D)
        n = len(c["sets"])
        maps = [np.argmax(posteriors(c, m, taus), axis=1) for m in ("endpoint", "posterior")]
        goals = np.stack([c["sets"][k][m[k]] for m in maps for k in range(n)] + [c["sets"][0][0]])
        res = gc(Q[q - T : q], goals)
        W = joint_positions("joint_angles", res["trajectories"])["wrist"]  # (2 draws + 1, D, 3)
        e = np.linalg.norm(W - truth[None], axis=2).mean(axis=1)
        err["map_goal"].append(float(e[:n].mean()))
        err["map_goal_cost_posterior"].append(float(e[n : 2 * n].mean()))
        err["true_goal"].append(float(e[-1]))
        roll = joint_positions("joint_angles", dyn.rollout(Q[q - T : q], D)[0])["wrist"]
        err["gp_multistep"].append(float(np.linalg.norm(roll - truth, axis=1).mean()))
        if c["reach"] < n_trajopt:
            for key, goal in (("ja_trajopt_true_goal", c["sets"][0][0]), ("ja_trajopt_map_goal", goals[0])):
                t0 = time.perf_counter()
                result = ja.predict_result(Q[q - T : q], D, goal)
                X = result.states
                wj = joint_positions("joint_angles", X)["wrist"]
                top[key].append(float(np.linalg.norm(wj - truth, axis=1).mean()))
                if not quiet:
                    print(f"  ja_trajopt reach {c['reach']} {key}: {top[key][-1]:.3f} m "
                          f"({time.perf_counter() - t0:.1f} s, success={result.solver.success})", flush=True)
    out = {k: {"mean_m": float(np.mean(v)), "sem_m": float(np.std(v) / np.sqrt(len(v))), "n": len(v)}
           for k, v in {**err, **top}.items() if v}
    if "map_goal" in out:
        out["ratio_map_to_true"] = out["map_goal"]["mean_m"] / out["true_goal"]["mean_m"]
        out["ratio_cost_posterior_map_to_true"] = (out["map_goal_cost_posterior"]["mean_m"]
                                                   / out["true_goal"]["mean_m"])
    if top["ja_trajopt_true_goal"]:
        out["ratio_ja_trajopt_map_to_true"] = (out["ja_trajopt_map_goal"]["mean_m"]
                                               / out["ja_trajopt_true_goal"]["mean_m"])
    return out


def plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [k for k in results if k != "config"]
    fig, axes = plt.subplots(1, len(names), figsize=(5.2 * len(names), 4), squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        for method, color in zip(METHODS, ("C1", "C4", "C0", "C3", "C7", "C2"), strict=True):
            rows = results[name]["accuracy"][method]
            f = [100 * r["fraction"] for r in rows]
            ax.plot(f, [r["top1"] for r in rows], "o-", color=color, label=method)
            ax.fill_between(f, [r["ci95"][0] for r in rows], [r["ci95"][1] for r in rows], color=color, alpha=0.15)
        ax.axhline(0.2, color="k", lw=0.8, ls=":", label="chance (1 of 5)")
        ax.axhline(0.8, color="k", lw=0.8, ls="--")
        ax.set(xlabel="% of the reach observed", ylabel="top-1 accuracy", ylim=(0, 1.02), title=name)
        ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default="synthetic-reaches,hdm05")
    ap.add_argument("--draws", type=int, default=20)
    ap.add_argument("--max-windows", type=int, default=300)
    ap.add_argument("--goal-horizon", type=int, default=30)
    ap.add_argument("--calib-reaches", type=int, default=12)
    ap.add_argument("--trajopt-reaches", type=int, default=0)
    ap.add_argument("--max-iter", type=int, default=50, help="GP hyperparameter iterations")
    ap.add_argument("--quick", action="store_true", help="5 test reaches, 4 draws (a smoke run)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--out", default=str(RESULTS / "goal_inference.json"))
    args = ap.parse_args()
    if args.quick:
        args.draws, args.calib_reaches = 4, 4
    results: dict[str, Any] = {"config": {
        "draws": args.draws, "distractors": 4, "distractor_distance_m": [0.2, 0.4], "fractions": FRACTIONS.tolist(),
        "goal_horizon": args.goal_horizon, "max_windows": args.max_windows, "history": T,
        "representation": "joint_angles", "V_g": "linearized eq. (5) (GoalCosts)", "seed": args.seed,
        "machine": f"{platform.node()} ({os.cpu_count()} cores, shared with other jobs: timings are noisy)"}}
    for name in args.data.split(","):
        t0 = time.perf_counter()
        data = load(name)
        train, test, split = standard_split(data, args.seed)
        pred = predictors.get("ja_multistep", max_windows=args.max_windows, seed=args.seed,
                              gp_options={"max_iter": args.max_iter})
        pred.fit(train.trajectories)
        dyn = pred.dynamics
        endpoint = fit_on_reaches(train)
        test_trajs, test_goals = list(test.trajectories), list(test.goals)
        if args.quick:
            test_trajs, test_goals = test_trajs[:5], test_goals[:5]
        ci = np.random.default_rng(args.seed + 1).permutation(len(train))[: args.calib_reaches]
        calib = reach_cases(dyn, [train.trajectories[i] for i in ci], [train.goals[i] for i in ci],
                            max(4, args.draws // 4), args.seed + 7, args.goal_horizon, endpoint)
        taus = calibrate(calib)
        cases = reach_cases(dyn, test_trajs, test_goals, args.draws, args.seed, args.goal_horizon, endpoint)
        acc = score(cases, taus)
        werr = wrist_errors(dyn, test_trajs, cases, taus, args.trajopt_reaches, args.quiet)
        times = np.array([c["time_s"] for c in cases])
        results[name] = {
            "n_train": len(train), "n_test_reaches": len(test_trajs), "split": split, "tau": taus,
            "endpoint_model": {"rms_m": endpoint.rms_m_, "n_samples": endpoint.n_samples_},
            "accuracy": acc, "wrist_error_half_reach": werr,
            "goal_cost_ms_for_all_draws": {"p50": float(np.median(times) * 1e3), "goals": 5 * args.draws},
            "wall_s": time.perf_counter() - t0,
        }
        print(f"\n{name}: {len(test_trajs)} test reaches x {args.draws} draws, tau {taus}")
        print(f"{'observed':>9} " + " ".join(f"{m:>18}" for m in METHODS))
        for i, f in enumerate(FRACTIONS):
            cells = []
            for m in METHODS:
                r = acc[m][i]
                cells.append(f"{r['top1']:.2f} [{r['ci95'][0]:.2f}, {r['ci95'][1]:.2f}]")
            print(f"{100 * f:8.0f}% " + " ".join(f"{c:>18}" for c in cells))
        for m in ("endpoint", "posterior"):
            print(f"true goal's posterior ({m}): " + " ".join(f"{r['true_goal_posterior']:.2f}" for r in acc[m]))
        print("wrist error at half the reach, to its end (m): " + ", ".join(
            f"{k} {v['mean_m']:.3f} +- {v['sem_m']:.3f}" for k, v in werr.items() if isinstance(v, dict)))
        print(f"MAP / true goal error ratio: endpoint {werr.get('ratio_map_to_true', float('nan')):.3f}, cost "
              f"posterior {werr.get('ratio_cost_posterior_map_to_true', float('nan')):.3f}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, json.dumps(results, indent=1) + "\n")
    png = out.with_suffix(".png")
    plot(results, png)
    print(f"wrote {out} and {png}")


if __name__ == "__main__":
    main()
