"""``humanpred predict``: load a model, take past states (a file, or a clip at a frame), predict, write npz."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from humanpred.cli.common import _add, _parse_vector, steps_or_seconds, trajectory_index
from humanpred.data.rates import format_rate
from humanpred.dynamics.presets import HORIZON
from humanpred.errors import InputError


def _read_states(path: Path) -> np.ndarray:
    from humanpred.cli._safety import read_past

    return read_past(path)


def parse_at(text: str, fps: float) -> int:
    """``--at``: a frame index ("180") or a time in seconds ("1.5s") -> frame index at ``fps``."""
    try:
        return steps_or_seconds("--at")(text).frames(fps)
    except argparse.ArgumentTypeError as exc:
        raise InputError(f"--at {exc}") from None


def open_clip_data(spec: str, representation: str, fps: float | None = None, override_fps: bool = False) -> Any:
    """The Dataset ``predict`` reads from ``--data``, at the data's own rate: a clip file or folder whole, one
    trajectory per clip (not cut into reaches), so that ``--at`` counts frames of the file; a dataset .npz or
    built-in data as they are."""
    from humanpred.data.sources import open_dataset

    whole = Path(spec).exists() and Path(spec).suffix != ".npz"
    data = open_dataset(spec, representation, fps=fps, override_fps=override_fps,
                        **({"reaches": False} if whole else {}))
    if data.representation != representation:
        raise InputError(f"{spec} holds {data.representation} data; the model was fitted on {representation}")
    return data


#: Fraction of a frame within which a time counts as on that frame (a file's frame time rounded to a few digits:
#: BVH's 0.03333333 s is 30.0000003 Hz, so frame 15 lies 1e-8 s before 0.5 s).
ON_FRAME = 1e-2


def input_grid(frame_model: int, horizon: int, fps_model: float, fps_in: float, n_in: int) -> np.ndarray:
    """The frames of the input (at ``fps_in``) that lie in the predicted span ``(t, t + horizon / fps_model]``,
    ``t = frame_model / fps_model``, and within its ``n_in`` frames."""
    t0, t1 = frame_model / fps_model, (frame_model + horizon) / fps_model
    first, last = int(np.floor(t0 * fps_in + ON_FRAME)) + 1, int(np.floor(t1 * fps_in + ON_FRAME))
    return np.arange(first, min(last, n_in - 1) + 1)


def _past_from_clip(args: argparse.Namespace, rep: str, history: int, fps_model: float | None) -> dict:
    """The observed window (and the ground truth after it) from a clip, in the model's representation and on its
    frame grid: the clip is resampled to the model's rate (:func:`humanpred.data.resample.resample`; untouched
    at the same rate), ``--at`` counts frames of the clip at its own rate, and the window ends at the last model
    frame at or before that time."""
    from humanpred.data.rates import same_rate
    from humanpred.data.resample import filter_description, resample

    data = open_clip_data(args.data, rep, args.fps, args.override_fps)
    k = trajectory_index(data.names, args.trajectory)
    traj_in, fps_in = data.trajectories[k], data.fps
    fps_m = fps_model or fps_in
    at_in = parse_at(args.at, fps_in)
    one_rate = same_rate(fps_in, fps_m)
    traj = traj_in if one_rate else resample(traj_in, fps_in, fps_m)
    at = at_in if one_rate else int(np.floor(at_in * fps_m / fps_in + ON_FRAME))
    if not (0 <= at_in < len(traj_in) and history - 1 <= at < len(traj)):
        need = int(np.ceil((history - 1) * fps_in / fps_m))
        raise InputError(
            f"--at {args.at} is frame {at_in}; {data.names[k]} has {len(traj_in)} frames and the model needs "
            f"{history} observed frames, so use a frame in [{need}, {len(traj_in) - 1}]"
        )
    horizon = args.horizon.frames(fps_m)
    if one_rate:  # the input's frames are the model's
        frames_in = np.arange(at + 1, min(at + horizon, len(traj_in) - 1) + 1)
        times_in = (frames_in - at) / fps_m
    else:
        frames_in = input_grid(at, horizon, fps_m, fps_in, len(traj_in))
        times_in = frames_in / fps_in - at / fps_m
    source = {"data": str(args.data), "whole_clip": Path(args.data).suffix != ".npz",
              "trajectory": data.names[k], "frame": at, "input_frame": at_in, "input_fps": fps_in,
              "time_s": at_in / fps_in, "fps_given": args.fps, "override_fps": bool(args.override_fps),
              "resample": None if one_rate else filter_description(fps_in, fps_m)}
    return {"past": traj[at - history + 1 : at + 1], "truth": traj[at + 1 : at + 1 + horizon],
            "truth_input_grid": traj_in[frames_in], "times_input_grid": times_in,
            "frame": at, "trajectory": data.names[k], "fps": fps_in, "source": source,
            "goal_data": data.goals[k] if data.goals is not None else None}


def on_input_grid(past: np.ndarray, states: np.ndarray, fps_model: float, times: np.ndarray) -> np.ndarray:
    """The prediction ``states`` (D, d) at ``times`` (n,) s after the last observed state: the cubic spline
    through the past and the prediction on the model's grid (:func:`humanpred.data.resample.spline_at`)."""
    from humanpred.data.resample import spline_at

    track = np.vstack([past, states])
    grid = np.arange(-(len(past) - 1), len(states) + 1) / fps_model
    return spline_at(track, grid, times)


def _goal(args: argparse.Namespace, rep: str, clip: dict, horizon: int) -> np.ndarray | None:
    """``--goal``, or with ``--goal-from-data`` the true goal coordinates at the last predicted step."""
    from humanpred.representation import goal_of

    if args.goal:
        return _parse_vector(args.goal, "--goal")
    if not args.goal_from_data:
        return None
    if not clip:
        raise InputError("--goal-from-data needs --data CLIP --at FRAME")
    if len(clip["truth"]) < horizon:
        raise InputError(f"the clip ends {len(clip['truth'])} model frames after --at; --goal-from-data needs "
                         f"{horizon} (the true state at the last predicted step)")
    return goal_of(rep, clip["truth"][-1])


def _arrays(rep: str, fps: float | None, past: np.ndarray, states: np.ndarray, var: np.ndarray,
            clip: dict) -> dict[str, np.ndarray]:
    """What the prediction file holds: the prediction (and truth) on the model's grid, and on the input's."""
    from humanpred.representation import joint_positions

    arrays = {"states": states, "gp_var": var, "past": past}
    if fps:
        arrays["times"] = np.arange(1, len(states) + 1) / fps
    if clip:
        times = clip["times_input_grid"]
        arrays["times_input_grid"] = times
        one_rate = clip["source"]["resample"] is None
        arrays["states_input_grid"] = states[:len(times)].copy() if one_rate else \
            on_input_grid(past, states, fps or clip["fps"], times)
        if len(clip["truth"]):
            arrays["truth"] = clip["truth"]
        if len(clip["truth_input_grid"]):
            arrays["truth_input_grid"] = clip["truth_input_grid"]
    if rep != "state":
        for grid in ("", "_input_grid"):
            if f"states{grid}" in arrays:
                for joint, pos in joint_positions(rep, arrays[f"states{grid}"]).items():
                    arrays[f"{joint}_position{grid}"] = pos
    return arrays


def _report(args: argparse.Namespace, rep: str, arrays: dict, clip: dict, horizon: int, fps: float | None,
            dt: float, result: Any, out: Path) -> None:
    """The lines ``predict`` prints: what was predicted, the wrist at the end and its error, the solver's state."""
    from humanpred.representation import joint_positions

    span = f"{horizon / fps:.4g} s at {format_rate(fps)}" if fps else f"{horizon} steps"
    where = f" after frame {clip['frame']} of {clip['trajectory']}" if clip else ""
    if clip and clip["source"]["resample"] is not None:
        where += f" (frame {clip['source']['input_frame']} at {format_rate(clip['fps'])}, resampled)"
    print(f"{args.method}: predicted {horizon} states ({span}){where} in {dt * 1000:.1f} ms; wrote {out}")
    if "wrist_position" in arrays:
        w = arrays["wrist_position"][-1]
        print(f"wrist at the last step: {w[0]:.3f}, {w[1]:.3f}, {w[2]:.3f} m (reach frame)")
        if "truth" in arrays and len(arrays["truth"]) == horizon:
            err = np.linalg.norm(joint_positions(rep, arrays["truth"])["wrist"] - arrays["wrist_position"], axis=1)
            print(f"wrist error vs the clip: mean {err.mean() * 100:.1f} cm, last step {err[-1] * 100:.1f} cm")
    if result is not None:
        print(f"trajopt: success={result.success} cost={result.cost:.4g} "
              f"violation={result.constraint_violation['max']:.2g} ({result.message})")
    if args.json:
        print(f"wrote {args.json}")


def _observed(args: argparse.Namespace, dyn: Any, rep: str, fps: float | None) -> tuple[np.ndarray, dict]:
    """(past states (T, d) on the model's grid, the clip's window or {} for --past)."""
    if (args.past is None) == (args.data is None):
        raise InputError("give either --past FILE or --data CLIP --at FRAME")
    clip: dict = {}
    if args.past is not None:
        past = _read_states(Path(args.past))
    else:
        if args.at is None:
            raise InputError("--data needs --at FRAME_OR_SECONDS (the last observed frame)")
        clip = _past_from_clip(args, rep, dyn.history, fps)
        past = clip["past"]
    if past.ndim != 2 or past.shape[1] != dyn.dim_:
        raise InputError(f"past states have shape {past.shape}; the model ({rep}) needs (T, {dyn.dim_})")
    if len(past) < dyn.history:
        raise InputError(f"{len(past)} past states given; the model needs its history of {dyn.history}")
    return past, clip


def cmd_predict(args: argparse.Namespace) -> int:
    from humanpred._io import OutputBatch, atomic_savez, check_outputs
    from humanpred.cli._safety import check_horizon
    from humanpred.dynamics.gp import GPDynamics
    from humanpred.evaluation.report import save_json
    from humanpred.predictors import from_dynamics

    check_outputs({"--out": args.out, "--json": args.json}, [args.model, args.past, args.data])
    dyn = GPDynamics.load(args.model)
    extra = dyn.extra_
    rep = extra.get("representation", "state")
    fps = float(extra.get("fps", 0.0)) or None
    horizon = args.horizon.frames(fps)
    check_horizon(horizon, [args.method, "gp_multistep"])  # the GP variance is rolled out too
    past, clip = _observed(args, dyn, rep, fps)
    predictor = from_dynamics(args.method, dyn, representation=rep)
    goal = _goal(args, rep, clip, horizon)
    if predictor.uses_goal and goal is None:
        raise InputError(f"method {args.method} needs a goal: --goal x,y,z or --goal-from-data")
    t0 = time.perf_counter()
    prediction = predictor.predict_result(past, horizon, goal)
    dt = time.perf_counter() - t0
    _, var = dyn.rollout(past, horizon)
    header = {"format": "humanpred.prediction", "format_version": 1, "method": args.method,
              "representation": rep, "fps": fps, "horizon": horizon,
              "horizon_s": horizon / fps if fps else None, "history": dyn.history,
              "state_names": extra.get("state_names"), "model": str(args.model),
              "data": None if args.data is None else str(args.data), "trajectory": clip.get("trajectory"),
              "frame": clip.get("frame"), "source": clip.get("source"),
              "goal": None if goal is None else goal.tolist()}
    result = prediction.solver
    if result is not None:
        header["trajopt"] = {"success": bool(result.success), "message": result.message, "cost": result.cost,
                             "constraint_violation": result.constraint_violation, "n_iter": result.n_iter}
    arrays = _arrays(rep, fps, past, prediction.states, var, clip)
    arrays["header"] = np.array(json.dumps(header))
    out = Path(args.out)
    with OutputBatch() as batch:  # --out and --json are replaced together, or neither
        atomic_savez(batch.stage(out), arrays)
        if args.json:
            save_json({**header, "states": prediction.states.tolist(), "gp_var": var.tolist()},
                      batch.stage(args.json))
    _report(args, rep, arrays, clip, horizon, fps, dt, result, out)
    return 0


PREDICTION_FILE = """the prediction file (.npz): header (JSON: method, representation, fps and horizon / horizon_s
of the model's grid, source: the clip, trajectory, frame at the model's rate and input_frame at the input's),
states (D, d) on the model's grid at times (D,) s after the last observed frame, states_input_grid and
times_input_grid: the same prediction interpolated (cubic spline) onto the input's frames in that span,
truth / truth_input_grid: the clip's frames there, <joint>_position[_input_grid] (m), gp_var, past (T, d)"""


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``humanpred predict``."""
    from humanpred.cli.sources import add_override_fps

    p = _add(sub, "predict", "Load a model, take past states (a file, or a clip at a frame), predict, write npz.",
             "humanpred predict --model model.npz --data clip.amc --at 1.2s --method ja_trajopt --goal-from-data "
             "--out prediction.npz\n  humanpred predict --model model.npz --past past.npy --out prediction.npz"
             f"\n\n{PREDICTION_FILE}")
    p.add_argument("--model", required=True, help="model written by `humanpred fit`")
    p.add_argument("--past", default=None, help="past states on the model's frame grid, (T, d) as .npy, .csv or "
                   "whitespace text")
    p.add_argument("--data", default=None, help="a clip (ASF/AMC, BVH, CSV, dataset .npz, synthetic-reaches) at any "
                   "frame rate: resampled to the model's")
    p.add_argument("--at", default=None, help="last observed frame of --data: a frame index at the clip's own rate, "
                   "or seconds (1.5s)")
    p.add_argument("--trajectory", default=None, help="which trajectory of --data (name or index; default 0)")
    p.add_argument("--fps", type=float, default=None, help="frame rate of --data when the file has none")
    add_override_fps(p)
    p.add_argument("--goal-from-data", action="store_true",
                   help="goal = the true wrist (or state) of --data at the last predicted step")
    p.add_argument("--method", default="gp_multistep", help="gp_multistep (default), gp_trajopt, ja_trajopt, ...")
    p.add_argument("--goal", default=None, help="goal of goal-informed methods, comma-separated (x,y,z)")
    p.add_argument("--horizon", type=steps_or_seconds("--horizon"), default=str(HORIZON),
                   help=f"D, predicted steps of the model's grid (default {HORIZON}), or seconds (1s)")
    p.add_argument("--out", required=True, help="prediction file to write (.npz)")
    p.add_argument("--json", default=None, help="also write the prediction as JSON here")
    p.set_defaults(func=cmd_predict)
    return p
