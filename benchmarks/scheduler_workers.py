"""The same evaluation sweep locally and on a Dask LocalCluster of 1 and 2 workers: wall time, and whether the
results are the same bits.

The sweep: ja_trajopt and lin_pred (plus gp_multistep) on test windows of the built-in synthetic reaches in
joint angles, one SLSQP solve per window (the work the scheduler distributes). Each run is the whole
``run_experiment`` (GP fit in this process, then the windows), so the Dask rows include starting the cluster
and scattering the fitted predictor. The results of every run are compared with the first, timings and the
scheduler entry left out.

    python benchmarks/scheduler_workers.py [--quick] [--out benchmarks/results/scheduler_workers.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

from humanpred.data.dataset import atomic_write_text
from humanpred.data.sources import open_dataset
from humanpred.evaluation.report import without_timings
from humanpred.evaluation.runner import ExperimentConfig, run_experiment

METHODS = ["lin_pred", "gp_multistep", "ja_trajopt"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="4 windows, 10 SLSQP iterations (a smoke run)")
    ap.add_argument("--windows", type=int, default=16, help="test windows (default: %(default)s)")
    ap.add_argument("--out", default="benchmarks/results/scheduler_workers.json")
    args = ap.parse_args()
    n_windows, max_iter = (4, 10) if args.quick else (args.windows, 50)
    data = open_dataset("synthetic-reaches", "joint_angles", seed=0)
    runs = [("local, 1 process", 1, None), ("Dask LocalCluster, 1 worker", 1, "local"),
            ("Dask LocalCluster, 2 workers", 2, "local")]
    rows, reference = [], None
    for label, jobs, scheduler in runs:
        cfg = ExperimentConfig(horizon=30, n_test_windows=n_windows, max_train_windows=200, jobs=jobs,
                               scheduler=scheduler, method_options={"ja_trajopt": {"max_iter": max_iter}})
        t0 = time.perf_counter()
        res = run_experiment(data, METHODS, cfg, dataset_name="synthetic-reaches", progress=False)
        wall = time.perf_counter() - t0
        entry = res["synthetic-reaches"]["ja_trajopt"]
        text = json.dumps(without_timings(res), sort_keys=True)
        reference = reference or text
        rows.append({"run": label, "jobs": jobs, "scheduler": scheduler, "wall_s": wall,
                     "ja_trajopt_predict_s": entry["predict_time_s_per_window"] * n_windows,
                     "ja_trajopt_wrist_mean_m": entry["wrist"]["mean"], "same_results_as_first": text == reference})
    base = rows[1]["ja_trajopt_predict_s"]
    print(f"{n_windows} windows of ja_trajopt (D = 30, SLSQP max_iter {max_iter}), {os.cpu_count()} CPUs\n")
    print("| run | wall (s) | ja_trajopt windows (s) | speed-up vs 1 worker | wrist mean (m) | same results |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['run']} | {r['wall_s']:.1f} | {r['ja_trajopt_predict_s']:.1f} | "
              f"{base / r['ja_trajopt_predict_s']:.2f} | {r['ja_trajopt_wrist_mean_m']:.4f} | "
              f"{r['same_results_as_first']} |")
    out = {"n_windows": n_windows, "max_iter": max_iter, "cpus": os.cpu_count(), "machine": platform.platform(),
           "load_average": os.getloadavg(), "rows": rows}
    atomic_write_text(args.out, json.dumps(out, indent=1) + "\n")
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
