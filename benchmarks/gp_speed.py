"""TrajectoryGP speed: LML + gradient against scikit-learn, and eq. (4) rollouts.

1. Log marginal likelihood (eq. 6) and its gradient w.r.t. the log-hyperparameters, TrajectoryGP (trace form,
   O(N^2) memory) against scikit-learn's GaussianProcessRegressor with the same kernel
   (ConstantKernel * RBF(ARD) + WhiteKernel), which builds an N x N x (T*d + 2) gradient tensor. Same windows,
   T = 10, d = 17; median wall time of a few repeats, peak traced memory (tracemalloc) of one more call.
   scikit-learn is skipped where its tensor copies would pass --sklearn-max-gb.
2. Rollout time for D = 30 steps, d = 17: GPDynamics.rollout with the mean only (return_var=False) and with
   the variance (the D windows' variances in one batched solve after the mean rollout), against a direct
   eq. (4) loop over TrajectoryGP.predict(return_var=True) (one triangular solve per step).
   Targets: N = 2000, mean only <= 5 ms, with variance <= 50 ms.

    python benchmarks/gp_speed.py [--quick] [--out benchmarks/results/gp_speed.json]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import statistics
import sys
import time
import tracemalloc
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.ndimage import gaussian_filter1d

from humanpred._io import atomic_write_text
from humanpred.dynamics.gp import GPDynamics
from humanpred.gp.exact import TrajectoryGP

T_HISTORY, DIM, HORIZON = 10, 17, 30


def smooth_trajectories(n: int, length: int, d: int, seed: int) -> list[np.ndarray]:
    """Random smooth d-D trajectories (cumulative sums of smoothed noise), joint-angle-like (radians)."""
    rng = np.random.default_rng(seed)
    return [np.cumsum(gaussian_filter1d(rng.normal(size=(length, d)), 8, axis=0), axis=0) * 0.02
            for _ in range(n)]


def draw_windows(trajs: list[np.ndarray], n: int, T: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """n windows (n, T, d) at random start indices and their next states (n, d)."""
    rng = np.random.default_rng(seed)
    X, Y = [], []
    for _ in range(n):
        tr = trajs[rng.integers(len(trajs))]
        i = rng.integers(len(tr) - T)
        X.append(tr[i:i + T])
        Y.append(tr[i + T])
    return np.asarray(X), np.asarray(Y)


def timed(fn: Callable[[], Any], repeats: int) -> tuple[float, float]:
    """(median seconds over repeats, peak traced MiB of one extra call). On a shared machine the median
    also carries other processes' load; ``timed_min`` keeps the best repeat too."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    timed.last_min = min(times)
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return statistics.median(times), peak / 2**20


def sklearn_gpr(X: np.ndarray, Y: np.ndarray, gp: TrajectoryGP):
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    ls = 1.0 / np.sqrt(gp.alpha2_ * gp.theta_.ravel())
    kernel = ConstantKernel(gp.alpha1_) * RBF(ls) + WhiteKernel(1.0 / gp.beta_)
    return GaussianProcessRegressor(kernel, optimizer=None, alpha=1e-12, normalize_y=False).fit(
        X.reshape(len(X), -1), Y)


def bench_lml(sizes: list[int], repeats: int, max_gb: float, trajs: list[np.ndarray]) -> list[dict]:
    rows = []
    F = T_HISTORY * DIM
    for N in sizes:
        X, Y = draw_windows(trajs, N, T_HISTORY, seed=N)
        var_f = X.reshape(N, F).var(axis=0)
        gp = TrajectoryGP(alpha1=float(Y.var(0).mean()), theta=(1.0 / (F * var_f)).reshape(T_HISTORY, DIM),
                          beta=100.0 / float(Y.var(0).mean())).fit(X, Y, optimize=False)
        vec = gp.log_hyperparameters
        ours_t, ours_mb = timed(lambda vec=vec, gp=gp: gp._lml_and_grad(vec), 3 * repeats)  # it is cheap
        row: dict[str, Any] = {"N": N, "ours_s": ours_t, "ours_min_s": timed.last_min, "ours_peak_mib": ours_mb,
                               "ours_lml": gp.log_marginal_likelihood()}
        est_gb = 3 * N * N * (F + 2) * 8 / 1e9
        if est_gb <= max_gb:
            gpr = sklearn_gpr(X, Y, gp)
            theta = gpr.kernel_.theta
            sk_t, sk_mb = timed(lambda gpr=gpr, theta=theta: gpr.log_marginal_likelihood(theta, True),
                                repeats)
            sk_lml = float(gpr.log_marginal_likelihood_value_)
            row.update(sklearn_s=sk_t, sklearn_min_s=timed.last_min, sklearn_peak_mib=sk_mb, speedup=sk_t / ours_t,
                       memory_ratio=sk_mb / ours_mb, sklearn_lml=sk_lml,
                       lml_rel_diff=abs(sk_lml - row["ours_lml"]) / abs(sk_lml))
        else:
            row["sklearn_skipped"] = f"estimated {est_gb:.1f} GB > {max_gb} GB"
        rows.append(row)
        print(f"  lml N={N}: {row}", file=sys.stderr, flush=True)
    return rows


def bench_rollout(sizes: list[int], repeats: int, trajs: list[np.ndarray]) -> list[dict]:
    rows = []
    past = trajs[0][:T_HISTORY]
    for N in sizes:
        row: dict[str, Any] = {"N": N, "steps": HORIZON}
        X, Y = draw_windows(trajs, N, T_HISTORY, seed=N)
        gp = TrajectoryGP(alpha1=0.1, beta=1e4, theta=np.full((T_HISTORY, DIM), 0.1))
        gp.fit(X, Y, optimize=False)

        def direct(gp=gp) -> None:  # eq. (4): append each predicted mean to the window
            window = past.copy()
            for _ in range(HORIZON):
                mean, _var = gp.predict(window[None], return_var=True)
                window = np.concatenate([window[1:], mean], axis=0)

        row["direct_loop_s"], _ = timed(direct, repeats)
        try:
            dyn = GPDynamics(history=T_HISTORY, window_encoding="absolute", normalize=True, max_windows=N,
                             optimize=False).fit(trajs)
            mean, var = dyn.rollout(past, steps=HORIZON)
            assert mean.shape == (HORIZON, DIM) and var.shape == (HORIZON,)
            row["gpdynamics_s"], _ = timed(lambda dyn=dyn: dyn.rollout(past, steps=HORIZON), repeats)
            row["gpdynamics_min_s"] = timed.last_min
            row["gpdynamics_mean_only_s"], _ = timed(
                lambda dyn=dyn: dyn.rollout(past, steps=HORIZON, return_var=False), repeats)
            row["gpdynamics_mean_only_min_s"] = timed.last_min
            row["gpdynamics_windows"] = int(getattr(dyn, "n_windows_", N))
        except Exception as exc:  # noqa: BLE001 - report, keep the direct numbers
            row["gpdynamics_error"] = f"{type(exc).__name__}: {exc}"
        rows.append(row)
        print(f"  rollout N={N}: {row}", file=sys.stderr, flush=True)
    return rows


def markdown(lml: list[dict], roll: list[dict]) -> str:
    out = [f"LML + gradient, T={T_HISTORY}, d={DIM} (median wall time, best repeat in brackets; "
           "peak traced memory)", "",
           "| N | ours (ms) | sklearn (ms) | speed-up | ours peak (MiB) | sklearn peak (MiB) "
           "| memory ratio | LML rel. diff |",
           "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in lml:
        if "sklearn_s" in r:
            out.append(f"| {r['N']} | {1e3 * r['ours_s']:.1f} ({1e3 * r['ours_min_s']:.1f}) "
                       f"| {1e3 * r['sklearn_s']:.1f} ({1e3 * r['sklearn_min_s']:.1f}) "
                       f"| {r['speedup']:.0f}x | {r['ours_peak_mib']:.1f} | {r['sklearn_peak_mib']:.0f} "
                       f"| {r['memory_ratio']:.0f}x | {r['lml_rel_diff']:.1e} |")
        else:
            out.append(f"| {r['N']} | {1e3 * r['ours_s']:.1f} ({1e3 * r['ours_min_s']:.1f}) "
                       f"| skipped ({r['sklearn_skipped']}) | | "
                       f"{r['ours_peak_mib']:.1f} | | | |")
    out += ["", f"Rollout, D={HORIZON} steps, d={DIM} (median, best repeat in brackets)", "",
            "| N windows | GPDynamics mean only (ms) | GPDynamics with variance (ms) "
            "| per-step loop over TrajectoryGP.predict with variance (ms) |",
            "|---:|---:|---:|---:|"]
    for r in roll:
        if "gpdynamics_s" in r:
            g = (f"{1e3 * r['gpdynamics_mean_only_s']:.1f} ({1e3 * r['gpdynamics_mean_only_min_s']:.1f}) "
                 f"| {1e3 * r['gpdynamics_s']:.1f} ({1e3 * r['gpdynamics_min_s']:.1f})")
        else:
            g = f"n/a ({r.get('gpdynamics_error')}) |"
        out.append(f"| {r['N']} | {g} | {1e3 * r['direct_loop_s']:.1f} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small sizes (a smoke test, seconds)")
    ap.add_argument("--out", default="benchmarks/results/gp_speed.json", help="JSON results path")
    ap.add_argument("--repeats", type=int, default=None, help="timing repeats (default 3, quick 2)")
    ap.add_argument("--threads", type=int, default=1,
                    help="BLAS threads (threadpoolctl; 0 = the library's own setting). Default 1: on a shared, "
                    "oversubscribed machine multi-threaded BLAS mostly measures contention")
    ap.add_argument("--sklearn-max-gb", type=float, default=4.0,
                    help="skip scikit-learn where its N x N x (T*d+2) tensors would pass this (GB)")
    args = ap.parse_args(argv)
    repeats = args.repeats or (2 if args.quick else 3)
    lml_sizes = [100, 200] if args.quick else [250, 500, 1000]
    roll_sizes = [200, 400] if args.quick else [500, 1000, 2000]
    trajs = smooth_trajectories(40, 400, DIM, seed=0)
    t0 = time.perf_counter()
    with contextlib.ExitStack() as stack:
        if args.threads > 0:
            from threadpoolctl import threadpool_limits

            stack.enter_context(threadpool_limits(args.threads))
        lml = bench_lml(lml_sizes, repeats, args.sklearn_max_gb, trajs)
        roll = bench_rollout(roll_sizes, repeats, trajs)
    table = markdown(lml, roll)
    print(table)
    import sklearn

    result = {
        "config": {"T": T_HISTORY, "d": DIM, "horizon": HORIZON, "repeats": repeats, "quick": args.quick,
                   "sklearn_max_gb": args.sklearn_max_gb, "blas_threads": args.threads,
                   "load_average": os.getloadavg(), "python": platform.python_version(),
                   "numpy": np.__version__, "sklearn": sklearn.__version__, "cpu_count": os.cpu_count(),
                   "total_s": time.perf_counter() - t0},
        "lml_gradient": lml, "rollout": roll, "markdown": table,
    }
    path = atomic_write_text(args.out, json.dumps(result, indent=2) + "\n")
    print(f"\nwrote {path} ({result['config']['total_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
