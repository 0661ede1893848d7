"""``humanpred stream``: replay a clip frame by frame (or take frames live over a local socket) through the
OnlinePredictor; print latency percentiles per stage; write the predictions and a JSON summary.

:mod:`humanpred.cli.app` registers it with :func:`add_parser`. The message schema of ``--listen`` and
``--publish`` is in :mod:`humanpred.online.protocol`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from humanpred.dynamics.presets import HORIZON
from humanpred.errors import InputError, UnknownNameError

EXAMPLE = """examples:
  humanpred fit --data synthetic-reaches --representation wrist --max-windows 300 --out wrist.npz
  humanpred stream --model wrist.npz --data synthetic-reaches --trajectory 50 --distractors 4 \\
      --json stream.json --out stream.npz
  humanpred stream --model ja.npz --data $HUMANPRED_DATA/hdm05_reach/... --goals goals.csv --realtime
  humanpred stream --model wrist.npz --listen 127.0.0.1:5555 --publish 127.0.0.1:5556 --goals goals.csv
"""


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``stream`` subcommand; its ``func`` takes the Namespace and returns the exit code."""
    help_ = "Online prediction: replay a clip (or take frames live) and predict every few frames."
    p = subparsers.add_parser("stream", help=help_, description=help_, epilog=EXAMPLE,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", required=True, help="model written by `humanpred fit` (wrist, arm or joint_angles)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", help="a clip (ASF/AMC, BVH, C3D, CSV, folder), a dataset .npz or synthetic-reaches")
    src.add_argument("--listen", metavar="HOST:PORT", help="take frames live as JSON lines (127.0.0.1 only)")
    p.add_argument("--trajectory", default=None, help="which clip / trajectory of --data (name or index; default 0)")
    p.add_argument("--fps", type=float, default=None, help="frame rate of --data when the file has none")
    p.add_argument("--goals", default=None, help="candidate goals: CSV, one x,y,z a line, metres, reach frame")
    p.add_argument("--distractors", type=int, default=0, help="with a dataset source and no --goals: its true "
                   "goal plus this many distractors 0.2-0.4 m away (seeded by --seed)")
    p.add_argument("--seed", type=int, default=0, help="seed of the distractors (default 0)")
    p.add_argument("--frame", default="first", choices=["first", "identity"], help="reach frame of --listen "
                   "frames: fixed at the first frame from the pelvis and hips (default), or identity (the frames "
                   "are already in the model's reach frame)")
    p.add_argument("--every", type=int, default=4, help="a prediction every N frames (default 4)")
    p.add_argument("--horizon", type=int, default=HORIZON, help=f"D, predicted steps (default {HORIZON})")
    p.add_argument("--tau", type=float, default=None, help="temperature of the cost likelihood (default: the "
                   "library's)")
    p.add_argument("--goal-likelihood", default="auto", choices=["auto", "endpoint", "cost", "endpoint+cost"],
                   help="goal likelihood: the model file's learned endpoint model, Dragan & Srinivasa's over eq. (5) "
                   "costs, or both; auto (default) = endpoint when the model file has one (fitted on reaching data)")
    p.add_argument("--sync-goals", action="store_true", help="goal inference in line every 12 frames instead of "
                   "in a worker (deterministic)")
    p.add_argument("--goal-worker", default="auto", choices=["thread", "process", "auto"],
                   help="the goal-inference worker: auto (default): a forked process, which does not share "
                   "Python's interpreter lock with the frames' IK (Linux), unless another thread runs (e.g. "
                   "--publish's or --serve's), then a thread; or process, or thread")
    p.add_argument("--realtime", action="store_true", help="replay at the clip's real rate")
    p.add_argument("--serve", action="store_true", help="live meshcat viewer on 127.0.0.1 while streaming")
    p.add_argument("--publish", metavar="HOST:PORT", default=None, help="send each prediction as a JSON line "
                   "to clients connected here (127.0.0.1 only)")
    p.add_argument("--out", default=None, help="write the predictions here (.npz + JSON header)")
    p.add_argument("--json", default=None, help="write the summary JSON here")
    p.add_argument("--quiet", action="store_true", help="no per-prediction lines")
    p.set_defaults(func=run)
    return p


def read_goals(path: str) -> np.ndarray:
    """(K, 3) goals from a CSV of x,y,z lines (metres); '#' comments and blank lines skipped."""
    from humanpred.online.goals import check_goals

    f = Path(path)
    if not f.is_file():
        raise InputError(f"{f}: no such goals file (one x,y,z a line, metres)")
    rows = []
    for n, line in enumerate(f.read_text().splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        try:
            v = [float(x) for x in line.replace(";", ",").split(",")]
        except ValueError:
            raise InputError(f"{f}:{n}: not numbers: {line!r}; expected x,y,z in metres") from None
        if len(v) != 3:
            raise InputError(f"{f}:{n}: {len(v)} values; expected x,y,z in metres")
        rows.append(v)
    return check_goals(rows, f"goals in {f}")


def _pick(names: list[str], which: str | None) -> int:
    if which is None:
        return 0
    if which in names:
        return names.index(which)
    try:
        k = int(which)
        names[k]
        return k
    except (ValueError, IndexError):
        raise UnknownNameError("trajectory", which, names) from None


def _source(args: argparse.Namespace, rep: str) -> dict[str, Any]:
    """The frames of --data and what comes with them (reach frame, true goal)."""
    from humanpred.data.sources import BUILTIN, open_dataset
    from humanpred.online.replay import clip_frames, state_frames

    spec = str(args.data)
    if spec in BUILTIN or spec.endswith(".npz"):
        data = open_dataset(spec, rep, fps=args.fps, seed=args.seed)
        if data.representation != rep:
            raise InputError(f"{spec} holds {data.representation} data; the model was fitted on {rep}")
        k = _pick(data.names, args.trajectory)
        return {"frames": list(state_frames(rep, data.trajectories[k], data.fps)), "reach_frame": (np.zeros(3),
                np.eye(3)), "goal": None if data.goals is None else data.goals[k], "name": data.names[k],
                "fps": data.fps}
    from humanpred.data.mocap import load_clips

    clips = load_clips(spec, fps=args.fps)
    k = _pick([c.name for c in clips], args.trajectory)
    return {"frames": list(clip_frames(clips[k])), "reach_frame": None, "goal": None, "name": clips[k].name,
            "fps": clips[k].fps}


def _goals(args: argparse.Namespace, src: dict[str, Any]) -> np.ndarray | None:
    from humanpred.online.goals import distractor_goals

    if args.goals:
        return read_goals(args.goals)
    if args.distractors > 0:
        if src.get("goal") is None:
            raise InputError("--distractors needs a dataset source with goals (synthetic-reaches or a dataset "
                             ".npz); give --goals goals.csv for clips and live streams")
        return distractor_goals(np.asarray(src["goal"]), args.distractors, np.random.default_rng(args.seed))
    return None


def _write_out(path: str, preds: list, header: dict[str, Any], K: int) -> None:
    from humanpred.data.dataset import atomic_savez

    ok = [p for p in preds if p.ok]
    D, d = (ok[0].states.shape if ok else (0, 0))
    n = len(preds)
    states = np.full((n, D, d), np.nan)
    wrist = np.full((n, D, 3), np.nan)
    var = np.full((n, D), np.nan)
    post = np.full((n, K), np.nan)
    age = np.full(n, np.nan)
    for i, p in enumerate(preds):
        if p.ok:
            states[i], var[i], wrist[i] = p.states, p.variance, p.joints["wrist"]
        if p.goal_posterior is not None:
            post[i], age[i] = p.goal_posterior, p.posterior_age_s
    arrays = {"frame": np.array([p.frame for p in preds]), "t": np.array([p.t for p in preds]),
              "ok": np.array([p.ok for p in preds]), "states": states, "variance": var, "wrist_position": wrist,
              "goal_posterior": post, "posterior_age_s": age,
              "header": np.array(json.dumps({"format": "humanpred.stream", "format_version": 1, **header}))}
    atomic_savez(Path(path), arrays)


def run(args: argparse.Namespace) -> int:
    from humanpred.dynamics.gp import GPDynamics
    from humanpred.evaluation.report import save_json
    from humanpred.online.goals import DEFAULT_TAU
    from humanpred.online.predictor import OnlinePredictor
    from humanpred.online.protocol import FrameServer, Publisher, prediction_message

    dyn = GPDynamics.load(args.model)
    rep = dyn.extra_.get("representation", "state")
    fps = float(dyn.extra_.get("fps") or 0) or None
    src: dict[str, Any] = {"reach_frame": (np.zeros(3), np.eye(3)) if args.frame == "identity" else None,
                           "name": f"live {args.listen}"}
    if args.data is not None:
        src = _source(args, rep)
    goals = _goals(args, src)
    online = OnlinePredictor(dyn, goals=goals, every=args.every, reach_frame=src["reach_frame"], horizon=args.horizon,
                             fps=fps, tau=args.tau or DEFAULT_TAU, threaded=not args.sync_goals,
                             goal_likelihood=args.goal_likelihood, goal_worker=args.goal_worker)
    if goals is not None:
        print(f"goal inference over {len(goals)} goals: {online.goal_likelihood} likelihood")
    publisher = Publisher(args.publish) if args.publish else None
    live = None
    if args.serve:
        from humanpred.viewer.live import LiveView

        live = LiveView(rep, goals)
        print(f"live viewer: {live.url}")
    server = FrameServer(args.listen) if args.listen else None
    if server is not None:
        print(f"listening for frames on {server.address[0]}:{server.address[1]}", flush=True)
    preds = []
    t_wall0 = time.perf_counter()

    def frames():
        if server is None:
            yield from (("frame", f, t) for f, t in src["frames"])
            return
        for msg in server.messages():
            if msg["type"] == "reset":
                yield "reset", None, None
            else:
                yield "frame", msg.get("landmarks", msg.get("q")), float(msg["t"])

    try:
        t_first = None
        for kind, frame, t in frames():
            if kind == "reset":
                online.reset()
                continue
            if args.realtime and server is None:
                t_first = t if t_first is None else t_first
                delay = (t - t_first) - (time.perf_counter() - t_wall0)
                if delay > 0:
                    time.sleep(delay)
            pred = online.push(frame, t)
            if pred is None:
                continue
            preds.append(pred)
            if publisher is not None:
                publisher.send(prediction_message(pred, online.fps))
            if live is not None:
                live.update(pred, online.goals)
            if not args.quiet and pred.ok and pred.frame % (8 * args.every) == args.every - 1:
                post = "" if pred.goal_posterior is None else " posterior " + " ".join(
                    f"{x:.2f}" for x in pred.goal_posterior) + f" (age {1e3 * pred.posterior_age_s:.0f} ms)"
                print(f"frame {pred.frame:5d} t={pred.t:6.3f}s wrist@+{args.horizon}: "
                      f"{np.array2string(pred.joints['wrist'][-1], precision=3)}{post}")
        online.wait_for_posterior(timeout_s=5.0)
    finally:
        online.stop()
        if server is not None:
            server.close()
        if publisher is not None:
            publisher.close()
        if live is not None:
            live.close()
    wall = time.perf_counter() - t_wall0
    lat = online.latency_summary()
    n_ok = sum(p.ok for p in preds)
    print(f"{src['name']}: {online.n_frames} frames, {len(preds)} predictions ({n_ok} with enough history) "
          f"in {wall:.2f} s")
    if online.goal_worker_kind is not None:
        print(f"goal inference in a worker {online.goal_worker_kind}")
    if online.goal_error is not None:
        print(f"warning: {online.goal_error}; the goal posterior kept its last good refresh", file=sys.stderr)
    print(f"{'stage':>15} {'p50 ms':>8} {'p99 ms':>8} {'n':>6}")
    for k, v in lat.items():
        print(f"{k:>15} {v['p50']:8.2f} {v['p99']:8.2f} {v['n']:6d}")
    if online.buffer.rejected:
        print("frames not used: " + ", ".join(f"{n} ({why})" for why, n in online.buffer.rejected.items()))
    K = 0 if goals is None else len(goals)
    summary = {"latency_ms": {k: {"p50": v["p50"], "p99": v["p99"]} for k, v in lat.items()},
               "goals": [] if online.goals is None else np.asarray(online.goals).tolist(),
               "predictions": [{"frame": p.frame, "t": p.t,
                                "goal_posterior": None if p.goal_posterior is None else p.goal_posterior.tolist()}
                               for p in preds],
               "model": str(args.model), "source": src["name"], "representation": rep, "fps": online.fps,
               "every": args.every, "horizon": args.horizon, "n_frames": online.n_frames, "wall_s": wall,
               "goal_likelihood": online.goal_likelihood}
    if args.out:
        _write_out(args.out, preds, {k: summary[k] for k in ("model", "source", "representation", "fps", "every",
                                                               "horizon", "goals")}, K)
        print(f"wrote {args.out}")
    if args.json:
        save_json(summary, args.json)
        print(f"wrote {args.json}")
    return 0
