"""Does calibration (GPDynamics(calibrate=True)) slow the rollout? The same fitted model, side by side.

A linear-prior sparse GP (M = 500) is fitted on synthetic smooth 3-D trajectories (4 x 2,000 frames, T = 10,
relative windows, 8,000 windows); then a D = 30 rollout with variance (GPDynamics.rollout) is timed with the
uncalibrated state (s = c0 = 1, p = q = 0) and with a calibrated one (s = 0.5, c0 = 2, p = 0.5, q = 1.5), the two
interleaved in each of ``--runs`` runs (median of ``--repeats`` calls each). The only extra work is the variance
scale of the observed window (one O(B T d) pass per rollout) and the weight s on the GP's mean. Timings on a
shared machine: the ratio within a run is what to trust.

    python benchmarks/calibration_speed.py [--runs 3] [--repeats 40] [--out benchmarks/results/calibration_speed.json]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from humanpred._io import atomic_write_text
from humanpred.dynamics.calibration_value import Calibration
from humanpred.dynamics.gp import GPDynamics

UNCALIBRATED = Calibration()
CALIBRATED = Calibration(residual_weight=0.5, variance_scale=2.0, variance_speed_power=0.5, variance_accel_power=1.5)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=40)
    ap.add_argument("--out", default="benchmarks/results/calibration_speed.json")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    t = np.linspace(0, 20, 2000)[:, None]
    trajs = [np.sin(t * rng.uniform(0.5, 1.5, 3) + rng.uniform(0, 6, 3)) + 0.01 * rng.normal(size=(2000, 3))
             for _ in range(4)]
    dyn = GPDynamics(history=10, window_encoding="relative", mean="linear", gp="sparse", n_inducing=500,
                     gp_options={"max_iter": 5}).fit(trajs)
    past = trajs[0][:10]

    def bench(calibration: Calibration) -> float:
        dyn.calibration_ = calibration
        ts = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            dyn.rollout(past, 30)
            ts.append(time.perf_counter() - t0)
        return float(np.median(ts) * 1e3)

    rows = [{"uncalibrated_ms": bench(UNCALIBRATED), "calibrated_ms": bench(CALIBRATED)} for _ in range(args.runs)]
    print("| run | uncalibrated (ms) | calibrated (ms) | ratio |\n|---:|---:|---:|---:|")
    for i, r in enumerate(rows):
        print(f"| {i} | {r['uncalibrated_ms']:.2f} | {r['calibrated_ms']:.2f} | "
              f"{r['calibrated_ms'] / r['uncalibrated_ms']:.3f} |")
    out = {"config": {**vars(args), "M": 500, "T": 10, "D": 30, "d": 3, "n_windows": dyn.n_windows_,
                      "load_average": os.getloadavg(), "cpu_count": os.cpu_count()}, "runs": rows}
    atomic_write_text(args.out, json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
