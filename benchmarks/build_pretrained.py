"""Build the pretrained models of models/pretrained: `humanpred fit`'s defaults on all nine shared HDM05 classes.

For each model (``hdm05-wrist``, ``hdm05-arm``, ``hdm05-joint_angles``) this runs exactly

    humanpred fit --data $HUMANPRED_DATA/hdm05_reach --clips $HUMANPRED_DATA/hdm05_more --representation REP
        --out models/pretrained/NAME.npz

and writes beside it the manifest NAME.json (the recipe: the command, the representation, the preset's
settings, the record of the GP's training windows, and the mean predictions of 10 seeded windows of the
training data, which tests/test_pretrained.py checks without refitting) and the model card NAME.md (the data,
its licence and citation, the settings, and the leave-one-class-out scores of the same recipe from
benchmarks/results/generalisation_fit_<rep>.json, where that run exists).

Each fit's wall and CPU time (the process's, all threads; on a shared machine the CPU time is the better
measure of a quiet machine's wall time), its calibration stages and the machine's load go to
benchmarks/results/build_pretrained.json.

    python benchmarks/build_pretrained.py [--only hdm05-wrist,...] [--cards-only]
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from humanpred._io import atomic_write_text
from humanpred.data.windows import make_windows

ROOT = Path(__file__).resolve().parents[1]
QUIET_LOAD = 1.5  # a 1-minute load average below this before a fit: nothing else was running on the 2 cores
OUT = ROOT / "models" / "pretrained"
RESULTS = ROOT / "benchmarks" / "results"
DATA = Path(os.environ.get("HUMANPRED_DATA", ROOT / ".." / "shared" / "data"))
RECIPES = {"hdm05-wrist": "wrist", "hdm05-arm": "arm", "hdm05-joint_angles": "joint_angles"}
#: check windows of the manifest: this many seeded (history + 1)-frame windows of the training data
N_CHECK, CHECK_SEED, CHECK_STEPS = 10, 0, 30
CITATION = ("M. Müller, T. Röder, M. Clausen, B. Eberhardt, B. Krüger, A. Weber: *Documentation Mocap Database "
            "HDM05*, Technical Report CG-2007-2, Universität Bonn, 2007.")


def fit_argv(rep: str, out: Path) -> list[str]:
    """The `humanpred fit` arguments of a recipe (with the data folder as given by $HUMANPRED_DATA)."""
    return ["fit", "--data", "$HUMANPRED_DATA/hdm05_reach", "--clips", "$HUMANPRED_DATA/hdm05_more",
            "--representation", rep, "--out", str(out.relative_to(ROOT))]


def recipe_data(rep: str) -> Any:
    """The training data of a recipe (what `humanpred fit` opens for it)."""
    from humanpred.data.sources import Source, open_dataset

    return open_dataset([Source(str(DATA / "hdm05_reach")), Source(str(DATA / "hdm05_more"), whole_clips=True)], rep)


def check_windows(data: Any, history: int) -> np.ndarray:
    """The manifest's check windows (N_CHECK, history, d): seeded windows of the training data."""
    return make_windows(data.trajectories, history, 1, n_windows=N_CHECK, seed=CHECK_SEED).past


def check_predictions(dyn: Any, pasts: np.ndarray) -> dict[str, list]:
    """Mean rollouts (N_CHECK, CHECK_STEPS, d) and their variance (N_CHECK, CHECK_STEPS) of the check windows."""
    mean, var = dyn.rollout_batch(pasts, CHECK_STEPS)
    return {"mean": mean.tolist(), "var": var.tolist()}


def _loco(rep: str) -> dict[str, Any] | None:
    path = RESULTS / f"generalisation_fit_{rep}.json"
    return json.loads(path.read_text()) if path.is_file() else None


def _loco_table(rep: str) -> str:
    res = _loco(rep)
    if rep not in ("wrist", "arm"):
        return ("benchmarks/generalisation.py scores the wrist and arm representations only; no leave-one-class-out "
                "run of this joint-angle recipe exists.")
    if res is None or rep not in res.get("results", {}):
        return ("No leave-one-class-out run of this recipe is recorded yet (benchmarks/generalisation.py "
                f"--preset default --reps {rep} writes benchmarks/results/generalisation_fit_{rep}.json).")
    block = res["results"][rep]
    partial = "" if res["config"].get("complete") else (
        f" The run was stopped after {len(block)} of the nine left-out classes; the rest are not measured.")
    lines = ["| test | vel_pred (m) | gp_multistep / vel_pred | gp_trajopt / lin_pred |", "|---|---:|---:|---:|"]
    left = []
    for name, r in block.items():
        e = r["default"]
        lines.append(f"| {name} | {r['vel_pred']:.4f} | {e['gp_multistep/vel_pred']:.2f} | "
                     f"{e['gp_trajopt/lin_pred']:.2f} |")
        if name.startswith("left out"):
            left.append(e)
    if left:
        lines.append(f"| **left-out mean** | | {np.mean([e['gp_multistep/vel_pred'] for e in left]):.2f} | "
                     f"{np.mean([e['gp_trajopt/lin_pred'] for e in left]):.2f} |")
    return (f"From `{res.get('command', 'benchmarks/generalisation.py')}` "
            f"(benchmarks/results/generalisation_fit_{rep}.json): each left-out class's test actors (mm, tr), "
            "scored by a model of this recipe fitted on the training actors (bd, bk, dg) of the other classes; "
            f"D = 30 steps (0.25 s), wrist error.{partial}\n\n" + "\n".join(lines))


def _calibration_line(name: str) -> str:
    """What the calibration chose (residual weight s, variance scale c), or that the model is not calibrated."""
    import warnings

    from humanpred.dynamics.gp import GPDynamics

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dyn = GPDynamics.load(OUT / f"{name}.npz")
    if not dyn.calibrate:
        return "Not calibrated (the preset calibrates the wrist and arm representations only)."
    c = dyn.calibration_
    return (f"Calibrated on {c.info['n_folds']} folds of held-out classes ({c.info['objective']} objective): GP "
            f"residual weight s = {c.residual_weight:.2f} in the goal-free rollout (goal-informed prediction uses "
            f"s = 1), variance scale {c.variance_scale:.3g}.")


def card(name: str, manifest: dict[str, Any]) -> str:
    """The model card (markdown) of a pretrained model."""
    s = manifest["gp_settings"]
    rep = manifest["representation"]
    settings = ", ".join(f"{k} {v}" for k, v in s.items() if k not in ("overrides", "preset", "representation"))
    return f"""# {name}: GP dynamics of the {rep} representation, fitted on HDM05

`humanpred fit`'s defaults (preset `{s['preset']}`) on all nine motion classes of HDM05 that humanpred's
shared data holds, all five actors. Load it by name wherever a model file goes:
`humanpred predict --model {name} ...`, `humanpred stream --model {name} ...`, `OnlinePredictor("{name}")`.

## Data
- HDM05 (Hochschule der Medien Stuttgart), the "cut" ASF/AMC clips at 120 Hz: grabHighR (29 right-hand
  reaches to a high shelf, segmented into reaches) and eight whole-motion classes (squats, kicks, hops,
  jogging, lying down, arm circles, elbow-to-knee, sneaking); actors bd, bk, dg, mm, tr.
- {manifest['n_trajectories']} trajectories, {manifest['training_windows']['n']} training windows of
  T = {s['history']} frames (SHA-256 of the windows, rounded to 1e-9: `{manifest['training_windows']['sha256']}`).
- Licence: CC BY-SA 3.0 (the data; this model is derived from it and shared under the same licence).
  "The data used in this project was obtained from HDM05." Cite: {CITATION}

## Settings
{settings}. Frame rate {manifest['fps']:g} Hz. Fitted in {manifest['fit_time_s']:.0f} s
({manifest['fit_machine']}; benchmarks/results/build_pretrained.json has the CPU times).
{_calibration_line(name)}

## Leave-one-class-out scores of this recipe
These describe the recipe, not this file: the shipped model saw every class, so no class is unseen by it.

{_loco_table(rep)}

## Rebuild
`{manifest['command']}` (runs `humanpred {' '.join(manifest['fit_argv'])}`; tests/test_pretrained.py checks
the file's settings, the hash of its training windows and its predictions on {N_CHECK} windows against this
recipe).
"""


def build(name: str, rep: str, cards_only: bool) -> dict[str, Any]:
    from humanpred.cli.app import main as cli_main
    from humanpred.dynamics.gp import GPDynamics

    out = OUT / f"{name}.npz"
    manifest_path = out.with_suffix(".json")
    command = "python benchmarks/build_pretrained.py" + (f" --only {name}" if len(sys.argv) > 1 else "")
    if cards_only:
        manifest = json.loads(manifest_path.read_text())
    else:
        argv = fit_argv(rep, out)
        for _ in range(120):  # the last fit's own load decays first (at most 2 minutes)
            if os.getloadavg()[0] < QUIET_LOAD:
                break
            time.sleep(1.0)
        load = os.getloadavg()[0]  # before the fit: the fit's own threads raise it to ~2 on 2 cores
        t0, c0 = time.perf_counter(), time.process_time()
        code = cli_main([os.path.expandvars(a).replace("$HUMANPRED_DATA", str(DATA)) for a in argv] + ["--quiet"])
        if code != 0:
            raise SystemExit(f"humanpred fit failed for {name} (exit {code})")
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        dyn = GPDynamics.load(out)
        data = recipe_data(rep)
        manifest = {
            "command": command, "fit_argv": argv, "name": name, "representation": rep,
            "preset": dyn.extra_["gp_settings"]["preset"], "gp_settings": dyn.extra_["gp_settings"],
            "data": dyn.extra_["data"].replace(str(DATA), "$HUMANPRED_DATA"), "n_trajectories": len(data),
            "n_windows": dyn.n_windows_, "training_windows": dyn.training_windows_, "fps": data.fps,
            "fit_time_s": float(dyn.extra_["fit_time_s"]), "build_wall_s": wall, "build_cpu_s": cpu,
            "gp_fit_info": {k: dyn.gp_.fit_info_[k] for k in ("n_iter", "time_prepare_s", "time_optimize_s",
                                                             "time_posterior_s", "time_s")},
            "calibration_time_s": dyn.calibration_.info.get("time_s"),
            "fit_machine": f"{os.cpu_count()} cores, load average {load:.1f} before the fit"
                           f"{' (quiet)' if load < QUIET_LOAD else ' (not quiet: other work was running)'}",
            "size_bytes": out.stat().st_size, "check_windows": {"n": N_CHECK, "seed": CHECK_SEED, "steps": CHECK_STEPS},
            "check_predictions": check_predictions(dyn, check_windows(data, dyn.history)),
        }
        atomic_write_text(manifest_path, json.dumps(manifest, indent=1) + "\n")
    atomic_write_text(out.with_suffix(".md"), card(name, manifest))
    return manifest


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", default=",".join(RECIPES), help="comma-separated model names")
    ap.add_argument("--cards-only", action="store_true", help="rewrite the model cards from the manifests")
    args = ap.parse_args(argv)
    OUT.mkdir(parents=True, exist_ok=True)
    rows = ["| model | representation | windows | fit wall (s) | command CPU (s) | size (MB) |",
            "|---|---|---:|---:|---:|---:|"]
    results_path = RESULTS / "build_pretrained.json"
    results = json.loads(results_path.read_text()) if results_path.is_file() else {"models": {}}
    for name in args.only.split(","):
        m = build(name, RECIPES[name], args.cards_only)
        results["models"][name] = {k: m.get(k) for k in (
            "representation", "n_windows", "fit_time_s", "build_wall_s", "build_cpu_s", "gp_fit_info",
            "calibration_time_s", "fit_machine", "size_bytes", "fit_argv")}
    for name, m in results["models"].items():  # every model recorded, those built now and before
        rows.append(f"| {name} | {m['representation']} | {m['n_windows']} | {m['fit_time_s']:.0f} | "
                    f"{m.get('build_cpu_s') or float('nan'):.0f} | {m['size_bytes'] / 2**20:.2f} |")
    results.update(command="python benchmarks/build_pretrained.py" + (f" --only {args.only}" if argv or
                                                                       len(sys.argv) > 1 else ""),
                   cpu_count=os.cpu_count(), target_s=300.0, table="\n".join(rows))
    if not args.cards_only:
        atomic_write_text(results_path, json.dumps(results, indent=1) + "\n")
    print("\n".join(rows))
    print(f"wrote {OUT} ({shlex.join(sys.argv)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
