"""The same evaluation sweep locally and on a Dask LocalCluster of 1 and 2 workers: wall time, and whether the
results are the same bits.

The sweep: ja_trajopt and lin_pred (plus gp_multistep) on test windows of the built-in synthetic reaches in
joint angles, one SLSQP solve per window (the work the scheduler distributes). The methods are fitted once
(GP on 200 windows); each run then scores them with ``score_predictors`` inside its executor. "cluster
start" is starting the LocalCluster and importing the solver's modules on its workers; "scoring" includes
scattering the fitted predictor. The results of every run are compared with the first, timings and the
scheduler entry left out. The runs are made in turn, ``--repeats`` times (the speed-up is of the best of each),
and each records the CPU seconds its processes (this one and the workers) spent scoring: CPU / wall is the
number of cores the run got, which tells a machine busy with other work (2 workers at well under 2 cores) from
overhead of the scheduler (more CPU seconds for the same work).

    python benchmarks/scheduler_workers.py [--quick] [--windows 48] [--repeats 2]
        [--out benchmarks/results/scheduler_workers.json]
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import time

from humanpred._io import atomic_write_text
from humanpred.data.sources import open_dataset
from humanpred.evaluation.parallel import Executor
from humanpred.evaluation.report import without_timings
from humanpred.evaluation.runner import fit_methods, score_predictors, standard_split
from humanpred.trajopt import SQP

METHODS = ["lin_pred", "gp_multistep", "ja_trajopt"]


def _warm(ex: Executor) -> None:
    """Import the solver's modules on every worker (seconds: Pinocchio, scipy), so that the timed part is the work."""
    if ex.client is not None:
        ex.client.run(importlib.import_module, "humanpred.predictors.trajopt")
        ex.client.run(importlib.import_module, "humanpred.trajopt")


def _cpu_s() -> float:
    """User + system CPU seconds of this process (run on each worker by ``client.run``)."""
    t = os.times()
    return t.user + t.system


def _cpu_all(ex: Executor) -> float:
    """CPU seconds of this process and of the executor's Dask workers."""
    return _cpu_s() + (sum(ex.client.run(_cpu_s).values()) if ex.client is not None else 0.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="4 windows, 10 SLSQP iterations (a smoke run)")
    ap.add_argument("--windows", type=int, default=16, help="test windows (default: %(default)s)")
    ap.add_argument("--repeats", type=int, default=2, help="rounds of the three runs (default: %(default)s)")
    ap.add_argument("--out", default="benchmarks/results/scheduler_workers.json")
    args = ap.parse_args()
    n_windows, max_iter = (4, 10) if args.quick else (args.windows, 50)
    data = open_dataset("synthetic-reaches", "joint_angles", seed=0)
    train, test, _ = standard_split(data, 0)
    t0 = time.perf_counter()
    fitted = fit_methods(train, METHODS, 10, 200, 0, {"ja_trajopt": {"solver": SQP(max_iter=max_iter)}})
    fit_s = time.perf_counter() - t0
    runs = [("local, 1 process", 1, None), ("Dask LocalCluster, 1 worker", 1, "local"),
            ("Dask LocalCluster, 2 workers", 2, "local")]
    rows, reference = [], None
    for rnd in range(args.repeats):
        for label, jobs, scheduler in runs:
            load_before = os.getloadavg()[0]
            t0 = time.perf_counter()
            with Executor(jobs, scheduler) as ex:
                _warm(ex)
                start_s = time.perf_counter() - t0
                cpu0, t0 = _cpu_all(ex), time.perf_counter()
                res, _ = score_predictors(fitted, {"joint_angles": test}, "joint_angles", 30, 10, n_windows,
                                          "last_step", 0)
                work_s = time.perf_counter() - t0
                cpu_s = _cpu_all(ex) - cpu0
            entry = res["ja_trajopt"]
            text = json.dumps(without_timings(res), sort_keys=True)
            reference = reference or text
            rows.append({"run": label, "round": rnd, "jobs": jobs, "scheduler": scheduler, "start_s": start_s,
                         "work_s": work_s, "ja_trajopt_s": entry["predict_time_s_per_window"] * n_windows,
                         "cpu_s": cpu_s, "cores_used": cpu_s / work_s, "load_average_before": load_before,
                         "ja_trajopt_wrist_mean_m": entry["wrist"]["mean"], "same_results_as_first": text == reference})
    best = {label: min(r["ja_trajopt_s"] for r in rows if r["run"] == label) for label, _, _ in runs}
    base = best[runs[1][0]]
    print(f"{n_windows} windows of ja_trajopt (D = 30, max_iter {max_iter}), GP fit {fit_s:.1f} s, "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} (1 min) at the end\n")
    print("| run | round | load before | cluster start (s) | scoring (s) | ja_trajopt windows (s) | CPU (s) "
          "| cores used | wrist mean (m) | same results |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['run']} | {r['round']} | {r['load_average_before']:.1f} | {r['start_s']:.1f} | "
              f"{r['work_s']:.1f} | {r['ja_trajopt_s']:.1f} | {r['cpu_s']:.1f} | {r['cores_used']:.2f} | "
              f"{r['ja_trajopt_wrist_mean_m']:.4f} | {r['same_results_as_first']} |")
    print("\nbest of each, speed-up vs 1 worker: " + ", ".join(f"{k} {v:.1f} s ({base / v:.2f}x)"
                                                                for k, v in best.items()))
    out = {"n_windows": n_windows, "max_iter": max_iter, "fit_s": fit_s, "cpus": os.cpu_count(),
           "machine": platform.platform(), "load_average": os.getloadavg(), "rows": rows,
           "best_ja_trajopt_s": best, "speed_up_vs_1_worker": {k: base / v for k, v in best.items()}}
    atomic_write_text(args.out, json.dumps(out, indent=1) + "\n")
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
