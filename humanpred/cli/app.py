"""The ``humanpred`` command: demo, fit, models, predict, evaluate, reproduce, view, data, stream.

Every subcommand has ``--help`` with an example. Errors of humanpred (bad files, bad flags) print one
line and exit with status 2; anything else is a bug and shows its traceback.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from humanpred import __version__
from humanpred.cli.common import _add, _formatter, _methods, duration_text
from humanpred.cli.gp_options import add_gp_options, gp_overrides
from humanpred.cli.options import add_scheduler_options
from humanpred.cli.sources import add_source_arguments, input_paths
from humanpred.cli.sources import sources as cli_sources
from humanpred.cli.training_data import open_training_data, reach_options, real_reaches
from humanpred.data.sources import describe_sources
from humanpred.dynamics.presets import HISTORY, HORIZON
from humanpred.errors import HumanPredError, InputError

if TYPE_CHECKING:
    from humanpred.data.dataset import Dataset
    from humanpred.dynamics.gp import GPDynamics
    from humanpred.dynamics.presets import GPSettings

DEFAULT_METHODS = "zero_vel,vel_pred,lin_pred,gp_multistep"
JOINT_ANGLE_METHODS = "zero_vel,vel_pred,lin_pred,ja_multistep"
DEMO_METHODS = "zero_vel,vel_pred,lin_pred,ja_multistep,ja_trajopt"
STATE_SPACE_DEMO_METHODS = "zero_vel,vel_pred,lin_pred,gp_multistep,gp_trajopt"
DEMO_OUTPUTS = ("results.json", "results.md", "per_step_error.png", "prediction.html")
DEMO_MAX_WINDOWS = 300  # GP training windows of the demo (a fit of seconds)


# ---- demo ---------------------------------------------------------------------------------------
def cmd_demo(args: argparse.Namespace) -> int:
    """Fit on built-in data, evaluate the predictors, print the table, write results, a figure and a page."""
    from humanpred._io import OutputBatch, atomic_write_text, check_outputs
    from humanpred.cli._safety import check_counts, check_horizon, check_seed
    from humanpred.data.sources import open_dataset
    from humanpred.evaluation.report import results_markdown, save_json
    from humanpred.evaluation.runner import ExperimentConfig, run_experiment, standard_split
    from humanpred.plots.figures import plot_per_step_error

    out = Path(args.out)
    check_seed(args.seed)
    check_counts(history=args.history, max_windows=args.max_windows, test_windows=args.test_windows)
    check_horizon(args.horizon, _methods(args.methods))
    check_outputs({"--out": out}, input_paths(args), folders=["--out"])
    t0 = time.perf_counter()
    spec = cli_sources(args)
    data = open_dataset(spec, args.representation, seed=args.seed)
    if args.methods == DEMO_METHODS and data.representation != "joint_angles":
        args.methods = STATE_SPACE_DEMO_METHODS  # the joint-angle methods need joint-angle data
    methods = _methods(args.methods)
    cfg = ExperimentConfig(
        horizon=args.horizon, history=_history(args), n_test_windows=args.test_windows or None,
        max_train_windows=args.max_windows, seed=args.seed,
    )
    name = describe_sources(spec) + ("" if data.representation == "state" else f" ({data.representation})")
    fitted: dict = {}
    results = run_experiment(data, methods, cfg, dataset_name=name, progress=not args.quiet, fitted=fitted)
    test = standard_split(data, args.seed)[1]  # the test side run_experiment scored, for the page
    results["config"]["wall_time_s"] = time.perf_counter() - t0
    table = results_markdown(results)
    # all outputs replace the folder's earlier ones together, or none do (humanpred._io.OutputBatch)
    with OutputBatch(out, owned=DEMO_OUTPUTS) as batch:
        save_json(results, batch.stage("results.json"))
        atomic_write_text(batch.stage("results.md"), table + "\n")
        plot_per_step_error(results[name], batch.stage("per_step_error.png"), fps=data.fps, title=name)
        if not args.no_page:
            from humanpred.viewer.from_data import write_demo_page

            write_demo_page(test, fitted, batch.stage("prediction.html"), horizon=args.horizon,
                            history=_history(args), seed=args.seed)
    print(table)
    print(f"wrote {', '.join(map(str, batch.written))}  ({time.perf_counter() - t0:.1f} s)")
    if batch.stale:
        print(f"removed {', '.join(map(str, batch.stale))}: left by an earlier run, not written by this one")
    return 0


def _history(args: argparse.Namespace) -> int:
    """--history, or the presets' T."""
    return HISTORY if args.history is None else args.history


def _check_rate(what: str, fps: float, reference: str, reference_fps: float) -> None:
    """A model of one frame rate cannot be scored on data of another."""
    if abs(fps - reference_fps) > 1e-6:
        raise InputError(f"{what} is at {fps:g} Hz but {reference} is at {reference_fps:g} Hz: a model of one "
                         "frame rate cannot be scored on the other; resample one of them (or pass --fps for sources "
                         "without a stored rate)")


# ---- evaluate -----------------------------------------------------------------------------------
def cmd_evaluate(args: argparse.Namespace) -> int:
    """Train and score methods (or, with --model, score a saved model) and print the table."""
    from humanpred._io import check_outputs
    from humanpred.cli._safety import check_counts, check_horizon, check_seed
    from humanpred.evaluation.report import results_markdown, save_json

    check_seed(args.seed)
    check_counts(history=args.history, max_windows=args.max_windows, max_iter=args.max_iter,
                 n_inducing=args.n_inducing)
    methods = None if args.methods is None else _methods(args.methods)
    check_horizon(args.horizon, methods or [])
    check_outputs({"--json": args.json}, [*input_paths(args), *([args.model] if args.model else [])])
    results = _evaluate_model(args, methods) if args.model else _evaluate_fitted(args, methods)
    print(results_markdown(results))
    if args.json:
        save_json(results, args.json)
        print(f"wrote {args.json}")
    return 0


def _evaluate_fitted(args: argparse.Namespace, methods: list[str] | None) -> dict:
    """evaluate without --model: fit every method on the training data (GP methods by --preset) and score it."""
    from humanpred import predictors
    from humanpred.data.sources import open_dataset
    from humanpred.evaluation.runner import ExperimentConfig, run_experiment

    methods = methods or _methods(DEFAULT_METHODS)
    spec, test_spec = cli_sources(args), cli_sources(args, test=True)
    data = open_dataset(spec, args.representation, fps=args.fps, seed=args.seed, **reach_options(args))
    test = (open_dataset(test_spec, args.representation, fps=args.fps, seed=args.seed, **reach_options(args))
            if test_spec else None)
    if test is not None:
        _check_rate(f"--test-data {describe_sources(test_spec)}", test.fps, f"--data {describe_sources(spec)}",
                    data.fps)
    overrides = gp_overrides(args)
    cfg = ExperimentConfig(
        horizon=args.horizon, history=_history(args), n_test_windows=args.test_windows or None,
        max_train_windows=args.max_windows, preset=args.preset or "default", seed=args.seed, goal=args.goal,
        jobs=args.jobs, scheduler=args.scheduler,
        method_options={m: overrides for m in methods if predictors.get_class(m).uses_gp},
    )
    return run_experiment(data, methods, cfg, test_data=test, dataset_name=describe_sources(spec),
                          progress=not args.quiet)


def _evaluate_model(args: argparse.Namespace, methods: list[str] | None) -> dict:
    """evaluate --model: score the saved model's GP methods beside the analytic baselines on the test side of
    --data (or on --test-data), with T, the representation and the rate of the model."""
    from humanpred.data.sources import open_dataset
    from humanpred.dynamics.gp import GPDynamics
    from humanpred.evaluation.model_score import score_model
    from humanpred.evaluation.runner import ExperimentConfig, standard_split

    flags = {"gp_options": "--optimizer/--max-iter"}
    given = [flags.get(k, f"--{k.replace('_', '-')}") for k in gp_overrides(args)] + (["--preset"] if args.preset
                                                                                      else [])
    if given:
        raise InputError(f"--model scores the saved model as it was fitted; {', '.join(given)} applies to fitting "
                         "(drop it, or evaluate without --model)")
    dyn = GPDynamics.load(args.model)
    rep = dyn.extra_.get("representation", "state")
    for flag, value, model_value in (("--representation", args.representation, rep),
                                     ("--history", args.history, dyn.history)):
        if value is not None and value != model_value:
            raise InputError(f"{flag} {value} differs from the model's {model_value} ({args.model}); drop {flag}")
    test_spec = cli_sources(args, test=True)
    if test_spec is not None:
        test, split, name = (open_dataset(test_spec, rep, fps=args.fps, seed=args.seed, **reach_options(args)),
                             {"kind": "given"}, describe_sources(test_spec))
    else:
        spec = cli_sources(args)
        _, test, split = standard_split(open_dataset(spec, rep, fps=args.fps, seed=args.seed, **reach_options(args)),
                                        args.seed)
        name = describe_sources(spec)
    if dyn.extra_.get("fps"):
        _check_rate(f"the test data {name}", test.fps, f"the model {args.model}", float(dyn.extra_["fps"]))
    methods = methods or _methods(JOINT_ANGLE_METHODS if rep == "joint_angles" else DEFAULT_METHODS)
    cfg = ExperimentConfig(horizon=args.horizon, history=dyn.history, n_test_windows=args.test_windows or None,
                           seed=args.seed, goal=args.goal, jobs=args.jobs, scheduler=args.scheduler)
    results = score_model(dyn, test, methods, cfg, dataset_name=name, progress=not args.quiet, split=split)
    results["config"].update(model=str(args.model), gp_settings=dyn.extra_.get("gp_settings"))
    return results


# ---- fit ----------------------------------------------------------------------------------------
def cmd_fit(args: argparse.Namespace) -> int:
    """Fit GP dynamics by --preset (and the settings given) on the data and save the model."""
    from humanpred._io import check_outputs
    from humanpred.cli._safety import check_counts, check_enough_windows, check_seed
    from humanpred.dynamics.presets import estimated_fit_s, resolve_preset, training_windows
    from humanpred.online.endpoint import fit_on_reaches

    check_seed(args.seed)
    check_counts(history=args.history, max_windows=args.max_windows, max_iter=args.max_iter,
                 n_inducing=args.n_inducing)
    check_outputs({"--out": args.out}, input_paths(args))
    spec = cli_sources(args)
    data = open_training_data(args, spec)
    if args.train_only:
        from humanpred.evaluation.runner import standard_split

        data, _, split = standard_split(data, args.seed)
        print(f"fitting on the training side of the standard split (held out: {', '.join(map(str, split['test']))})")
    history = _history(args)
    available = training_windows(data.trajectories, history)
    settings = resolve_preset(args.preset or "default", data.representation, available, history,
                              **gp_overrides(args))
    dyn = settings.build(args.seed, verbose=not args.quiet)
    n_windows = available if settings.max_windows is None else min(available, settings.max_windows)
    check_enough_windows(n_windows, history, data.dim, allow_few=args.allow_few_windows)
    if not args.quiet:
        eta = duration_text(estimated_fit_s(settings, n_windows, len(set(data.classes))))
        print(f"fitting the {settings.gp} GP on {n_windows} of {available} windows "
              f"({'calibrated, ' if settings.calibrate else ''}about {eta} on 2 cores)", flush=True)
    t0 = time.perf_counter()
    dyn.fit(data.trajectories, groups=data.classes)  # groups: the held-out folds of calibration
    fit_s = time.perf_counter() - t0
    extra = {
        "representation": data.representation,
        "fps": data.fps,
        "state_names": data.state_names,
        "data": describe_sources(spec),
        "n_trajectories": len(data),
        "fit_time_s": fit_s,
        "gp_settings": settings.to_dict(),
        "training_data": {"sources": describe_sources(spec), "n_trajectories": len(data),
                          "classes": sorted(set(data.classes)), "licence": data.meta.get("licence"),
                          "windows": dyn.training_windows_},
    }
    reaches = real_reaches(data)
    endpoint = None if reaches is None else fit_on_reaches(reaches)  # goal inference of humanpred stream
    if endpoint is not None:
        extra["goal_endpoint_model"] = endpoint.to_dict()
    dyn.save(args.out, extra=extra)
    _print_fit(dyn, settings, data, fit_s)
    if endpoint is not None:
        print(f"endpoint model for goal inference (humanpred stream): {endpoint.n_samples_} frames of "
              f"{len(reaches)} reaches, residual {endpoint.rms_m_:.3f} m RMS")
    print(f"wrote {args.out}")
    return 0


def _print_fit(dyn: GPDynamics, settings: GPSettings, data: Dataset, fit_s: float) -> None:
    """What fit learned: the windows, the GP's optimisation, its hyperparameters, the calibration, Theta."""
    gp = dyn.gp_
    info = gp.fit_info_
    theta = gp.theta_
    kind = f"sparse GP, M={settings.n_inducing}" if settings.gp == "sparse" else "exact GP"
    print(f"fitted GP dynamics ({settings.preset} preset) on {dyn.n_windows_} windows (T={dyn.history}, "
          f"d={dyn.dim_}, {data.representation}, {dyn.window_encoding}, {kind}, prior mean {settings.mean}) "
          f"in {fit_s:.1f} s")
    if info["optimized"]:
        print(f"{info['objective'].replace('_', ' ')} {info['initial_value']:.1f} -> {info['final_value']:.1f} "
              f"({info['n_iter']} iterations, success={info['success']})")
    print(f"alpha1={gp.alpha1_:.4g} alpha2={gp.alpha2_:.4g} beta={gp.beta_:.4g}")
    if dyn.calibrate:
        c = dyn.calibration_
        print(f"calibrated on {c.info['n_folds']} held-out folds ({settings.calibration_objective}): residual "
              f"weight {c.residual_weight:.2f}, variance scale {c.variance_scale:.3g} x (speed / "
              f"{c.variance_speed_ref:.3g})^{c.variance_speed_power:g}")
    rows = theta[:-1] if dyn.window_encoding == "relative" else theta  # relative: the newest row is always 0
    top = np.argsort(rows.sum(axis=0))[::-1][:5]
    print("Theta: largest total weight on " + ", ".join(f"{data.state_names[j]} ({rows[:, j].sum():.3g})" for j in top)
          + f"; the newest {'informative ' if dyn.window_encoding == 'relative' else ''}frame holds "
          f"{rows[-1].sum() / rows.sum():.0%} of the total")


# ---- parser -------------------------------------------------------------------------------------
def _add_common(p: argparse.ArgumentParser, data_default: str | None = None, test: bool = False) -> None:
    """The data options of demo, evaluate and fit."""
    from humanpred.representation import MOCAP_REPRESENTATIONS

    add_source_arguments(p, data_default, test=test)
    p.add_argument("--representation", default=None, choices=MOCAP_REPRESENTATIONS,
                   help="state representation of mocap data (default joint_angles; ignored for synthetic)")
    p.add_argument("--fps", type=float, default=None, help="frame rate (Hz) for sources without one (text)")
    p.add_argument("--history", type=int, default=None, help=f"T, past states per window (default {HISTORY})")
    p.add_argument("--seed", type=int, default=0, help="seed of data generation, window draws, splits")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def _add_demo(sub: argparse._SubParsersAction) -> None:
    p = _add(sub, "demo", "Fit on built-in data, evaluate the predictors, write results, a figure and a page.",
             "humanpred demo --out demo_out\n  humanpred demo --data synthetic --methods vel_pred,lin_pred,"
             "gp_multistep,gp_trajopt   # the paper's 1-D data")
    _add_common(p, "synthetic-reaches")
    p.set_defaults(representation="joint_angles")
    p.add_argument("--out", default="humanpred_demo", help="output folder (default humanpred_demo)")
    p.add_argument("--methods", default=DEMO_METHODS, help=f"comma-separated (default {DEMO_METHODS})")
    p.add_argument("--horizon", type=int, default=HORIZON, help=f"D, predicted steps (default {HORIZON})")
    p.add_argument("--max-windows", type=int, default=DEMO_MAX_WINDOWS,
                   help=f"GP training windows (default {DEMO_MAX_WINDOWS})")
    p.add_argument("--test-windows", type=int, default=24,
                   help="test windows (default 24; ja_trajopt takes ~1-2 s each)")
    p.add_argument("--no-page", action="store_true", help="do not write the browser page (prediction.html)")
    p.set_defaults(func=cmd_demo)


def _add_evaluate(sub: argparse._SubParsersAction) -> None:
    from humanpred.evaluation.runner import GOAL_MODES

    p = _add(sub, "evaluate", "Evaluate methods: per-step error, mean and SEM over test windows.",
             "humanpred evaluate --data synthetic --methods vel_pred,gp_multistep --horizon 30 --json res.json\n"
             "  humanpred evaluate --data synthetic-reaches --representation wrist --methods lin_pred,gp_trajopt "
             "--scheduler local --jobs 2\n"
             "  humanpred evaluate --model model.npz --data synthetic-reaches   # score a saved model")
    _add_common(p, test=True)
    p.add_argument("--model", default=None,
                   help="score this model (written by `humanpred fit`) on the test side of --data (or on --test-data): "
                   "its GP methods beside the analytic baselines, with its T, representation and rate")
    p.add_argument("--methods", default=None, help=f"comma-separated (default {DEFAULT_METHODS}; with a joint-angle "
                   f"--model {JOINT_ANGLE_METHODS})")
    p.add_argument("--horizon", type=int, default=HORIZON, help=f"D, predicted steps (default {HORIZON})")
    p.add_argument("--test-windows", type=int, default=200, help="test windows; 0 = all (default 200)")
    p.add_argument("--goal", default="last_step", choices=GOAL_MODES,
                   help="goal of goal-informed methods (default: the true state at the last step)")
    p.add_argument("--json", default=None, help="write results JSON here")
    add_gp_options(p)
    _add_all_reaches(p)
    add_scheduler_options(p)
    p.set_defaults(func=cmd_evaluate)


def _add_all_reaches(p: argparse.ArgumentParser) -> None:
    p.add_argument("--all-reaches", action="store_true",
                   help="every reach of a --data clip, not only the first (as `data convert --all-reaches`)")


def _add_fit(sub: argparse._SubParsersAction) -> None:
    p = _add(sub, "fit", "Fit GP dynamics on data and save the model (npz + JSON, no pickle).",
             "humanpred fit --data synthetic-reaches --representation joint_angles --out model.npz")
    _add_common(p)
    p.add_argument("--out", required=True, help="model file to write (.npz)")
    p.add_argument("--train-only", action="store_true",
                   help="fit on the training side of the data's standard split (HDM05: actors bd, bk, dg), so "
                   "that its test side stays unseen")
    add_gp_options(p)
    _add_all_reaches(p)
    p.add_argument("--allow-few-windows", action="store_true",
                   help="fit even on fewer windows than the GP has inputs (T x d); warns instead of refusing")
    p.set_defaults(func=cmd_fit)


def build_parser() -> argparse.ArgumentParser:
    """The ``humanpred`` parser with every subcommand."""
    from humanpred.cli.data import add_parser as add_data
    from humanpred.cli.models import add_parser as add_models
    from humanpred.cli.predict import add_parser as add_predict
    from humanpred.cli.reproduce import add_parser as add_reproduce
    from humanpred.cli.stream import add_parser as add_stream
    from humanpred.cli.view import add_parser as add_view

    parser = argparse.ArgumentParser(
        prog="humanpred",
        description="Predict human arm motion: GP dynamics + trajectory optimisation (Kratzer et al. 2018).",
        formatter_class=_formatter,
        epilog="example:\n  humanpred demo --out demo_out",
    )
    parser.add_argument("--version", action="version", version=f"humanpred {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (_add_demo, _add_evaluate, _add_fit, add_models, add_predict, add_reproduce, add_view, add_data,
                add_stream):
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    import warnings

    from humanpred.dynamics.pretrained import PretrainedModelNotice

    parser = build_parser()
    args = parser.parse_args(argv)
    show = warnings.showwarning

    def one_line(message, category, filename, lineno, file=None, line=None):  # noqa: ANN001 - warnings' API
        if issubclass(category, UserWarning):  # what humanpred says to the user (units detected, clips skipped)
            kind = "note" if issubclass(category, PretrainedModelNotice) else "warning"  # which model a name gave
            print(f"humanpred {args.command}: {kind}: {message}", file=sys.stderr)
        else:
            show(message, category, filename, lineno, file, line)

    warnings.showwarning = one_line
    try:
        return int(args.func(args) or 0)
    except HumanPredError as exc:
        print(f"humanpred {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    finally:
        warnings.showwarning = show


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
