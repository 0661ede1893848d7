"""Only the 1 s study of ``humanpred reproduce`` on one reaching dataset: the joint-angle GP
(ja_multistep, N = --max-windows) fitted on the training actors' reaches, then
:func:`humanpred.evaluation.reproduce.long_reach_experiment` on the whole test clips.

The windows' trajectory optimisations run on :class:`humanpred.evaluation.parallel.Executor` (``--jobs`` processes,
or Dask with ``--scheduler local|ADDRESS``); the results are the same wherever they ran.

    python benchmarks/reach_1s.py --data synthetic-reaches|PATH [--max-windows 300] [--jobs 1]
        [--scheduler ADDRESS|local] [--max-test-windows N] [--stride 6] [--out benchmarks/results/reach_1s_<data>.json]
"""

from __future__ import annotations

import argparse
import json
import os
import time

from humanpred._io import atomic_write_text
from humanpred.cli.options import add_scheduler_options
from humanpred.evaluation.long_reach import LONG_STRIDE
from humanpred.evaluation.parallel import Executor
from humanpred.evaluation.reproduce import (
    ReproduceConfig,
    dataset_label,
    fit_gp_methods,
    load_reaches,
    long_reach_experiment,
    resolve_data,
)
from humanpred.evaluation.runner import standard_split


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default="synthetic-reaches")
    ap.add_argument("--max-windows", type=int, default=300, help="GP training windows")
    ap.add_argument("--gp-iter", type=int, default=200)
    ap.add_argument("--max-test-windows", type=int, default=None, help="cap on the study's windows (default all)")
    ap.add_argument("--stride", type=int, default=LONG_STRIDE,
                    help="frames between window starts (default %(default)s)")
    ap.add_argument("--out", default=None)
    add_scheduler_options(ap)
    args = ap.parse_args()
    spec = resolve_data(args.data)
    label = dataset_label(spec)
    cfg = ReproduceConfig.sized(train_windows=args.max_windows, gp_max_iter=args.gp_iter, jobs=args.jobs,
                                scheduler=args.scheduler, n_long_windows=args.max_test_windows, long_stride=args.stride,
                                progress=False)
    t0 = time.perf_counter()
    reaches = load_reaches(spec, cfg.seed)
    splits = {rep: standard_split(d, cfg.seed) for rep, d in reaches.items()}
    ja = fit_gp_methods(splits["joint_angles"][0], cfg.train_windows, cfg, long=True)
    tests = {rep: s[1] for rep, s in splits.items()}
    with Executor(cfg.jobs, cfg.scheduler) as ex:
        res, detail = long_reach_experiment(ja, tests, cfg)
        where = ex.describe()
    info = detail["info"]
    lines = [f"{label}: {info.get('n_windows')} windows from {info.get('n_clips')} test clips, D = {cfg.long_horizon}",
             "| method | wrist (m) | wrist SD over clips | elbow (m) | shoulder (m) | trajopt success |",
             "|---|---|---|---|---|---|"]
    for m, e in res.items():
        lines.append(f"| {m} | {e['wrist']['mean']:.3f} | {e['wrist']['sd']:.3f} | {e['elbow']['mean']:.3f} | "
                     f"{e['shoulder']['mean']:.3f} | {e.get('trajopt_success_rate', '')} |")
    if "ja_trajopt_over_lin_pred_wrist" in info:
        lines.append(f"ja_trajopt / lin_pred (wrist) = {info['ja_trajopt_over_lin_pred_wrist']:.3f}; elbow ja_trajopt "
                     f"{info['elbow_ja_trajopt_vs_ja_multistep'][0]:.3f} m vs ja_multistep "
                     f"{info['elbow_ja_trajopt_vs_ja_multistep'][1]:.3f} m")
    table = "\n".join(lines)
    print(table)
    out = args.out or os.path.join("benchmarks", "results", f"reach_1s_{label}.json")
    atomic_write_text(out, json.dumps({"data": label, "results": res, "info": info, "markdown": table,
                                       "total_s": time.perf_counter() - t0, "scheduler": where,
                                       "gp": ja["ja_multistep"].dynamics.get_config()}, indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
