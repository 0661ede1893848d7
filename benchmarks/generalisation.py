"""Do the GP dynamics generalise to motions they were not trained on? Leave one class out over HDM05.

Classes: grabHighR (../shared/data/hdm05_reach, segmented into reaches) and the eight whole-motion classes of
../shared/data/hdm05_more (windows over each clip). For each left-out class: train on the training actors
(bd, bk, dg) of every other class, test on the test actors (mm, tr) of the left-out class. In distribution:
grabHighR alone and all classes together, each with the standard split. Representations wrist and arm, T = 10,
D = 30 (0.25 s at 120 Hz), the exact GP with relative windows and each prior mean (zero = the paper,
constant_velocity, linear); or, with ``--preset``, the GP that preset gives each fold's training data
(:mod:`humanpred.dynamics.presets`: what ``humanpred fit`` builds), in place of the sweep over prior means.

Methods: vel_pred, lin_pred (goal = the true wrist at the last step, as in the paper), gp_multistep (mean
rollout) and gp_trajopt (eq. 5, on a subset of the test windows; lin_pred is scored on the same subset for
its ratio). Scores are the wrist's mean Euclidean error over the D steps and the test windows.

Calibration (gp_multistep): for a subset of windows, ``--samples`` rollouts sampled with eq. (4), each next
state drawn from N(mean, (v + 1/beta) out_scale^2) (latent variance plus observation noise); per coordinate and
step the 5 % and 95 % sample quantiles form a 90 % interval, and coverage is the share of true coordinates
inside; NLL is the mean negative log density of each true coordinate under a Gaussian fitted to its samples.

Subsampling to keep the run short on the shared 2-core machine: ``--n-test`` test windows per class (random
start indices, seeded), ``--n-train`` GP training windows drawn from all training trajectories (the linear
prior mean is fitted on every training window), ``--n-trajopt`` windows for gp_trajopt and ``--n-calib``
for calibration. The built datasets are cached under $HUMANPRED_CACHE (default ~/.cache/humanpred).

Each fold (train/test pair) is one task of :class:`humanpred.evaluation.parallel.Executor`: in this process,
``--jobs`` processes or on a Dask ``--scheduler`` (``local`` or an address), the classes scattered once; a fold
depends only on its classes and the seed, so the results are the same wherever it ran.

    python benchmarks/generalisation.py [--quick] [--preset default|paper] [--jobs N] [--scheduler ADDRESS|local]
        [--out benchmarks/results/generalisation.json]

``--preset-mean``, ``--preset-objective`` and ``--preset-folds`` replace one setting of the preset (the prior
mean, the calibration objective, the number of calibration folds) and keep the rest.

With ``--preset``, each fold's calibrated model is also scored under other residual weights s (the same fit,
only the rollout's s changes: every s of the grid, the s the ``"mean"`` and ``"guarded"`` objectives pick,
and a per-window blend with the prior by the GP's own variance), see :func:`idea_scores`.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from humanpred import predictors
from humanpred._io import atomic_write_text
from humanpred.cli.options import add_scheduler_options
from humanpred.data.dataset import Dataset
from humanpred.data.windows import make_windows
from humanpred.dynamics.calibration import OBJECTIVES
from humanpred.dynamics.gp import GPDynamics
from humanpred.dynamics.means import PRIOR_MEANS
from humanpred.dynamics.presets import HISTORY, HORIZON, N_INDUCING, PRESETS, resolve_preset, training_windows
from humanpred.evaluation.parallel import Executor
from humanpred.representation import goal_of, joint_positions

DATA = Path(os.environ.get("HUMANPRED_DATA", Path(__file__).resolve().parents[1] / ".." / "shared" / "data"))
TRAIN_ACTORS, TEST_ACTORS = ("bd", "bk", "dg"), ("mm", "tr")
MEANS = ("zero", "constant_velocity", "linear")
T_HISTORY = HISTORY
Part = tuple[str, tuple[str, ...]]  # (class, actors): the trajectories of these actors in this class


# ---- data ------------------------------------------------------------------------------------------
def _cache_file(rep: str) -> Path:
    root = Path(os.environ.get("HUMANPRED_CACHE", Path.home() / ".cache" / "humanpred"))
    h = hashlib.sha256(rep.encode())
    for folder in (DATA / "hdm05_more", DATA / "hdm05_reach"):
        for f in sorted(folder.rglob("*.amc")):
            h.update(f"{f}:{f.stat().st_size}:{f.stat().st_mtime_ns}".encode())
    return root / f"generalisation_{rep}_{h.hexdigest()[:16]}.json"


def load_classes(rep: str) -> dict[str, Dataset]:
    """{class: Dataset} for grabHighR (reaches) and the hdm05_more classes (whole clips)."""
    from humanpred.data.mocap import build_dataset, load_clips, load_dataset

    cache = _cache_file(rep)
    if cache.is_file():
        index = json.loads(cache.read_text())
        return {c: Dataset.load(p) for c, p in index.items()}
    out = {"grabHighR": load_dataset(DATA / "hdm05_reach", rep)}
    # hdm05_more: the whole folder in one load, the clips grouped by the class in their file names
    # (HDM_<actor>_<class>_<nnn>_<fps>)
    by_class: dict[str, list] = {}
    for clip in load_clips(DATA / "hdm05_more"):
        by_class.setdefault(clip.name.split("_")[2], []).append(clip)
    for c, clips in sorted(by_class.items()):
        out[c] = build_dataset(clips, rep, reaches=False)
    cache.parent.mkdir(parents=True, exist_ok=True)
    paths = {c: str(ds.save(cache.with_name(f"{cache.stem}_{c}.npz"))) for c, ds in out.items()}
    atomic_write_text(cache, json.dumps(paths))
    return out


def by_actor(ds: Dataset, actors: tuple[str, ...]) -> list[np.ndarray]:
    return [t for t, a in zip(ds.trajectories, ds.actors, strict=True) if a in actors]


# ---- scoring ---------------------------------------------------------------------------------------
def wrist_error(rep: str, pred: np.ndarray, truth: np.ndarray) -> float:
    """Mean wrist distance (m) over windows and steps of (B, D, d) predictions."""
    p, t = joint_positions(rep, pred)["wrist"], joint_positions(rep, truth)["wrist"]
    return float(np.linalg.norm(p - t, axis=-1).mean())


def calibration(dyn: GPDynamics, pasts: np.ndarray, truth: np.ndarray, n_samples: int, seed: int) -> dict:
    """Coverage of the 90 % sample intervals and the Gaussian NLL of the truth, over coordinates and steps."""
    inside, nll = [], []
    for b, past in enumerate(pasts):
        s = dyn.sample(past, truth.shape[1], n=n_samples, seed=seed + b, noise=True)  # (n, D, d)
        lo, hi = np.quantile(s, [0.05, 0.95], axis=0)
        inside.append((truth[b] >= lo) & (truth[b] <= hi))
        mu, var = s.mean(0), np.maximum(s.var(0, ddof=1), 1e-12)
        nll.append(0.5 * (np.log(2 * np.pi * var) + (truth[b] - mu) ** 2 / var))
    inside, nll = np.array(inside), np.array(nll)
    return {"coverage_90": float(inside.mean()), "coverage_90_per_step": inside.mean(axis=(0, 2)).tolist(),
            "nll": float(nll.mean()), "n_windows": int(len(pasts)), "n_samples": int(n_samples)}


def fold_dynamics(rep: str, train: list[np.ndarray], args: argparse.Namespace, mean: str
                  ) -> tuple[GPDynamics, dict[str, Any] | None]:
    """The fold's unfitted GP and the preset settings it came from: with ``--preset`` the preset's for the
    fold's training windows (``mean`` is then the preset's name), else the swept settings (settings None)."""
    if args.preset:
        settings = resolve_preset(args.preset, rep, training_windows(train, T_HISTORY), T_HISTORY,
                                  mean=args.preset_mean, calibration_objective=args.preset_objective,
                                  calibration_folds=args.preset_folds)
        return settings.build(args.seed), settings.to_dict()
    dyn = GPDynamics(history=T_HISTORY, window_encoding="relative", mean=mean, max_windows=args.n_train,
                     seed=args.seed, gp_options={"max_iter": args.max_iter}, gp=args.gp, n_inducing=args.n_inducing,
                     calibrate=args.calibrate, calibration_folds=args.calibration_folds,
                     calibration_objective=args.calibration_objective)
    return dyn, None


def run_fold(rep: str, train: list[np.ndarray], test: list[np.ndarray], args: argparse.Namespace,
             means: tuple[str, ...], groups: list[str] | None = None) -> dict[str, Any]:
    """Every method on one train/test pair (groups: the training trajectories' classes, for --calibrate)."""
    rng_seed = args.seed
    win = make_windows(test, T_HISTORY, HORIZON, n_windows=args.n_test, seed=rng_seed)
    pasts, truth = win.past, win.future
    goals = goal_of(rep, truth[:, -1, :])
    sub = np.random.default_rng(rng_seed).permutation(len(pasts))
    opt_idx, cal_idx = np.sort(sub[: args.n_trajopt]), np.sort(sub[: args.n_calib])
    out: dict[str, Any] = {"n_test_windows": len(pasts), "n_train_trajectories": len(train)}
    vel = predictors.get("vel_pred", representation=rep, history=T_HISTORY).fit(train)
    lin = predictors.get("lin_pred", representation=rep, history=T_HISTORY).fit(train)
    pv = vel.predict_batch(pasts, HORIZON)
    pl = lin.predict_batch(pasts, HORIZON, goals)
    out["vel_pred"] = wrist_error(rep, pv, truth)
    out["lin_pred"] = wrist_error(rep, pl, truth)
    out["lin_pred_trajopt_subset"] = wrist_error(rep, pl[opt_idx], truth[opt_idx])
    for mean in means:
        t0 = time.perf_counter()
        dyn, settings = fold_dynamics(rep, train, args, mean)
        dyn.fit(train, groups=groups)
        fit_s = time.perf_counter() - t0
        pm, _ = dyn.rollout_batch(pasts, HORIZON, return_var=False)
        opt = predictors.from_dynamics("gp_trajopt", dyn, representation=rep)
        t1 = time.perf_counter()
        po = np.stack([opt.predict(pasts[i], HORIZON, goals[i]) for i in opt_idx])
        trajopt_s = (time.perf_counter() - t1) / max(len(opt_idx), 1)
        gp = dyn.gp_
        entry = {
            "gp_multistep": wrist_error(rep, pm, truth),
            "gp_trajopt": wrist_error(rep, po, truth[opt_idx]),
            "fit_s": fit_s, "trajopt_s_per_window": trajopt_s, "gp_windows": dyn.n_windows_,
            "alpha1": gp.alpha1_, "alpha2": gp.alpha2_, "beta": gp.beta_, "at_bounds": gp.fit_info_["at_bounds"],
            "calibration": calibration(dyn, pasts[cal_idx], truth[cal_idx], args.samples, rng_seed),
        }
        if settings is not None:
            entry["gp_settings"] = settings
        if dyn.prior_ is not None:  # the prior mean alone, rolled out with eq. (4) (no GP)
            w, steps = pasts.copy(), []
            for _ in range(HORIZON):
                steps.append(dyn.prior_(w))
                w = np.concatenate([w[:, 1:], steps[-1][:, None]], axis=1)
            entry["prior_only"] = wrist_error(rep, np.stack(steps, axis=1), truth)
            entry["prior_only/vel_pred"] = entry["prior_only"] / out["vel_pred"]
            entry["ridge_lambda_relative"] = dyn.prior_.info.get("ridge_lambda_relative")
        if dyn.calibrate:  # chosen on the training classes only (humanpred.dynamics.calibration)
            entry["calibrated"] = {k: dyn.calibration_.info.get(k) for k in (
                "residual_weight", "variance_scale", "ridge_lambda_relative", "n_folds", "residual_ratio",
                "residual_ratio_worst", "ridge_ratio", "ridge_ratio_worst", "variance_passes", "objective")}
        if dyn.calibrate and dyn.prior_ is not None:
            entry["ideas"] = idea_scores(rep, dyn, pasts, truth, out["vel_pred"])
        entry["gp_multistep/vel_pred"] = entry["gp_multistep"] / out["vel_pred"]
        entry["gp_trajopt/lin_pred"] = entry["gp_trajopt"] / out["lin_pred_trajopt_subset"]
        out[mean] = entry
    return out


def idea_scores(rep: str, dyn: GPDynamics, pasts: np.ndarray, truth: np.ndarray, vel: float) -> dict[str, Any]:
    """gp_multistep / vel_pred of the fitted model under other choices of the residual weight s, scored on the
    fold's test windows (the fit is the same; only the rollout's s changes):

    - ``residual_sweep``: every s of the calibration grid (s = 0 is the linear prior alone);
    - ``objective_mean`` / ``objective_guarded`` / ``objective_balanced``: the s the calibration's ``"mean"`` /
      ``"guarded"`` / ``"balanced"`` objective picks from the same held-out training folds (the ridge penalty of
      a linear prior stays the fit's);
    - ``variance_blend``: per window, the s = 1 rollout and the prior's blended by the GP's own confidence at the
      observed window, (1 - rho) GP + rho prior with rho = v / alpha1 (latent variance over the prior variance:
      0 at the data, 1 far from it), a fallback to the prior where the GP is out of its data;
    - ``variance_blend_cv``: the same blend toward the constant-velocity extrapolation (vel_pred) instead of
      the prior.
    """
    from dataclasses import replace

    from humanpred.dynamics.calibration import RESIDUAL_GRID, velocity_rollout

    cal, D = dyn.calibration_, truth.shape[1]
    rollouts = {}
    for s in RESIDUAL_GRID:
        dyn.calibration_ = replace(cal, residual_weight=float(s))
        rollouts[round(float(s), 2)] = dyn.rollout_batch(pasts, D, return_var=False)[0]
    dyn.calibration_ = cal
    sweep = {str(s): wrist_error(rep, p, truth) / vel for s, p in rollouts.items()}
    info = cal.info
    out: dict[str, Any] = {"residual_sweep": sweep}
    mean, worst = np.array(info["residual_ratio"]), np.array(info["residual_ratio_worst"])  # over inner folds
    guarded = np.where(worst <= 1.0, mean, np.inf) if np.any(worst <= 1.0) else worst
    for objective, k in (("mean", int(np.argmin(mean))), ("guarded", int(np.argmin(guarded))),
                         ("balanced", int(np.argmin(0.5 * (mean + worst))))):
        s = round(float(RESIDUAL_GRID[k]), 2)
        out[f"objective_{objective}"] = {"residual_weight": s, "gp_multistep/vel_pred": sweep[str(s)]}
    gp = dyn.gp_
    _, v = gp.predict(dyn._encode(dyn._check(pasts)), return_var=True)
    rho = np.clip(v / gp.alpha1_, 0.0, 1.0)[:, None, None]
    blend = (1.0 - rho) * rollouts[1.0] + rho * rollouts[0.0]
    out["variance_blend"] = {"gp_multistep/vel_pred": wrist_error(rep, blend, truth) / vel,
                             "rho_median": float(np.median(rho)), "rho_p90": float(np.quantile(rho, 0.9))}
    cv = velocity_rollout(dyn._check(pasts), D)
    out["variance_blend_cv"] = {"gp_multistep/vel_pred": wrist_error(rep, (1.0 - rho) * rollouts[1.0] + rho * cv,
                                                                     truth) / vel}
    return out


# ---- the folds: one task each ------------------------------------------------------------------------
def folds_of(names: list[str], left_out: list[str], in_distribution: bool, all_classes: bool
             ) -> list[tuple[str, list[Part], list[Part]]]:
    """(fold name, training parts, test parts): grabHighR in distribution (and all classes with ``all_classes``),
    then each left-out class: trained on the training actors of the others, tested on its test actors."""
    folds: list[tuple[str, list[Part], list[Part]]] = []
    if in_distribution:
        folds.append(("grabHighR (in distribution)", [("grabHighR", TRAIN_ACTORS)], [("grabHighR", TEST_ACTORS)]))
        if all_classes:
            folds.append(("all classes (in distribution)", [(c, TRAIN_ACTORS) for c in names],
                          [(c, TEST_ACTORS) for c in names]))
    for c in left_out:
        folds.append((f"left out {c}", [(k, TRAIN_ACTORS) for k in names if k != c], [(c, TEST_ACTORS)]))
    return folds


def _trajectories(classes: dict[str, Dataset], parts: list[Part]) -> list[np.ndarray]:
    return [t for c, actors in parts for t in by_actor(classes[c], actors)]


def _classes_of(classes: dict[str, Dataset], parts: list[Part]) -> list[str]:
    """The class of each trajectory of :func:`_trajectories` (the groups of --calibrate)."""
    return [c for c, actors in parts for _ in by_actor(classes[c], actors)]


def _fold_task(shared: tuple[dict[str, dict[str, Dataset]], argparse.Namespace, tuple[str, ...]], rep: str,
               train: list[Part], test: list[Part]) -> dict[str, Any]:
    classes_by_rep, args, means = shared
    classes = classes_by_rep[rep]
    return run_fold(rep, _trajectories(classes, train), _trajectories(classes, test), args, means,
                    _classes_of(classes, train))


def run_folds(classes_by_rep: dict[str, dict[str, Dataset]], folds: list[tuple[str, str, list[Part], list[Part]]],
              args: argparse.Namespace, means: tuple[str, ...], executor: Executor
              ) -> Iterator[tuple[str, str, dict[str, Any]]]:
    """(rep, fold name, :func:`run_fold`'s result) for each (rep, name, train parts, test parts), in order, each
    fold one task of ``executor`` (the classes sent to its workers once)."""
    items = [(rep, train, test) for rep, _, train, test in folds]
    for (rep, name, _, _), out in zip(folds, executor.imap(_fold_task, (classes_by_rep, args, means), items),
                                      strict=True):
        yield rep, name, out


def _fold_lines(out: dict[str, Any], means: tuple[str, ...]) -> str:
    return "\n".join(
        f"    {mean:17s} multistep/vel {e['gp_multistep/vel_pred']:.3f}  trajopt/lin {e['gp_trajopt/lin_pred']:.3f}  "
        f"cover {e['calibration']['coverage_90']:.3f}  NLL {e['calibration']['nll']:.2f}  a1 {e['alpha1']:.3g}  "
        f"fit {e['fit_s']:.0f} s" + _calibrated_line(e) for mean in means for e in [out[mean]])


def _calibrated_line(e: dict[str, Any]) -> str:
    c = e.get("calibrated")
    return "" if c is None else f"  s {c['residual_weight']:.2f}  c {c['variance_scale']:.2f}"


# ---- report ----------------------------------------------------------------------------------------
def markdown(results: dict[str, Any], means: tuple[str, ...]) -> str:
    lines = []
    for rep, block in results.items():
        lines += [f"### {rep}: gp_multistep / vel_pred, gp_trajopt / lin_pred, 90 % coverage (per prior mean)", "",
                  "| test | vel_pred (m) | lin_pred (m) | " + " | ".join(
                      f"{m}: multi/vel, opt/lin, cover" for m in means) + " |",
                  "|---|---:|---:|" + "---:|" * len(means)]
        for name, r in block.items():
            cells = [f"{r[m]['gp_multistep/vel_pred']:.2f}, {r[m]['gp_trajopt/lin_pred']:.2f}, "
                     f"{100 * r[m]['calibration']['coverage_90']:.0f} %" for m in means]
            lines.append(f"| {name} | {r['vel_pred']:.4f} | {r['lin_pred']:.4f} | " + " | ".join(cells) + " |")
        left = [r for n, r in block.items() if n.startswith("left out")]
        if left:
            cells = [f"{np.mean([r[m]['gp_multistep/vel_pred'] for r in left]):.2f}, "
                     f"{np.mean([r[m]['gp_trajopt/lin_pred'] for r in left]):.2f}, "
                     f"{100 * np.mean([r[m]['calibration']['coverage_90'] for r in left]):.0f} %" for m in means]
            lines.append("| **left-out mean** | | | " + " | ".join(cells) + " |")
        lines.append("")
        lines += _ideas_markdown(rep, block, means)
    return "\n".join(lines)


def _ideas_markdown(rep: str, block: dict[str, Any], means: tuple[str, ...]) -> list[str]:
    """gp_multistep / vel_pred per test under the other residual-weight choices of :func:`idea_scores`."""
    rows = [(name, r[m]) for name, r in block.items() for m in means if "ideas" in r[m]]
    if not rows:
        return []
    cols = ("preset", "s = 0", "s = 1", "mean objective", "guarded objective", "balanced objective",
            "variance blend", "variance blend to CV")
    lines = [f"### {rep}: gp_multistep / vel_pred under other residual weights (same fits)", "",
             "| test | " + " | ".join(cols) + " |", "|---|" + "---:|" * len(cols)]
    table = []
    for name, e in rows:
        i = e["ideas"]
        vals = [e["gp_multistep/vel_pred"], i["residual_sweep"]["0.0"], i["residual_sweep"]["1.0"],
                i["objective_mean"]["gp_multistep/vel_pred"], i["objective_guarded"]["gp_multistep/vel_pred"],
                i.get("objective_balanced", {}).get("gp_multistep/vel_pred", float("nan")),
                i["variance_blend"]["gp_multistep/vel_pred"],
                i.get("variance_blend_cv", {}).get("gp_multistep/vel_pred", float("nan"))]
        table.append((name, vals))
        lines.append(f"| {name} | " + " | ".join(f"{v:.2f}" for v in vals) + " |")
    left = [v for n, v in table if n.startswith("left out")]
    if left:
        arr = np.array(left)
        lines.append("| **left-out mean** | " + " | ".join(f"{v:.2f}" for v in arr.mean(0)) + " |")
        lines.append("| **left-out worst** | " + " | ".join(f"{v:.2f}" for v in arr.max(0)) + " |")
    return [*lines, ""]


def parser() -> argparse.ArgumentParser:
    """The benchmark's options (``main`` parses them; a test builds its namespace from them)."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="two classes, wrist, small sizes (a smoke test)")
    ap.add_argument("--out", default="benchmarks/results/generalisation.json")
    ap.add_argument("--reps", default="wrist,arm")
    ap.add_argument("--means", default=",".join(MEANS))
    ap.add_argument("--classes", default=None, help="left-out classes (default all)")
    ap.add_argument("--n-test", type=int, default=100, help="test windows per class")
    ap.add_argument("--n-train", type=int, default=400, help="exact-GP training windows")
    ap.add_argument("--gp", default="exact", choices=["exact", "sparse"],
                    help="exact (on --n-train windows) or sparse (all training windows, --n-inducing of them)")
    ap.add_argument("--n-inducing", type=int, default=N_INDUCING, help="inducing windows of --gp sparse")
    ap.add_argument("--n-trajopt", type=int, default=8, help="test windows scored with gp_trajopt")
    ap.add_argument("--n-calib", type=int, default=30, help="test windows for calibration")
    ap.add_argument("--samples", type=int, default=50, help="sampled rollouts per calibration window")
    ap.add_argument("--max-iter", type=int, default=60, help="CG iterations of the GP fit")
    ap.add_argument("--no-in-distribution", action="store_true")
    ap.add_argument("--no-all-classes", action="store_true",
                    help="in distribution, grabHighR only (not also all classes together: a fit on most of the data)")
    ap.add_argument("--calibrate", action="store_true",
                    help="GPDynamics(calibrate=True): residual weight, variance scale and ridge penalty by "
                         "leave-training-classes-out cross-validation (the training classes are the groups)")
    ap.add_argument("--calibration-folds", type=int, default=5, help="folds of --calibrate (classes held out together)")
    ap.add_argument("--calibration-objective", default="mean", choices=OBJECTIVES,
                    help="--calibrate's objective over the held-out folds: mean or worst ratio to vel_pred")
    ap.add_argument("--preset", default=None, choices=PRESETS,
                    help="fit each fold's GP by this preset (what `humanpred fit` builds), not the settings above")
    ap.add_argument("--preset-mean", default=None, choices=PRIOR_MEANS,
                    help="with --preset: this prior mean in place of the preset's (the rest of the preset kept)")
    ap.add_argument("--preset-objective", default=None, choices=OBJECTIVES,
                    help="with --preset: this calibration objective in place of the preset's")
    ap.add_argument("--preset-folds", type=int, default=None,
                    help="with --preset: at most this many calibration folds (whole classes each) in place of the "
                         "preset's")
    ap.add_argument("--seed", type=int, default=0)
    add_scheduler_options(ap, work="the folds")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    reps = ("wrist",) if args.quick else tuple(args.reps.split(","))
    means = (args.preset,) if args.preset else tuple(args.means.split(","))
    if args.quick:
        args.n_test, args.n_train, args.n_trajopt, args.n_calib, args.max_iter = 40, 150, 3, 10, 20
    t0 = time.perf_counter()
    command = "python benchmarks/generalisation.py " + " ".join(sys.argv[1:] if argv is None else argv)
    results: dict[str, Any] = {}
    config = {k: v for k, v in vars(args).items()}
    config.update(T=T_HISTORY, D=HORIZON, window_encoding="relative", cpu_count=os.cpu_count(), means=",".join(means))

    def save(done: bool) -> Path:  # after every fold, so that a stopped run keeps what it measured
        table = markdown(results, means)
        config.update(total_s=time.perf_counter() - t0, load_average=os.getloadavg(), complete=done)
        return atomic_write_text(args.out, json.dumps({"command": command, "config": config, "results": results,
                                                       "markdown": table}, indent=1) + "\n")

    classes_by_rep: dict[str, dict[str, Dataset]] = {}
    folds: list[tuple[str, str, list[Part], list[Part]]] = []
    for rep in reps:
        classes = classes_by_rep[rep] = load_classes(rep)
        print(f"{rep}: {', '.join(f'{c} ({len(d)})' for c, d in classes.items())}", file=sys.stderr, flush=True)
        left_out = args.classes.split(",") if args.classes else list(classes)
        if args.quick:
            left_out = left_out[:2]
        results[rep] = {}
        folds += [(rep, *f) for f in folds_of(list(classes), left_out, not args.no_in_distribution,
                                              not (args.quick or args.no_all_classes))]
    with Executor(args.jobs, args.scheduler) as ex:
        config["scheduler"] = ex.describe()
        for rep, name, out in run_folds(classes_by_rep, folds, args, means, ex):
            print(f"  {rep}: {name}\n{_fold_lines(out, means)}", flush=True)
            results[rep][name] = out
            save(False)
    path = save(True)
    print(markdown(results, means))
    print(f"wrote {path} ({config['total_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
