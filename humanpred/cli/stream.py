"""``humanpred stream``: replay a clip frame by frame (or serve frames live over local sockets) through the
OnlinePredictor; print latency percentiles per stage; write the predictions as they are made and a JSON summary.

:mod:`humanpred.cli.app` registers it with :func:`add_parser`. The message schema of ``--listen`` and
``--publish`` is in :mod:`humanpred.online.protocol`, the server in :mod:`humanpred.online.server`.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import numpy as np

from humanpred._validation import check_positive
from humanpred.cli.common import steps_or_seconds, trajectory_index
from humanpred.data.loaders.landmark_map import CLI_OPTION
from humanpred.data.loaders.naming_options import LANDMARKS_HELP, landmarks_option
from humanpred.dynamics.presets import HORIZON
from humanpred.errors import InputError
from humanpred.online.buffer import DEFAULT_MAX_JUMP_S
from humanpred.online.plausibility import WORKSPACE_M
from humanpred.online.replan import METHODS
from humanpred.online.server import IDLE_TIMEOUT_S

EXAMPLE = """examples:
  humanpred fit --data synthetic-reaches --representation wrist --max-windows 300 --out wrist.npz
  humanpred stream --model wrist.npz --data synthetic-reaches --trajectory 50 --distractors 4 \\
      --json stream.json --out stream.jsonl
  humanpred stream --model ja.npz --data $HUMANPRED_DATA/hdm05_reach/... --goals goals.csv --realtime
  humanpred stream --model wrist.npz --listen 127.0.0.1:5555 --publish 127.0.0.1:5556 --goals goals.csv
  humanpred stream --model wrist30.npz --lsl Vicon --landmarks wrist=RWRA,elbow=RELB --horizon 1s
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
    src.add_argument("--lsl", metavar="NAME", help="take frames from the Lab Streaming Layer stream NAME (channel "
                     "labels <landmark>_x/_y/_z, metres; extra [lsl])")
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
    p.add_argument("--horizon", type=steps_or_seconds("--horizon"), default=str(HORIZON), help=f"D, predicted "
                   f"steps of the model's grid (default {HORIZON}), or seconds (1s: D = the model's rate)")
    p.add_argument("--rate", type=float, default=None, metavar="HZ", help="with --data: replay the clip resampled to "
                   "HZ (a device at that rate; anti-aliased as --rate of fit); any input rate is resampled to the "
                   "model's on the way in (--listen and --lsl take the rate the frames come at)")
    p.add_argument(CLI_OPTION, type=landmarks_option, default=None, metavar="FILE|landmark=NAME,...",
                   help=LANDMARKS_HELP + "; with --listen the names of the frames' landmarks, with --lsl the stems of "
                   "the channel labels (NAME_x, NAME_y, NAME_z); names outside the map and the canonical ones are "
                   "ignored with one warning a session")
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
    p.add_argument("--method", default="multistep", choices=METHODS,
                   help="what each prediction is: multistep (default), the GP's goal-free rollout; ja_trajopt "
                   "(joint-angle model) or gp_trajopt (wrist/arm model), eq. (5) re-planned to the most probable goal, "
                   "warm-started from the last plan (needs --goals or --distractors)")
    p.add_argument("--realtime", action="store_true", help="replay at the clip's real rate")
    p.add_argument("--serve", action="store_true", help="live meshcat viewer on 127.0.0.1 while streaming")
    p.add_argument("--publish", metavar="HOST:PORT", default=None, help="send each prediction as a JSON line "
                   "to clients connected here (127.0.0.1 only)")
    p.add_argument("--publish-lsl", metavar="NAME", default=None, help="publish each prediction as a sample of the "
                   "LSL stream NAME (D x 3 wrist positions, K goal probabilities, ok; see humanpred.online.lsl)")
    p.add_argument("--once", action="store_true", help="with --listen: stop when the first source's session "
                   "ends (default: serve until Ctrl-C or SIGTERM)")
    p.add_argument("--sources", type=int, default=1, metavar="N", help="with --listen: N clients may stream "
                   "frames at once, each its own session and predictor (default 1)")
    p.add_argument("--keep-backlog", action="store_true", help="with --listen: predict from every frame in order "
                   "(deterministic; predictions fall behind when frames come faster than they are processed). "
                   "Default: drop the frames queued before the newest window, counted as skipped")
    p.add_argument("--idle-timeout", type=float, default=IDLE_TIMEOUT_S, metavar="S", help="with --listen: close "
                   f"a connection that sends no complete line for S seconds (default {IDLE_TIMEOUT_S:g})")
    p.add_argument("--max-jump", type=float, default=DEFAULT_MAX_JUMP_S, metavar="S", help="a step in t longer "
                   f"than S seconds, either way, starts a new segment (default {DEFAULT_MAX_JUMP_S:g})")
    p.add_argument("--workspace", type=float, default=WORKSPACE_M, metavar="M", help="a landmark more than M "
                   f"metres from the world origin along any axis makes its frame a dropout (default {WORKSPACE_M:g})")
    p.add_argument("--out", default=None, help="append each prediction here as it is made (JSON lines, the "
                   "--publish messages)")
    p.add_argument("--json", default=None, help="write the summary JSON here (counts and latencies)")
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


def _source(args: argparse.Namespace, rep: str) -> dict[str, Any]:
    """The frames of --data and what comes with them (reach frame, true goal)."""
    from humanpred.data.sources import BUILTIN, open_dataset
    from humanpred.online.replay import clip_frames, resampled_frames, state_frames

    spec = str(args.data)
    if spec in BUILTIN or spec.endswith(".npz"):
        data = open_dataset(spec, rep, fps=args.fps, seed=args.seed)
        if data.representation != rep:
            raise InputError(f"{spec} holds {data.representation} data; the model was fitted on {rep}")
        k = trajectory_index(data.names, args.trajectory)
        frames = list(state_frames(rep, data.trajectories[k], data.fps))
        return {"frames": resampled_frames(frames, data.fps, args.rate), "reach_frame": (np.zeros(3), np.eye(3)),
                "goal": None if data.goals is None else data.goals[k], "name": data.names[k],
                "fps": args.rate or data.fps}
    from humanpred.data.mocap import load_clips

    clips = load_clips(spec, fps=args.fps, landmarks=args.landmarks)
    k = trajectory_index([c.name for c in clips], args.trajectory)
    return {"frames": resampled_frames(list(clip_frames(clips[k])), clips[k].fps, args.rate), "reach_frame": None,
            "goal": None, "name": clips[k].name, "fps": args.rate or clips[k].fps}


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


def _predictor(args: argparse.Namespace, dyn: Any, src: dict[str, Any], goals: np.ndarray | None) -> Any:
    from humanpred.online.goals import DEFAULT_TAU
    from humanpred.online.predictor import OnlinePredictor

    fps = float(dyn.extra_.get("fps") or 0) or None
    return OnlinePredictor(dyn, goals=goals, every=args.every, reach_frame=src["reach_frame"], horizon=args.horizon,
                           fps=fps, tau=args.tau or DEFAULT_TAU, threaded=not args.sync_goals,
                           goal_likelihood=args.goal_likelihood, goal_worker=args.goal_worker,
                           max_jump_s=args.max_jump, workspace_m=args.workspace, method=args.method)


def _printer(horizon: int, every: int) -> Any:
    """A sink printing every 8th prediction's wrist endpoint and posterior."""
    def sink(pred: Any, line: bytes) -> None:
        if not pred.ok or pred.frame % (8 * every) != every - 1:
            return
        post = "" if pred.goal_posterior is None else " posterior " + " ".join(
            f"{x:.2f}" for x in pred.goal_posterior) + f" (age {1e3 * pred.posterior_age_s:.0f} ms)"
        print(f"frame {pred.frame:5d} t={pred.t:6.3f}s wrist@+{horizon}: "
              f"{np.array2string(pred.joints['wrist'][-1], precision=3)}{post}", flush=True)
    return sink


def _sinks(args: argparse.Namespace, stack: ExitStack, rep: str, online: Any, goals: np.ndarray | None
           ) -> list[Any]:
    """The prediction sinks the options ask for: --out (appended, flushed each line), --serve, the printer."""
    sinks = []
    if args.out:
        out = stack.enter_context(open(args.out, "ab"))  # noqa: SIM115 - closed by the stack, also on a signal

        def write(pred: Any, line: bytes) -> None:
            out.write(line)
            out.flush()
        sinks.append(write)
    if args.serve:
        from humanpred.viewer.live import LiveView

        live = LiveView(rep, goals)
        stack.callback(live.close)
        print(f"live viewer: {live.url}")
        sinks.append(lambda pred, line: live.update(pred, online.goals))
    if args.publish_lsl:
        from humanpred.online.lsl import LSLPredictions

        outlet = LSLPredictions(args.publish_lsl, args.horizon, 0 if goals is None else len(goals), online.fps)
        stack.callback(outlet.close)
        print(f"publishing predictions on the LSL stream {args.publish_lsl!r}", flush=True)
        sinks.append(outlet)
    if not args.quiet:
        sinks.append(_printer(args.horizon, args.every))
    return sinks


def _on_signals(stop: Any) -> None:
    """SIGINT and SIGTERM call ``stop`` (main thread only: elsewhere Python cannot install handlers)."""
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop())


def _replay(args: argparse.Namespace, pool: Any, frames: list, server: Any) -> None:
    sessions = pool.members[0]
    t_wall0, t_first = time.perf_counter(), None
    for frame, t in frames:
        if server is not None:
            server.turn()  # accept and serve --publish readers
        if args.realtime:
            t_first = t if t_first is None else t_first
            delay = (t - t_first) - (time.perf_counter() - t_wall0)
            if delay > 0:
                time.sleep(delay)
        sessions.frame(frame, t)


def _server(args: argparse.Namespace, sinks: list, stack: ExitStack) -> Any:
    """The StreamServer of --listen / --publish (None without either), its publisher a sink."""
    from humanpred.online.server import StreamServer

    if not (args.listen or args.publish):
        return None
    server = StreamServer(args.listen, args.publish, idle_timeout_s=args.idle_timeout, once=args.once,
                          sources=args.sources)
    stack.callback(server.close)
    sinks.append(lambda pred, line: server.publish(line))
    if server.address is not None:
        print(f"listening for frames on {server.address[0]}:{server.address[1]}", flush=True)
    if server.publish_address is not None:
        print(f"publishing predictions on {server.publish_address[0]}:{server.publish_address[1]}", flush=True)
    return server


def _serve(sessions: Any, server: Any) -> None:
    _on_signals(server.stop)
    for batch in server.batches():
        sessions.act(batch)
    errors = server.counts["errors"]
    print(f"{server.counts['sessions']} session(s), {server.counts['connections']} connection(s), {errors} closed "
          f"with an error, {server.counts['publish_dropped']} publish client(s) dropped")


def _serve_lsl(args: argparse.Namespace, sessions: Any, server: Any, stack: ExitStack) -> None:
    """Frames from the LSL stream until Ctrl-C / SIGTERM (with --once: until it is silent --idle-timeout s)."""
    from humanpred.online.lsl import LSLFrames
    from humanpred.online.names import StreamNames

    frames = LSLFrames(args.lsl, timeout_s=args.idle_timeout, names=StreamNames(args.landmarks))
    stack.callback(frames.close)
    print(f"reading frames from the LSL stream {args.lsl!r}: {', '.join(frames.layout)}", flush=True)
    stopped: list[bool] = []
    _on_signals(lambda: stopped.append(True))
    while not stopped:
        sessions.act(frames.turn(0.02))
        if server is not None:
            server.turn()
        if args.once and time.perf_counter() - frames.last_sample > args.idle_timeout:
            break


def _report(sessions: Any, online: Any, name: str, wall: float) -> dict[str, Any]:
    summary = sessions.summary()
    c = summary["counts"]
    print(f"{name}: {c.get('frames', 0)} frames ({c.get('skipped', 0)} skipped to stay current), "
          f"{c.get('predictions', 0)} predictions ({c.get('ok', 0)} with enough history) in {wall:.2f} s")
    if online.goal_worker_kind is not None:
        print(f"goal inference in a worker {online.goal_worker_kind}")
    if online.goal_error is not None:
        print(f"warning: {online.goal_error}; the goal posterior kept its last good refresh", file=sys.stderr)
    print(f"{'stage':>15} {'p50 ms':>8} {'p99 ms':>8}")
    for k, v in {**summary["latency_ms"], **({"lag": summary["lag_ms"]} if summary["lag_ms"] else {})}.items():
        print(f"{k:>15} {v['p50']:8.2f} {v['p99']:8.2f}")
    unused = {**summary["rejected"], **summary["dropouts"]}
    if unused:
        print("frames not used: " + ", ".join(f"{n} ({why})" for why, n in unused.items()))
    return summary


def run(args: argparse.Namespace) -> int:
    """The stream command, with single-threaded BLAS in this process and its forked goal worker: the per-frame
    products are small, and a threaded BLAS in each of two busy processes on few cores makes their threads wait
    on each other (benchmarks/stream_latency.py measures the result)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    from humanpred.dynamics.gp import GPDynamics
    from humanpred.evaluation.report import save_json
    from humanpred.online.names import StreamNames
    from humanpred.online.session import SessionPool, StreamSessions

    _check_options(args)
    dyn = GPDynamics.load(args.model)
    rep = dyn.extra_.get("representation", "state")
    args.horizon = _horizon(args.horizon, float(dyn.extra_.get("fps") or 0) or None)
    src: dict[str, Any] = {"reach_frame": (np.zeros(3), np.eye(3)) if args.frame == "identity" else None,
                           "name": f"live {args.listen or 'LSL ' + str(args.lsl)}"}
    if args.data is not None:
        src = _source(args, rep)
    goals = _goals(args, src)
    online = _predictor(args, dyn, src, goals)
    if goals is not None:
        print(f"goal inference over {len(goals)} goals: {online.goal_likelihood} likelihood")
    t_wall0 = time.perf_counter()
    with ExitStack() as stack:
        onlines = [online] + [_predictor(args, dyn, src, goals) for _ in range(args.sources - 1)]
        for o in onlines:
            stack.callback(o.stop)
            o.start_worker()  # before sockets, LSL's threads or a viewer: a forked worker must not inherit them
        sinks = _sinks(args, stack, rep, online, goals)
        names = StreamNames(args.landmarks if args.listen else None)  # files: the loader; LSL: its channel layout
        sessions = SessionPool([StreamSessions(o, sinks, keep_backlog=args.keep_backlog, names=names)
                                for o in onlines])
        server = _server(args, sinks, stack)
        if args.listen:
            _serve(sessions, server)
        elif args.lsl:
            _serve_lsl(args, sessions, server, stack)
        else:
            _replay(args, sessions, src["frames"], server)
        online.wait_for_posterior(timeout_s=5.0)
    summary = _report(sessions, online, src["name"], time.perf_counter() - t_wall0)
    summary.update({"goals": [] if online.goals is None else np.asarray(online.goals).tolist(),
                    "model": str(args.model), "source": src["name"], "representation": rep, "fps": online.fps,
                    "every": args.every, "horizon": args.horizon, "horizon_s": args.horizon / online.fps,
                    "input_fps": online.buffer.input_fps, "resample": online.buffer.filter(),
                    "wall_s": time.perf_counter() - t_wall0,
                    "goal_likelihood": online.goal_likelihood})
    if args.out:
        print(f"wrote {args.out}")
    if args.json:
        save_json(summary, args.json)
        print(f"wrote {args.json}")
    return 0


def _check_options(args: argparse.Namespace) -> None:
    """The --listen / --publish addresses (loopback, HOST:PORT) and --sources, checked before the model loads."""
    from humanpred.online.protocol import parse_address

    for address in (args.listen, args.publish):
        if address:
            parse_address(address)
    if args.sources < 1:
        raise InputError(f"--sources must be >= 1, got {args.sources}")
    if args.rate is not None and args.data is None:
        raise InputError(f"--rate {args.rate:g} resamples a replayed --data clip; --listen and --lsl take frames at "
                         "the rate they come (resampled to the model's on the way in): drop --rate")
    if args.rate is not None:
        check_positive("--rate", args.rate, "Hz")


def _horizon(value: Any, fps: float | None) -> int:
    """``--horizon`` in steps of the model's grid (seconds at the model's rate ``fps``), checked."""
    from humanpred.cli._safety import check_horizon

    return check_horizon(value.frames(fps) if hasattr(value, "frames") else int(value), ["gp_multistep"])
