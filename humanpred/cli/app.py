"""The ``humanpred`` command: demo, fit, predict, evaluate, reproduce, view, data.

Every subcommand has ``--help`` with an example. Errors of humanpred (bad files, bad flags) print one
line and exit with status 2; anything else is a bug and shows its traceback.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from humanpred import __version__
from humanpred.cli.common import _add, _formatter, _methods
from humanpred.cli.options import add_scheduler_options
from humanpred.cli.sources import add_source_arguments, input_paths
from humanpred.cli.sources import sources as cli_sources
from humanpred.data.sources import describe_sources
from humanpred.dynamics.calibration import OBJECTIVES as CALIBRATION_OBJECTIVES
from humanpred.dynamics.defaults import DEFAULT_CALIBRATION_OBJECTIVE
from humanpred.errors import HumanPredError, InputError

DEFAULT_METHODS = "zero_vel,vel_pred,lin_pred,gp_multistep"
DEMO_METHODS = "zero_vel,vel_pred,lin_pred,ja_multistep,ja_trajopt"
STATE_SPACE_DEMO_METHODS = "zero_vel,vel_pred,lin_pred,gp_multistep,gp_trajopt"
DEMO_OUTPUTS = ("results.json", "results.md", "per_step_error.png", "prediction.html")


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
    check_counts(history=args.history, train_windows=args.train_windows, test_windows=args.test_windows)
    check_horizon(args.horizon, _methods(args.methods))
    check_outputs({"--out": out}, input_paths(args), folders=["--out"])
    t0 = time.perf_counter()
    spec = cli_sources(args)
    data = open_dataset(spec, args.representation, seed=args.seed)
    if args.methods == DEMO_METHODS and data.representation != "joint_angles":
        args.methods = STATE_SPACE_DEMO_METHODS  # the joint-angle methods need joint-angle data
    methods = _methods(args.methods)
    cfg = ExperimentConfig(
        horizon=args.horizon, history=args.history, n_test_windows=args.test_windows,
        max_train_windows=args.train_windows, seed=args.seed,
    )
    name = describe_sources(spec) + ("" if data.representation == "state" else f" ({data.representation})")
    fitted: dict = {}
    results = run_experiment(data, methods, cfg, dataset_name=name, progress=not args.quiet, fitted=fitted)
    test = standard_split(data, args.seed)[1]  # the test side run_experiment scored, for the page
    results["config"]["wall_time_s"] = time.perf_counter() - t0
    table = results_markdown(results)
    # all outputs replace the previous run's together, or none do (humanpred._io.OutputBatch)
    with OutputBatch(out, owned=DEMO_OUTPUTS) as batch:
        save_json(results, batch.stage("results.json"))
        atomic_write_text(batch.stage("results.md"), table + "\n")
        plot_per_step_error(results[name], batch.stage("per_step_error.png"), fps=data.fps, title=name)
        if not args.no_page:
            from humanpred.viewer.from_data import write_demo_page

            write_demo_page(test, fitted, batch.stage("prediction.html"), horizon=args.horizon,
                            history=args.history, seed=args.seed)
    print(table)
    print(f"wrote {', '.join(map(str, batch.written))}  ({time.perf_counter() - t0:.1f} s)")
    if batch.stale:
        print(f"removed {', '.join(map(str, batch.stale))}: left by an earlier run, not written by this one")
    return 0


# ---- evaluate -----------------------------------------------------------------------------------
def cmd_evaluate(args: argparse.Namespace) -> int:
    from humanpred._io import check_outputs
    from humanpred.cli._safety import check_counts, check_horizon, check_seed
    from humanpred.data.sources import open_dataset
    from humanpred.evaluation.report import results_markdown, save_json
    from humanpred.evaluation.runner import ExperimentConfig, run_experiment

    check_seed(args.seed)
    check_counts(history=args.history, train_windows=args.train_windows)
    methods = _methods(args.methods)
    check_horizon(args.horizon, methods)
    check_outputs({"--json": args.json}, input_paths(args))
    spec, test_spec = cli_sources(args), cli_sources(args, test=True)
    data = open_dataset(spec, args.representation, fps=args.fps, seed=args.seed)
    test = open_dataset(test_spec, args.representation, fps=args.fps, seed=args.seed) if test_spec else None
    if test is not None and abs(test.fps - data.fps) > 1e-6:
        raise InputError(f"--test-data {describe_sources(test_spec)} is at {test.fps:g} Hz but --data "
                         f"{describe_sources(spec)} is at {data.fps:g} Hz: a model of one frame rate "
                         "cannot be scored on the other; resample one of them (or pass --fps for sources "
                         "without a stored rate)")
    cfg = ExperimentConfig(
        horizon=args.horizon, history=args.history, n_test_windows=args.test_windows,
        max_train_windows=args.train_windows, seed=args.seed, goal=args.goal, jobs=args.jobs,
        scheduler=args.scheduler,
    )
    results = run_experiment(data, methods, cfg, test_data=test, dataset_name=describe_sources(spec),
                             progress=not args.quiet)
    print(results_markdown(results))
    if args.json:
        save_json(results, args.json)
        print(f"wrote {args.json}")
    return 0


# ---- fit ----------------------------------------------------------------------------------------
def cmd_fit(args: argparse.Namespace) -> int:
    from humanpred._io import check_outputs
    from humanpred.cli._safety import available_windows, check_counts, check_enough_windows, check_seed
    from humanpred.data.sources import open_dataset
    from humanpred.dynamics.defaults import resolve_calibrate, resolve_gp
    from humanpred.dynamics.encoding import resolve_window_encoding
    from humanpred.dynamics.gp import GPDynamics
    from humanpred.dynamics.means import resolve_prior_mean
    from humanpred.online.endpoint import fit_on_reaches

    check_seed(args.seed)
    check_counts(history=args.history, max_windows=args.max_windows, max_iter=args.max_iter,
                 n_inducing=args.n_inducing)
    check_outputs({"--out": args.out}, input_paths(args))
    spec = cli_sources(args)
    data = open_dataset(spec, args.representation, fps=args.fps, seed=args.seed)
    if args.train_only:
        from humanpred.evaluation.runner import standard_split

        data, _, split = standard_split(data, args.seed)
        print(f"fitting on the training side of the standard split (held out: {', '.join(map(str, split['test']))})")
    gp_options = {"optimizer": args.optimizer, "max_iter": args.max_iter, "verbose": not args.quiet}
    if getattr(args, "old_window_encoding", None) is not None:
        print("note: --gp-representation is deprecated, use --window-encoding", file=sys.stderr)
        args.window_encoding = args.old_window_encoding
    gp_rep = resolve_window_encoding(args.window_encoding, data.representation)
    mean = resolve_prior_mean(args.mean, data.representation, args.history)
    available = available_windows(data.trajectories, args.history)
    gp_kind = resolve_gp(args.gp, data.representation, available, args.max_windows)
    calibrate = resolve_calibrate(args.calibrate, data.representation)
    dyn = GPDynamics(history=args.history, window_encoding=gp_rep, max_windows=args.max_windows, seed=args.seed,
                     gp_options=gp_options, mean=mean, gp=gp_kind, n_inducing=args.n_inducing,
                     calibrate=calibrate, calibration_objective=args.calibration_objective)
    n_windows = available if gp_kind == "sparse" else min(available, args.max_windows)
    check_enough_windows(n_windows, args.history, data.dim, allow_few=args.allow_few_windows)
    t0 = time.perf_counter()
    dyn.fit(data.trajectories, groups=data.classes)  # groups: used by --calibrate only
    fit_s = time.perf_counter() - t0
    extra = {
        "representation": data.representation,
        "fps": data.fps,
        "state_names": data.state_names,
        "data": describe_sources(spec),
        "n_trajectories": len(data),
        "fit_time_s": fit_s,
    }
    endpoint = fit_on_reaches(data)  # for goal inference by humanpred stream; None unless reaches with goals
    if endpoint is not None:
        extra["goal_endpoint_model"] = endpoint.to_dict()
    dyn.save(args.out, extra=extra)
    gp = dyn.gp_
    info = gp.fit_info_
    theta = gp.theta_
    top = np.argsort((theta[:-1] if dyn.window_encoding == "relative" else theta).sum(axis=0))[::-1][:5]
    kind = f"sparse GP, M={args.n_inducing}" if gp_kind == "sparse" else "exact GP"
    print(f"fitted GP dynamics on {dyn.n_windows_} windows (T={dyn.history}, d={dyn.dim_}, "
          f"{data.representation}, {dyn.window_encoding}, {kind}, prior mean {mean}) in {fit_s:.1f} s")
    if info["optimized"]:
        print(f"{info['objective'].replace('_', ' ')} {info['initial_value']:.1f} -> {info['final_value']:.1f} "
              f"({info['n_iter']} iterations, success={info['success']})")
    print(f"alpha1={gp.alpha1_:.4g} alpha2={gp.alpha2_:.4g} beta={gp.beta_:.4g}")
    if dyn.calibrate:
        c = dyn.calibration_
        print(f"calibrated on {c.info['n_folds']} held-out folds ({args.calibration_objective}): residual "
              f"weight {c.residual_weight:.2f}, variance scale {c.variance_scale:.3g} x (speed / "
              f"{c.variance_speed_ref:.3g})^{c.variance_speed_power:g}")
    rows = theta[:-1] if dyn.window_encoding == "relative" else theta  # relative: the newest row is always 0
    print("Theta: largest total weight on " + ", ".join(f"{data.state_names[j]} ({rows[:, j].sum():.3g})" for j in top)
          + f"; the newest {'informative ' if dyn.window_encoding == 'relative' else ''}frame holds "
          f"{rows[-1].sum() / rows.sum():.0%} of the total")
    if endpoint is not None:
        print(f"endpoint model for goal inference (humanpred stream): {endpoint.n_samples_} frames of "
              f"{len(data)} reaches, residual {endpoint.rms_m_:.3f} m RMS")
    print(f"wrote {args.out}")
    return 0


# ---- parser -------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    from humanpred.dynamics.means import PRIOR_MEANS
    from humanpred.evaluation.runner import GOAL_MODES
    from humanpred.representation import MOCAP_REPRESENTATIONS

    parser = argparse.ArgumentParser(
        prog="humanpred",
        description="Predict human arm motion: GP dynamics + trajectory optimisation (Kratzer et al. 2018).",
        formatter_class=_formatter,
        epilog="example:\n  humanpred demo --out demo_out",
    )
    parser.add_argument("--version", action="version", version=f"humanpred {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def common(p: argparse.ArgumentParser, data_default: str | None = None, test: bool = False) -> None:
        add_source_arguments(p, data_default, test=test)
        p.add_argument("--representation", default=None, choices=MOCAP_REPRESENTATIONS,
                       help="state representation of mocap data (default joint_angles; ignored for synthetic)")
        p.add_argument("--fps", type=float, default=None, help="frame rate (Hz) for sources without one (text)")
        p.add_argument("--history", type=int, default=10, help="T, past states per window (default 10)")
        p.add_argument("--seed", type=int, default=0, help="seed of data generation, window draws, splits")
        p.add_argument("--quiet", action="store_true", help="no progress bars")

    p = _add(sub, "demo", "Fit on built-in data, evaluate the predictors, write results, a figure and a page.",
             "humanpred demo --out demo_out\n  humanpred demo --data synthetic --methods vel_pred,lin_pred,"
             "gp_multistep,gp_trajopt   # the paper's 1-D data")
    common(p, "synthetic-reaches")
    p.set_defaults(representation="joint_angles")
    p.add_argument("--out", default="humanpred_demo", help="output folder (default humanpred_demo)")
    p.add_argument("--methods", default=DEMO_METHODS, help=f"comma-separated (default {DEMO_METHODS})")
    p.add_argument("--horizon", type=int, default=30, help="D, predicted steps (default 30)")
    p.add_argument("--train-windows", type=int, default=300, help="GP training windows (default 300)")
    p.add_argument("--test-windows", type=int, default=24,
                   help="test windows (default 24; ja_trajopt takes ~1-2 s each)")
    p.add_argument("--no-page", action="store_true", help="do not write the browser page (prediction.html)")
    p.set_defaults(func=cmd_demo)

    p = _add(sub, "evaluate", "Evaluate methods: per-step error, mean and SEM over test windows.",
             "humanpred evaluate --data synthetic --methods vel_pred,gp_multistep --horizon 30 --json res.json\n"
             "  humanpred evaluate --data synthetic-reaches --representation wrist --methods lin_pred,gp_trajopt "
             "--scheduler local --jobs 2")
    common(p, test=True)
    p.add_argument("--methods", default=DEFAULT_METHODS, help=f"comma-separated (default {DEFAULT_METHODS})")
    p.add_argument("--horizon", type=int, default=30, help="D, predicted steps (default 30)")
    p.add_argument("--train-windows", type=int, default=500, help="GP training windows (default 500)")
    p.add_argument("--test-windows", type=int, default=200, help="test windows; 0 = all (default 200)")
    p.add_argument("--goal", default="last_step", choices=GOAL_MODES,
                   help="goal of goal-informed methods (default: the true state at the last step)")
    p.add_argument("--json", default=None, help="write results JSON here")
    add_scheduler_options(p)
    p.set_defaults(func=cmd_evaluate)

    p = _add(sub, "fit", "Fit GP dynamics on data and save the model (npz + JSON, no pickle).",
             "humanpred fit --data synthetic-reaches --representation joint_angles --out model.npz")
    common(p)
    p.add_argument("--out", required=True, help="model file to write (.npz)")
    p.add_argument("--max-windows", type=int, default=1000,
                   help="exact-GP training windows (default 1000); the sparse GP and the linear prior use all")
    p.add_argument("--train-only", action="store_true",
                   help="fit on the training side of the data's standard split (HDM05: actors bd, bk, dg), so "
                   "that its test side stays unseen")
    p.add_argument("--window-encoding", default="auto", choices=["auto", "absolute", "relative"],
                   help="GP inputs absolute (the paper) or relative to the last state; auto (default): absolute "
                   "for the 1-D synthetic data, relative for mocap (each wins there)")
    p.add_argument("--gp-representation", dest="old_window_encoding", default=None,
                   choices=["auto", "absolute", "relative"], help=argparse.SUPPRESS)  # deprecated name
    p.add_argument("--mean", default="auto", choices=["auto", *PRIOR_MEANS],
                   help="prior mean the GP models the residual of; auto (default): linear for the wrist and arm "
                   "representations, zero (the paper) otherwise")
    p.add_argument("--gp", default="auto", choices=["auto", "exact", "sparse"],
                   help="exact or sparse (variational inducing points, on all windows); auto (default): sparse for "
                   "wrist and arm data with more windows than --max-windows, exact otherwise")
    p.add_argument("--n-inducing", type=int, default=500, help="inducing windows of --gp sparse (default 500)")
    p.add_argument("--calibrate", dest="calibrate", action="store_const", const=True, default="auto",
                   help="choose the GP residual's weight, the variance scale and the linear prior's ridge penalty by "
                   "cross-validation over held-out motion classes of the data (one class: held-out trajectories); "
                   "default: on for wrist and arm data, off otherwise")
    p.add_argument("--no-calibrate", dest="calibrate", action="store_const", const=False,
                   help="do not calibrate (the paper's GP)")
    p.add_argument("--calibration-objective", default=DEFAULT_CALIBRATION_OBJECTIVE,
                   choices=list(CALIBRATION_OBJECTIVES),
                   help="--calibrate's objective over held-out folds, on the ratio of the D = 30 rollout error to "
                   "constant velocity: 'worst' (default) the worst fold's, 'mean' the mean, 'guarded' the mean among "
                   "the choices whose worst fold is no worse than constant velocity")
    p.add_argument("--optimizer", default="cg", choices=["cg", "lbfgsb"], help="hyperparameter optimiser")
    p.add_argument("--max-iter", type=int, default=200, help="optimiser iterations (default 200)")
    p.add_argument("--allow-few-windows", action="store_true",
                   help="fit even on fewer windows than the GP has inputs (T x d); warns instead of refusing")
    p.set_defaults(func=cmd_fit)

    from humanpred.cli.data import add_parser as add_data
    from humanpred.cli.predict import add_parser as add_predict
    from humanpred.cli.reproduce import add_parser as add_reproduce
    from humanpred.cli.stream import add_parser as add_stream
    from humanpred.cli.view import add_parser as add_view

    add_predict(sub)
    add_reproduce(sub)
    add_view(sub)
    add_data(sub)
    add_stream(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    import warnings

    parser = build_parser()
    args = parser.parse_args(argv)
    show = warnings.showwarning

    def one_line(message, category, filename, lineno, file=None, line=None):  # noqa: ANN001 - warnings' API
        if issubclass(category, UserWarning):  # what humanpred says to the user (units detected, clips skipped)
            print(f"humanpred {args.command}: warning: {message}", file=sys.stderr)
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
