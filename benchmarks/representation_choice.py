"""Which GP window encoding predicts better: absolute or relative?

Runs gp_multistep (the default preset's GP, uncalibrated) with both window encodings over several seeds and
training sizes on the paper's ``synthetic_dataset`` (D = 30, T = 10), then on reaching data (the built-in
synthetic reaches and, when the shared data is there, HDM05 grabHighR; 300 training windows, 60 test windows,
seed 0) in the wrist, arm and joint-angle representations. Prints Markdown tables and writes JSON.

    python benchmarks/representation_choice.py [--quick] [--out benchmarks/results/representation_choice.json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from humanpred._io import atomic_write_text
from humanpred.data import synthetic_dataset
from humanpred.evaluation.runner import ExperimentConfig, run_experiment


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="benchmarks/results/representation_choice.json")
    args = ap.parse_args()
    seeds = [0, 1] if args.quick else [0, 1, 2, 3, 4]
    sizes = [50, 200] if args.quick else [50, 200, 500, 1000]
    rows = []
    for size in sizes:
        for rep in ("absolute", "relative"):
            errs, t0 = [], time.perf_counter()
            for seed in seeds:
                data = synthetic_dataset(100, seed=seed)
                cfg = ExperimentConfig(horizon=30, history=10, n_test_windows=200, max_train_windows=size,
                                       seed=seed, method_options={"gp_multistep": {"window_encoding": rep}})
                res = run_experiment(data, ["gp_multistep"], cfg, progress=False)
                errs.append(res["synthetic"]["gp_multistep"]["state"]["mean"])
            rows.append({"training_size": size, "representation": rep, "mean_error": float(np.mean(errs)),
                         "sd_over_seeds": float(np.std(errs, ddof=1)), "per_seed": errs,
                         "time_s": time.perf_counter() - t0})
    print("| training windows | representation | mean error (D=30) | SD over seeds |")
    print("|---|---|---|---|")
    for r in rows:
        print(f"| {r['training_size']} | {r['representation']} | {r['mean_error']:.4f} | {r['sd_over_seeds']:.4f} |")
    mocap = mocap_rows(quick=args.quick)
    print("\n| data | representation | GP representation | shoulder | elbow | wrist |")
    print("|---|---|---|---|---|---|")
    for r in mocap:
        e = r["mean_error_m"]
        print(f"| {r['data']} | {r['representation']} | {r['gp_representation']} | "
              + " | ".join(f"{e[j]:.4f}" if j in e else "" for j in ("shoulder", "elbow", "wrist")) + " |")
    atomic_write_text(args.out, json.dumps({"seeds": seeds, "rows": rows, "mocap": mocap}, indent=1) + "\n")
    print(f"wrote {args.out}")


def mocap_rows(quick: bool) -> list[dict]:
    """gp_multistep / ja_multistep with both GP representations on reaching data."""
    import os
    from pathlib import Path

    from humanpred.data.sources import open_dataset

    hdm05 = Path(os.environ.get("HUMANPRED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
    sources = [("synthetic-reaches", "synthetic-reaches")]
    if (hdm05 / "hdm05_reach").is_dir():
        sources.append(("hdm05", str(hdm05 / "hdm05_reach")))
    reps = ["joint_angles"] if quick else ["wrist", "arm", "joint_angles"]
    out = []
    for label, src in sources:
        for rep in reps:
            data = open_dataset(src, rep)
            method = "ja_multistep" if rep == "joint_angles" else "gp_multistep"
            for gp_rep in ("absolute", "relative"):
                cfg = ExperimentConfig(horizon=30, n_test_windows=60, max_train_windows=300,  # the uncalibrated GP
                                       method_options={method: {"window_encoding": gp_rep, "calibrate": False}})
                res = run_experiment(data, [method], cfg, dataset_name=label, progress=False)[label][method]
                out.append({"data": label, "representation": rep, "gp_representation": gp_rep,
                            "mean_error_m": {j: v["mean"] for j, v in res.items() if isinstance(v, dict)}})
    return out


if __name__ == "__main__":
    main()
