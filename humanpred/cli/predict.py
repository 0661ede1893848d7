"""``humanpred predict``: load a model, take past states (a file, or a clip at a frame), predict, write npz."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from humanpred.cli.common import _add, _parse_vector
from humanpred.dynamics.presets import HORIZON
from humanpred.errors import InputError


def _read_states(path: Path) -> np.ndarray:
    from humanpred.cli._safety import read_past

    return read_past(path)


def parse_at(text: str, fps: float) -> int:
    """``--at``: a frame index ("180") or a time in seconds ("1.5s") -> frame index."""
    t = text.strip().lower()
    try:
        return int(round(float(t[:-1]) * fps)) if t.endswith("s") else int(t)
    except ValueError:
        raise InputError(f"--at must be a frame index (e.g. 180) or seconds (e.g. 1.5s), got {text!r}") from None


def _past_from_clip(args: argparse.Namespace, rep: str, history: int, fps_model: float | None) -> dict:
    """The observed window (and the ground truth after it) from a clip, in the model's representation."""
    from humanpred.data.sources import open_dataset

    # a clip file is read whole (not cut into reaches), so that --at counts frames of the file
    whole = Path(args.data).exists() and Path(args.data).suffix != ".npz"
    data = open_dataset(args.data, rep, fps=args.fps, **({"reaches": False} if whole else {}))
    if data.representation != rep:
        raise InputError(f"{args.data} holds {data.representation} data; the model was fitted on {rep}")
    if fps_model and abs(data.fps - fps_model) > 1e-6:
        raise InputError(
            f"{args.data} is at {data.fps:g} Hz but the model was fitted at {fps_model:g} Hz; resample the clip "
            "or fit a model at this rate"
        )
    names = data.names
    if args.trajectory is None:
        k = 0
    elif args.trajectory in names:
        k = names.index(args.trajectory)
    else:
        try:
            k = int(args.trajectory)
            names[k]
        except (ValueError, IndexError):
            from humanpred.errors import UnknownNameError

            raise UnknownNameError("trajectory", args.trajectory, names) from None
    traj = data.trajectories[k]
    at = parse_at(args.at, data.fps)
    if not history - 1 <= at < len(traj):
        raise InputError(
            f"--at {args.at} is frame {at}; {names[k]} has {len(traj)} frames and the model needs "
            f"{history} observed frames, so use a frame in [{history - 1}, {len(traj) - 1}]"
        )
    truth = traj[at + 1 : at + 1 + args.horizon]
    return {"past": traj[at - history + 1 : at + 1], "truth": truth, "frame": at, "trajectory": names[k],
            "fps": data.fps, "goal_data": data.goals[k] if data.goals is not None else None}


def cmd_predict(args: argparse.Namespace) -> int:
    from humanpred._io import OutputBatch, atomic_savez, check_outputs
    from humanpred.cli._safety import check_horizon
    from humanpred.dynamics.gp import GPDynamics
    from humanpred.evaluation.report import save_json
    from humanpred.predictors import from_dynamics
    from humanpred.representation import goal_of, joint_positions

    check_horizon(args.horizon, [args.method, "gp_multistep"])  # the GP variance is rolled out too
    check_outputs({"--out": args.out, "--json": args.json}, [args.model, args.past, args.data])
    dyn = GPDynamics.load(args.model)
    extra = dyn.extra_
    rep = extra.get("representation", "state")
    fps = float(extra.get("fps", 0.0)) or None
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
    predictor = from_dynamics(args.method, dyn, representation=rep)
    goal = None
    if args.goal:
        goal = _parse_vector(args.goal, "--goal")
    elif args.goal_from_data:
        if not clip:
            raise InputError("--goal-from-data needs --data CLIP --at FRAME")
        if len(clip["truth"]) < args.horizon:
            raise InputError(f"the clip ends {len(clip['truth'])} frames after --at; --goal-from-data needs "
                             f"{args.horizon} (the true state at the last predicted step)")
        goal = goal_of(rep, clip["truth"][-1])
    if predictor.uses_goal and goal is None:
        raise InputError(f"method {args.method} needs a goal: --goal x,y,z or --goal-from-data")
    t0 = time.perf_counter()
    prediction = predictor.predict_result(past, args.horizon, goal)
    states = prediction.states
    dt = time.perf_counter() - t0
    _, var = dyn.rollout(past, args.horizon)
    header = {"format": "humanpred.prediction", "format_version": 1, "method": args.method,
              "representation": rep, "fps": fps, "horizon": args.horizon, "history": dyn.history,
              "state_names": extra.get("state_names"), "model": str(args.model),
              "data": None if args.data is None else str(args.data), "trajectory": clip.get("trajectory"),
              "frame": clip.get("frame"), "goal": None if goal is None else goal.tolist()}
    result = prediction.solver
    if result is not None:
        header["trajopt"] = {"success": bool(result.success), "message": result.message, "cost": result.cost,
                             "constraint_violation": result.constraint_violation, "n_iter": result.n_iter}
    arrays = {"states": states, "gp_var": var, "past": past}
    if rep != "state":
        for joint, pos in joint_positions(rep, states).items():
            arrays[f"{joint}_position"] = pos
    if clip and len(clip["truth"]):
        arrays["truth"] = clip["truth"]
    arrays["header"] = np.array(json.dumps(header))
    out = Path(args.out)
    with OutputBatch() as batch:  # --out and --json are replaced together, or neither
        atomic_savez(batch.stage(out), arrays)
        if args.json:
            save_json({**header, "states": states.tolist(), "gp_var": var.tolist()}, batch.stage(args.json))
    span = f"{args.horizon / fps:.3g} s" if fps else f"{args.horizon} steps"
    where = f" after frame {clip['frame']} of {clip['trajectory']}" if clip else ""
    print(f"{args.method}: predicted {args.horizon} states ({span}){where} in {dt * 1000:.1f} ms; wrote {out}")
    if "wrist_position" in arrays:
        w = arrays["wrist_position"][-1]
        print(f"wrist at the last step: {w[0]:.3f}, {w[1]:.3f}, {w[2]:.3f} m (reach frame)")
        if "truth" in arrays and len(arrays["truth"]) == args.horizon:
            err = np.linalg.norm(joint_positions(rep, arrays["truth"])["wrist"] - arrays["wrist_position"], axis=1)
            print(f"wrist error vs the clip: mean {err.mean() * 100:.1f} cm, last step {err[-1] * 100:.1f} cm")
    if result is not None:
        print(f"trajopt: success={result.success} cost={result.cost:.4g} "
              f"violation={result.constraint_violation['max']:.2g} ({result.message})")
    if args.json:
        print(f"wrote {args.json}")
    return 0




def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``humanpred predict``."""
    p = _add(sub, "predict", "Load a model, take past states (a file, or a clip at a frame), predict, write npz.",
             "humanpred predict --model model.npz --data clip.amc --at 1.2s --method ja_trajopt --goal-from-data "
             "--out prediction.npz\n  humanpred predict --model model.npz --past past.npy --out prediction.npz")
    p.add_argument("--model", required=True, help="model written by `humanpred fit`")
    p.add_argument("--past", default=None, help="past states, (T, d) as .npy, .csv or whitespace text")
    p.add_argument("--data", default=None, help="a clip (ASF/AMC, BVH, CSV, dataset .npz, synthetic-reaches)")
    p.add_argument("--at", default=None, help="last observed frame of --data: a frame index or seconds (1.5s)")
    p.add_argument("--trajectory", default=None, help="which trajectory of --data (name or index; default 0)")
    p.add_argument("--fps", type=float, default=None, help="frame rate of --data when the file has none")
    p.add_argument("--goal-from-data", action="store_true",
                   help="goal = the true wrist (or state) of --data at the last predicted step")
    p.add_argument("--method", default="gp_multistep", help="gp_multistep (default), gp_trajopt, ja_trajopt, ...")
    p.add_argument("--goal", default=None, help="goal of goal-informed methods, comma-separated (x,y,z)")
    p.add_argument("--horizon", type=int, default=HORIZON, help=f"D, predicted steps (default {HORIZON})")
    p.add_argument("--out", required=True, help="prediction file to write (.npz)")
    p.add_argument("--json", default=None, help="also write the prediction as JSON here")
    p.set_defaults(func=cmd_predict)
    return p
