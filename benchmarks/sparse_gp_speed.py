"""SparseTrajectoryGP speed: the fit on >= 50,000 windows, the bound + gradient against GPyTorch's SGPR, and
D = 30 rollouts with variance.

Data: synthetic smooth 17-D trajectories (cumulative sums of Gaussian-smoothed noise, joint-angle-like, radians),
cut into every window of T = 10 states (humanpred.data.windows.make_windows), relative to the window's last state;
the output is the increment to the next state.

1. fit: SparseTrajectoryGP(n_inducing=500, n_subset=S) on all N windows: k-means++ inducing windows on all of
   them, the hyperparameters by L-BFGS-B on the bound of a seeded subset of S windows, then the posterior (and the
   bound) on all N windows. Also one bound + gradient on all N windows, and the accuracy on held-out windows
   against constant velocity (so a fast but useless fit would show).
2. bound + gradient against GPyTorch's SGPR (InducingPointKernel over ScaleKernel(ARD RBF), float64,
   ExactMarginalLogLikelihood loss + backward) on the same windows, inducing
   windows and hyperparameters; the k columns share the kernel evaluation, each column's mll (its low-rank
   Woodbury path; a batch of targets would fall back to dense or stochastic log-determinants) times N, summed,
   one backward. Both single-threaded, measured in one run (the ratio is what to trust on a shared machine).
3. rollout: eq. (4) with the variance, D = 30 steps, a loop over SparseTrajectoryGP.predict(return_var=True) as
   GPDynamics.rollout does (and predict_with_gradients on the 30 windows, what trajectory optimisation calls).

    python benchmarks/sparse_gp_speed.py [--quick] [--out benchmarks/results/sparse_gp_speed.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.ndimage import gaussian_filter1d
from threadpoolctl import threadpool_limits

from humanpred._io import atomic_write_text
from humanpred.data.windows import make_windows
from humanpred.gp.sparse import SparseTrajectoryGP

T_HISTORY, DIM, HORIZON, M_INDUCING = 10, 17, 30, 500
TARGETS = {"fit_s": 300.0, "fit_stretch_s": 120.0, "rollout_ms": 8.0}


def trajectories(n_traj: int, length: int, seed: int, noise: float = 5e-4) -> list[np.ndarray]:
    """n_traj smooth random trajectories (length, d): cumulative sums of smoothed noise (radians), plus white
    measurement noise of SD ``noise`` (radians; mocap joint angles are not exactly smooth)."""
    rng = np.random.default_rng(seed)
    return [np.cumsum(gaussian_filter1d(rng.normal(size=(length, DIM)), 8, axis=0), axis=0) * 0.02
            + noise * rng.normal(size=(length, DIM)) for _ in range(n_traj)]


def windows(trajs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Every window (N, T, d) of the trajectories, relative to its last state (GPDynamics' "relative"
    encoding), and the increment to the next state (N, d)."""
    w = make_windows(trajs, T_HISTORY, 1)
    last = w.past[:, -1:]
    return w.past - last, w.future[:, 0] - last[:, 0]


def timed(fn: Callable[[], Any], repeats: int) -> tuple[float, float, float]:
    """(median wall, min wall, median CPU) seconds of fn over repeats. The CPU time of this process (one BLAS
    thread) is what the wall time would be on an idle core; on the shared machine the wall time is longer."""
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), min(wall), statistics.median(cpu)


def bench_fit(X: np.ndarray, Y: np.ndarray, Xte: np.ndarray, Yte: np.ndarray, n_subset: int, max_iter: int
              ) -> tuple[SparseTrajectoryGP, dict[str, Any]]:
    t0, c0 = time.perf_counter(), time.process_time()
    gp = SparseTrajectoryGP(n_inducing=M_INDUCING, n_subset=n_subset, max_iter=max_iter).fit(X, Y)
    fit_s, fit_cpu = time.perf_counter() - t0, time.process_time() - c0
    info = gp.fit_info_
    t1, c1 = time.perf_counter(), time.process_time()
    bound, grad = gp.log_marginal_likelihood(eval_gradient=True)
    grad_s, grad_cpu = time.perf_counter() - t1, time.process_time() - c1
    rmse = float(np.sqrt(np.mean(np.sum((gp.predict(Xte) - Yte) ** 2, axis=1))))
    cv = Xte[:, -1] - Xte[:, -2]  # constant velocity: the last increment again
    rmse_cv = float(np.sqrt(np.mean(np.sum((cv - Yte) ** 2, axis=1))))
    row = {"N": len(X), "M": M_INDUCING, "n_subset": n_subset, "fit_s": fit_s, "fit_cpu_s": fit_cpu,
           "bound_grad_all_cpu_s": grad_cpu, "alpha1": gp.alpha1_, "alpha2": gp.alpha2_, "beta": gp.beta_,
           "time_inducing_s": info["time_prepare_s"], "time_optimize_s": info["time_optimize_s"],
           "time_posterior_s": info["time_posterior_s"], "optimizer_success": info["success"],
           "optimizer_message": info["message"], "n_iter": info["n_iter"], "n_eval": info["n_eval"],
           "bound_subset_initial": info["initial_value"], "bound_subset_final": info["final_value"],
           "bound_all_per_value": bound / Y.size, "at_bounds": info["at_bounds"],
           "bound_grad_all_s": grad_s, "grad_norm": float(np.linalg.norm(grad)),
           "test_rmse": rmse, "test_rmse_constant_velocity": rmse_cv, "n_test": len(Xte)}
    print(f"  fit: {row}", file=sys.stderr, flush=True)
    return gp, row


def gpytorch_loss(X: np.ndarray, Y: np.ndarray, gp: SparseTrajectoryGP) -> Callable[[], float]:
    """A closure: GPyTorch's SGPR loss (-mll * N, summed over the k columns) + backward, at gp's
    hyperparameters and inducing windows; returns the bound (the negated loss)."""
    import gpytorch
    import torch

    F = T_HISTORY * DIM
    Xt = torch.as_tensor(X.reshape(len(X), F))
    Yt = torch.as_tensor(np.ascontiguousarray(Y.T))
    floor = gpytorch.constraints.GreaterThan(min(1e-12, 1e-3 / gp.beta_))  # below 1/beta: the default 1e-4 clips
    lik = gpytorch.likelihoods.GaussianLikelihood(noise_constraint=floor).double()
    lik.noise = 1.0 / gp.beta_

    class SGPR(gpytorch.models.ExactGP):
        def __init__(self) -> None:
            super().__init__(Xt, Yt, lik)
            base = gpytorch.kernels.ScaleKernel(gpytorch.kernels.RBFKernel(ard_num_dims=F)).double()
            base.outputscale = gp.alpha1_
            base.base_kernel.lengthscale = torch.as_tensor(1.0 / np.sqrt(gp.alpha2_ * gp.theta_.ravel()))[None]
            Z = torch.as_tensor(gp.inducing_.reshape(-1, F).copy())
            self.covar_module = gpytorch.kernels.InducingPointKernel(base, Z, lik)

        def forward(self, x):  # noqa: ANN001, ANN202 - gpytorch's signature
            return gpytorch.distributions.MultivariateNormal(torch.zeros(len(x), dtype=x.dtype), self.covar_module(x))

    model = SGPR().double()
    model.train()
    mll = gpytorch.mlls.ExactMarginalLogLikelihood(lik, model)

    def run() -> float:
        model.zero_grad()
        out = model(Xt)  # the kernel once; each column's log_prob takes the Woodbury path of the low-rank covariance
        loss = -sum(mll(out, Yt[c]) for c in range(len(Yt))) * len(X)
        loss.backward()
        return -float(loss.detach())

    return run


def bench_vs_gpytorch(X: np.ndarray, Y: np.ndarray, gp_fit: SparseTrajectoryGP, repeats: int) -> dict[str, Any]:
    import torch

    torch.set_num_threads(1)
    gp = SparseTrajectoryGP(n_inducing=M_INDUCING, alpha1=gp_fit.alpha1_, alpha2=gp_fit.alpha2_,
                            theta=gp_fit.theta_, beta=gp_fit.beta_).fit(X, Y, optimize=False, inducing=gp_fit.inducing_)
    ours = gp.log_marginal_likelihood()
    run = gpytorch_loss(X, Y, gp)
    theirs = run()
    ours_s, ours_min, ours_cpu = timed(lambda: gp.log_marginal_likelihood(eval_gradient=True), repeats)
    gpt_s, gpt_min, gpt_cpu = timed(run, repeats)
    row = {"N": len(X), "M": M_INDUCING, "k": Y.shape[1], "ours_s": ours_s, "ours_min_s": ours_min,
           "ours_cpu_s": ours_cpu, "gpytorch_s": gpt_s, "gpytorch_min_s": gpt_min, "gpytorch_cpu_s": gpt_cpu,
           "speedup": gpt_s / ours_s, "speedup_cpu": gpt_cpu / ours_cpu, "bound_ours": ours,
           "bound_gpytorch": theirs, "bound_rel_diff": abs(ours - theirs) / abs(theirs)}
    print(f"  vs gpytorch: {row}", file=sys.stderr, flush=True)
    return row


def bench_rollout(gp: SparseTrajectoryGP, past: np.ndarray, repeats: int) -> dict[str, Any]:
    def rollout() -> None:  # eq. (4) on relative windows: append last state + predicted increment, keep the variance
        window = past.copy()
        for _ in range(HORIZON):
            mean, _var = gp.predict((window - window[-1])[None], return_var=True)
            window = np.concatenate([window[1:], window[-1:] + mean], axis=0)

    rollout()
    med, low, cpu = timed(rollout, repeats)
    wins = np.stack([past - past[-1]] * HORIZON)
    gmed, glow, gcpu = timed(lambda: gp.predict_with_gradients(wins), repeats)
    row = {"M": len(gp.inducing_), "steps": HORIZON, "rollout_ms": 1e3 * med, "rollout_min_ms": 1e3 * low,
           "rollout_cpu_ms": 1e3 * cpu, "gradients_30_windows_ms": 1e3 * gmed,
           "gradients_30_windows_min_ms": 1e3 * glow, "gradients_30_windows_cpu_ms": 1e3 * gcpu}
    print(f"  rollout: {row}", file=sys.stderr, flush=True)
    return row


def markdown(fit: dict, vs: dict, roll: dict) -> str:
    ok = lambda v, t: "yes" if v <= t else "NO"  # noqa: E731
    return "\n".join([
        f"SparseTrajectoryGP, T={T_HISTORY}, d={DIM}, M={M_INDUCING}: wall time on a shared, loaded machine "
        "[CPU time of the process, one thread, in brackets: the wall time on an idle core]", "",
        "| figure | measured | target | met |", "|---|---:|---:|---:|",
        f"| fit on N={fit['N']} windows (hyperparameters on {fit['n_subset']}, posterior on all) | "
        f"{fit['fit_s']:.1f} s [{fit['fit_cpu_s']:.1f} s] | "
        f"<= {TARGETS['fit_s']:.0f} s (stretch {TARGETS['fit_stretch_s']:.0f} s) | "
        f"{ok(fit['fit_s'], TARGETS['fit_s'])} (stretch {ok(fit['fit_s'], TARGETS['fit_stretch_s'])}) |",
        f"|   of which k-means++ / optimisation ({fit['n_iter']} it, {fit['n_eval']} evals) / posterior | "
        f"{fit['time_inducing_s']:.1f} / {fit['time_optimize_s']:.1f} / {fit['time_posterior_s']:.1f} s | | |",
        f"| one bound + gradient on all N={fit['N']} | "
        f"{fit['bound_grad_all_s']:.2f} s [{fit['bound_grad_all_cpu_s']:.2f} s] | (about 2 s) | |",
        f"| bound + gradient vs GPyTorch SGPR loss + backward, N={vs['N']}, k={vs['k']} | "
        f"{vs['ours_s']:.2f} s vs {vs['gpytorch_s']:.2f} s = {vs['speedup']:.1f}x faster "
        f"[{vs['ours_cpu_s']:.2f} vs {vs['gpytorch_cpu_s']:.2f} s = {vs['speedup_cpu']:.1f}x] | faster | "
        f"{'yes' if vs['speedup'] > 1 else 'NO'} |",
        f"|   bound agreement with GPyTorch (relative) | {vs['bound_rel_diff']:.1e} | <= 1e-6 | "
        f"{ok(vs['bound_rel_diff'], 1e-6)} |",
        f"| D={roll['steps']} rollout with variance, M={roll['M']} | {roll['rollout_ms']:.2f} ms "
        f"(best {roll['rollout_min_ms']:.2f}) [{roll['rollout_cpu_ms']:.2f} ms] | <= {TARGETS['rollout_ms']:.0f} ms | "
        f"wall {ok(roll['rollout_ms'], TARGETS['rollout_ms'])}, "
        f"CPU {ok(roll['rollout_cpu_ms'], TARGETS['rollout_ms'])} |",
        f"| predict_with_gradients on {roll['steps']} windows | "
        f"{roll['gradients_30_windows_ms']:.2f} ms [{roll['gradients_30_windows_cpu_ms']:.2f} ms] | | |",
        f"| fitted a1, a2, beta | {fit['alpha1']:.3g}, {fit['alpha2']:.3g}, {fit['beta']:.3g} | | |",
        f"| held-out RMSE (next state, {fit['n_test']} windows): sparse GP / constant velocity | "
        f"{fit['test_rmse']:.2e} / {fit['test_rmse_constant_velocity']:.2e} | | |",
    ])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small sizes (a smoke test)")
    ap.add_argument("--out", default="benchmarks/results/sparse_gp_speed.json", help="JSON results path")
    ap.add_argument("--n-traj", type=int, default=130, help="trajectories of 400 frames (130: 50,700 windows)")
    ap.add_argument("--n-subset", type=int, default=3000, help="windows the hyperparameters are fitted on")
    ap.add_argument("--max-iter", type=int, default=60, help="L-BFGS-B iterations")
    ap.add_argument("--gpytorch-n", type=int, default=5000, help="windows of the GPyTorch comparison")
    ap.add_argument("--repeats", type=int, default=3, help="timing repeats (rollout: x10)")
    args = ap.parse_args(argv)
    if args.quick:
        args.n_traj, args.n_subset, args.max_iter, args.gpytorch_n, args.repeats = 8, 1000, 10, 1500, 2
    X, Y = windows(trajectories(args.n_traj, 400, seed=0))
    test = trajectories(10, 400, seed=1)
    Xte, Yte = windows(test)
    t0 = time.perf_counter()
    with threadpool_limits(1):  # one BLAS thread: the machine is shared (GPyTorch gets one thread too)
        gp, fit = bench_fit(X, Y, Xte, Yte, args.n_subset, args.max_iter)
        vs = bench_vs_gpytorch(X[:args.gpytorch_n], Y[:args.gpytorch_n], gp, args.repeats)
        roll = bench_rollout(gp, test[0][:T_HISTORY], 10 * args.repeats)
    table = markdown(fit, vs, roll)
    print(table)
    import gpytorch
    import torch

    result = {
        "benchmark": "sparse_gp_speed", "quick": args.quick, "targets": TARGETS, "fit": fit, "vs_gpytorch": vs,
        "rollout": roll, "table": table, "total_s": time.perf_counter() - t0,
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load_average": os.getloadavg(),
                    "python": platform.python_version(), "numpy": np.__version__, "torch": torch.__version__,
                    "gpytorch": gpytorch.__version__, "blas_threads": 1},
        "command": " ".join(["python", "benchmarks/sparse_gp_speed.py", *(argv if argv is not None else sys.argv[1:])]),
    }
    atomic_write_text(args.out, json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
