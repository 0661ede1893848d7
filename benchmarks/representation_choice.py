"""Which GP state representation predicts the paper's synthetic data better: absolute or relative?

Runs gp_multistep with both representations over several seeds and training sizes on
``synthetic_dataset`` (D = 30, T = 10), prints a Markdown table and writes JSON.

    python benchmarks/representation_choice.py [--quick] [--out benchmarks/results/representation_choice.json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from humanpred.data import synthetic_dataset
from humanpred.data.dataset import atomic_write_text
from humanpred.evaluation import ExperimentConfig, run_experiment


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
                                       seed=seed, method_options={"gp_multistep": {"gp_representation": rep}})
                res = run_experiment(data, ["gp_multistep"], cfg, progress=False)
                errs.append(res["synthetic"]["gp_multistep"]["state"]["mean"])
            rows.append({"training_size": size, "representation": rep, "mean_error": float(np.mean(errs)),
                         "sd_over_seeds": float(np.std(errs, ddof=1)), "per_seed": errs,
                         "time_s": time.perf_counter() - t0})
    print("| training windows | representation | mean error (D=30) | SD over seeds |")
    print("|---|---|---|---|")
    for r in rows:
        print(f"| {r['training_size']} | {r['representation']} | {r['mean_error']:.4f} | {r['sd_over_seeds']:.4f} |")
    atomic_write_text(args.out, json.dumps({"seeds": seeds, "rows": rows}, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
