"""The GP options of ``humanpred fit`` and ``humanpred evaluate``: ``--preset`` and the settings that override it
(:mod:`humanpred.dynamics.presets` resolves them)."""

from __future__ import annotations

import argparse

from humanpred.cli.common import duration_text

__all__ = ["add_gp_options", "gp_overrides"]


def add_gp_options(p: argparse.ArgumentParser) -> None:
    """The GP settings of fit and evaluate: --preset and what overrides it."""
    from humanpred.dynamics.calibration import OBJECTIVES
    from humanpred.dynamics.means import PRIOR_MEANS
    from humanpred.dynamics.presets import (
        CALIBRATION_OBJECTIVE,
        FIT_S_EXACT_1000,
        MAX_WINDOWS,
        N_INDUCING,
        PRESETS,
        SPARSE_ABOVE,
        SPARSE_GP_OPTIONS,
        WRIST_CALIBRATION,
        estimated_fit_s,
        resolve_preset,
    )

    sparse = resolve_preset("default", "wrist", 50_000)
    fit_10k, fit_50k = estimated_fit_s(sparse, 10_000, 5), estimated_fit_s(sparse, 50_000, 5)

    p.add_argument("--preset", default=None, choices=PRESETS,
                   help="the GP's settings: 'default' (the default: for wrist and arm data relative windows, the "
                   "linear prior, calibrated, the sparse GP above the --gp threshold) or 'paper' (the paper's GP: "
                   "absolute windows, zero mean, exact GP, no calibration); the options below override it")
    p.add_argument("--max-windows", type=int, default=None,
                   help=f"training windows of the GP, exact or sparse (a seeded draw; default: {MAX_WINDOWS} for the "
                   "exact GP, all for the sparse GP). Fit time on 2 cores: the exact GP about "
                   f"{FIT_S_EXACT_1000:.0f} s at 1000 windows, growing as N^3; the calibrated sparse GP about "
                   f"{duration_text(fit_10k)} at 10,000 and {duration_text(fit_50k)} at 50,000 windows of 5 classes, "
                   "growing linearly and with the classes "
                   "(fit prints its estimate; benchmarks/results/build_pretrained.json)")
    p.add_argument("--window-encoding", default="auto", choices=["auto", "absolute", "relative"],
                   help="GP inputs absolute (the paper) or relative to the last state; auto: the preset's "
                   "(default: absolute for the 1-D synthetic data, relative for mocap)")
    p.add_argument("--mean", default="auto", choices=["auto", *PRIOR_MEANS],
                   help="prior mean the GP models the residual of; auto: the preset's (default: linear for the wrist "
                   "and arm representations, zero otherwise)")
    p.add_argument("--gp", default="auto", choices=["auto", "exact", "sparse"],
                   help="exact or sparse (variational inducing points); auto: the preset's (default: sparse for wrist "
                   f"and arm data when the GP would get more than {SPARSE_ABOVE} windows: all the data's, or "
                   "--max-windows when fewer)")
    p.add_argument("--n-inducing", type=int, default=None,
                   help=f"inducing windows of the sparse GP (default {N_INDUCING})")
    p.add_argument("--calibrate", dest="calibrate", action="store_const", const=True, default=None,
                   help="choose the GP residual's weight, the variance scale and the linear prior's ridge penalty by "
                   "cross-validation over held-out motion classes of the data (one class: held-out trajectories); "
                   "default: the preset's (default: on for wrist and arm data)")
    p.add_argument("--no-calibrate", dest="calibrate", action="store_const", const=False,
                   help="do not calibrate (the paper's GP)")
    p.add_argument("--calibration-objective", default=None, choices=list(OBJECTIVES),
                   help="--calibrate's objective over held-out folds, on the ratio of the D = 30 rollout error to "
                   f"constant velocity (default {CALIBRATION_OBJECTIVE}; wrist data: "
                   f"{WRIST_CALIBRATION['calibration_objective']}): 'worst' the worst "
                   "fold's, 'mean' the mean, 'guarded' the mean among the choices whose worst fold is no worse than "
                   "constant velocity, 'balanced' the average of the mean and the worst fold's")
    p.add_argument("--optimizer", default=None, choices=["cg", "lbfgsb"],
                   help="hyperparameter optimiser (default: the GP's own, cg exact, lbfgsb sparse)")
    p.add_argument("--max-iter", type=int, default=None,
                   help=f"optimiser iterations (default: the preset's, {SPARSE_GP_OPTIONS['max_iter']} for the default "
                   "preset's sparse GP, else the GP's own, 200)")


def gp_overrides(args: argparse.Namespace) -> dict:
    """The GP settings given on the command line (None and ``auto`` leave a setting to ``--preset``)."""
    given = {k: getattr(args, k) for k in ("window_encoding", "mean", "gp", "max_windows", "n_inducing",
                                           "calibrate", "calibration_objective")}
    gp_options = {k: getattr(args, k) for k in ("optimizer", "max_iter") if getattr(args, k) is not None}
    if gp_options:
        given["gp_options"] = gp_options
    return {k: v for k, v in given.items() if v is not None and v != "auto"}
