"""``humanpred view``: the meshcat viewer from the command line (a self-contained page, or a live server).

:mod:`humanpred.cli.app` registers it with :func:`add_parser` (``humanpred view ...``).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from humanpred.cli.sources import add_rate_arguments
from humanpred.data.rates import format_rate
from humanpred.dynamics.presets import HORIZON
from humanpred.errors import InputError
from humanpred.representation import MOCAP_REPRESENTATIONS

DEFAULT_METHODS = "vel_pred,lin_pred,gp_multistep"
DEFAULT_DATA = "synthetic-reaches"
EXAMPLE = """examples:
  humanpred view --html out/view.html --data synthetic-reaches --representation joint_angles \\
      --methods vel_pred,lin_pred,gp_multistep --horizon 30
  humanpred view --serve --representation arm --methods gp_multistep    # prints the URL; Ctrl-C stops it
  humanpred predict ... --out pred.npz && humanpred view --html pred.html --prediction pred.npz \\
      --data synthetic-reaches
"""


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``view`` subcommand; its ``func`` takes the Namespace and returns the exit code."""
    help_ = "Show ground truth and predictions of one test window in meshcat (page or live server)."
    p = subparsers.add_parser("view", help=help_, description=help_ + " Predictors are fitted quickly on the "
                              "data's training split; the window comes from its test split.",
                              epilog=EXAMPLE, formatter_class=argparse.RawDescriptionHelpFormatter)
    out = p.add_mutually_exclusive_group(required=True)
    out.add_argument("--html", metavar="FILE", help="write a self-contained page (no server, no network)")
    out.add_argument("--serve", action="store_true", help="start meshcat's live server on 127.0.0.1, print "
                     "the URL, stop it on Ctrl-C")
    p.add_argument("--data", default=None, help=f"{DEFAULT_DATA} or a data path (default: {DEFAULT_DATA}; with "
                   "--prediction, the clip the prediction was made from)")
    p.add_argument("--representation", choices=MOCAP_REPRESENTATIONS, default=None,
                   help="state space (default: joint_angles, or the --prediction file's)")
    p.add_argument("--methods", default=DEFAULT_METHODS, help="comma-separated methods (default: %(default)s)")
    p.add_argument("--horizon", type=int, default=HORIZON, help="predicted frames D (default: %(default)s)")
    p.add_argument("--history", type=int, default=10, help="observed frames T (default: %(default)s)")
    p.add_argument("--window", type=int, default=0, metavar="K",
                   help="index of the test trajectory to show (default: %(default)s)")
    p.add_argument("--start", type=int, default=None, help="frame where the prediction starts (default: "
                   "where the wrist moves most over the horizon)")
    p.add_argument("--max-windows", type=int, default=100, help="GP training windows (default: %(default)s; "
                   "small, so that fitting takes seconds)")
    p.add_argument("--gp-iterations", type=int, default=20, help="marginal-likelihood iterations of the GP "
                   "fit; 0 keeps the initial hyperparameters (default: %(default)s)")
    p.add_argument("--samples", type=int, default=8, help="sampled GP rollouts drawn as uncertainty "
                   "(default: %(default)s)")
    p.add_argument("--robot", choices=("panda", "stick", "none"), default="panda",
                   help="robot co-worker at the table (default: %(default)s)")
    p.add_argument("--prediction", metavar="NPZ", help="show a prediction saved by `humanpred predict` with its "
                   "ground truth (from the clip and frame it records, at any rate; a --past prediction's past is "
                   "looked up in --data) instead of fitting methods")
    add_rate_arguments(p)
    p.add_argument("--seed", type=int, default=0, help="seed of the data and the samples")
    p.set_defaults(func=run)
    return p


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _fit_predictors(train: Any, methods: Sequence[str], args: argparse.Namespace) -> dict[str, Any]:
    from humanpred import predictors

    gp_opts: dict[str, Any] = {"max_windows": args.max_windows, "seed": args.seed}
    if args.gp_iterations <= 0:
        gp_opts["optimize"] = False
    else:
        gp_opts["gp_options"] = {"max_iter": args.gp_iterations}
    fitted = {}
    for m in methods:
        base = {"representation": train.representation, "history": args.history}
        pred = predictors.get(m, **base, **(gp_opts if predictors.get_class(m).uses_gp else {}))
        t0 = time.perf_counter()
        fitted[m] = pred.fit(train.trajectories)
        _log(f"fitted {m} on {len(train)} trajectories in {time.perf_counter() - t0:.1f} s")
    return fitted


Found = tuple[np.ndarray | None, Any, str, dict]  # (truth (<= D, d) or None, goal, where, the data's meta)


def _truth_from_source(source: dict, data_spec: str, rep: str, fps: float, past: np.ndarray,
                       horizon: int) -> Found | None:
    """The ground truth after the past from the clip ``predict`` recorded in its ``source`` entry, read again as
    ``predict`` read it and resampled to the model's rate; None when the past is not found there."""
    from humanpred.cli.common import trajectory_index
    from humanpred.cli.predict import open_clip_data
    from humanpred.data.resample import resample

    data = open_clip_data(data_spec, rep, source.get("fps_given"), bool(source.get("override_fps")))
    k = trajectory_index(data.names, source.get("trajectory"))
    traj = resample(data.trajectories[k], data.fps, fps)
    e = int(source["frame"]) + 1
    if e < len(past) or e > len(traj) or not np.allclose(traj[e - len(past):e], past, atol=1e-9):
        return None
    truth = traj[e:e + horizon] if e < len(traj) else None
    goal = data.goals[k] if data.goals is not None else None
    where = (f"{data.names[k]} frames {e - len(past)}-{e + horizon} at {format_rate(fps)} "
             f"(frame {source['input_frame']} at {format_rate(data.fps)})")
    return truth, goal, where, data.meta


def _truth_by_search(data: Any, past: np.ndarray, horizon: int) -> Found | None:
    """The ground truth after ``past`` in the first trajectory of ``data`` holding it (a --past prediction)."""
    for i, traj in enumerate(data.trajectories):
        if traj.shape[1] != past.shape[1] or len(traj) < len(past):
            continue
        ends = [e for e in range(len(past), len(traj) + 1) if np.allclose(traj[e - len(past):e], past, atol=1e-9)]
        if ends:
            e = ends[0]
            truth = traj[e:e + horizon] if e < len(traj) else None
            goal = data.goals[i] if data.goals is not None else None
            return truth, goal, f"{data.names[i]} frames {e - len(past)}-{e + horizon}", data.meta
    return None


def _scene_from_prediction(args: argparse.Namespace) -> Any:
    """The scene of a prediction file: its past and prediction, and the ground truth where the past came from
    (the clip and frame ``predict`` recorded, else a search of ``--data`` for the past)."""
    from humanpred._io import read_npz_header
    from humanpred.data.resample import resample_dataset
    from humanpred.data.sources import open_dataset
    from humanpred.viewer.core import PredictionTrack, ViewerScene
    from humanpred.viewer.placement import body_origin_of

    path = Path(args.prediction)
    header, z = read_npz_header(path, "humanpred.prediction", 1)
    states, past = np.asarray(z["states"], np.float64), np.asarray(z["past"], np.float64)
    gp_var = np.asarray(z["gp_var"], np.float64) if "gp_var" in z.files else None
    rep = header.get("representation") or args.representation or "joint_angles"
    if args.representation and args.representation != rep:
        raise InputError(f"{path} holds a {rep} prediction; drop --representation or pass {rep}")
    source = header.get("source") or None
    spec = args.data or (source or {}).get("data") or DEFAULT_DATA
    fps = float(header["fps"]) if header.get("fps") else None
    found = _truth_from_source(source, spec, rep, fps, past, len(states)) if source and fps else None
    if found is None:
        data = open_dataset(spec, rep, seed=args.seed)
        fps = fps or data.fps
        found = _truth_by_search(resample_dataset(data, fps), past, len(states)) or (
            None, None, f"not found in {spec}: no ground truth shown", data.meta)
    truth, goal, where, meta = found
    std = np.sqrt(np.maximum(gp_var, 0.0)) if gp_var is not None and gp_var.size == len(states) else None
    track = PredictionTrack(str(header.get("method", path.stem)), states, wrist_std=std, std_is_relative=True)
    _log(f"{path}: {track.name}, {len(states)} predicted {rep} states; past {where}")
    return ViewerScene(rep, fps, past, truth, [track], target=None if goal is None else goal[-3:], robot=args.robot,
                       title=f"humanpred: {track.name} ({where})", body_origin=body_origin_of(meta))


def build_scene(args: argparse.Namespace) -> Any:
    """The scene the flags describe (fits the methods, or reads --prediction)."""
    if args.prediction:
        return _scene_from_prediction(args)
    from humanpred.cli._safety import parse_methods
    from humanpred.data.sources import open_dataset
    from humanpred.evaluation.runner import standard_split
    from humanpred.viewer.from_data import scene_from_predictors

    if args.horizon < 1 or args.history < 2:
        raise InputError(f"need --horizon >= 1 and --history >= 2, got {args.horizon}, {args.history}")
    methods = parse_methods(args.methods)
    rep = args.representation or "joint_angles"
    data = open_dataset(args.data or DEFAULT_DATA, rep, seed=args.seed, rate=args.rate,
                        override_fps=args.override_fps)
    if data.representation not in ("wrist", "arm", "joint_angles"):
        raise InputError(f"the viewer shows wrist, arm or joint_angles data; {args.data} is {data.representation}")
    train, test, _ = standard_split(data, seed=args.seed)
    fitted = _fit_predictors(train, methods, args)
    return scene_from_predictors(test, fitted, trajectory=args.window, start=args.start, horizon=args.horizon,
                                 history=args.history, n_samples=args.samples, seed=args.seed, robot=args.robot)


def run(args: argparse.Namespace) -> int:
    """``humanpred view``: write the page or serve the scene. Returns the exit code."""
    from humanpred import viewer
    from humanpred._io import check_outputs
    from humanpred.cli._safety import check_seed

    check_seed(args.seed)
    check_outputs({"--html": args.html}, [args.prediction, args.data])
    scene = build_scene(args)
    if args.serve:
        return viewer.serve(scene, announce=lambda m: print(m, flush=True))
    out = viewer.write_html(scene, args.html)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB, self-contained: open it in a browser)")
    return 0
