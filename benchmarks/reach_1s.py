"""Only the 1 s study of ``humanpred reproduce`` on one reaching dataset, at the data's rate or at several.

Without ``--rate``: the joint-angle GP (ja_multistep, N = --max-windows) fitted on the training actors' reaches,
then :func:`humanpred.evaluation.reproduce.long_reach_experiment` on the whole test clips (its windows'
trajectory optimisations on :class:`humanpred.evaluation.parallel.Executor`: ``--jobs`` processes, or Dask with
``--scheduler local|ADDRESS``).

With ``--rate 120,60,30``: the same study with models at each rate, on the same windows. The windows are the
study's (whole test clips, a past of T frames at the data's rate from the reach onset every ``--stride`` frames
to mid-reach); a window predicts from its last observed frame t0 to t0 + ``--horizon`` (1 s), its goal is the
true wrist there, and its truth is the data's frames after t0 (120 Hz on HDM05). At rate r:

* the training reaches (arm and joint angles, the IK at the data's rate) are resampled to r
  (:func:`humanpred.data.resample.resample_dataset`) and the GPs (T = 10 states at r, N = --max-windows) fitted;
* a window's past is the T states at t0 - k / r (k = T-1 .. 0) of its clip, low-passed for r as the resampler
  does (:func:`humanpred.data.resample.lowpass`) and splined there (:func:`~humanpred.data.resample.spline_at`),
  so every rate's past ends at the same t0; the model predicts D = horizon * r steps; the prediction is
  interpolated onto the data's frames after t0 (:func:`humanpred.cli.predict.on_input_grid`, as ``predict`` does)
  and scored there against the data's truth, per joint, averaged per clip first;
* windows whose clip lacks the past at the lowest rate of ``--rate`` (T / r s before t0) are left out at every
  rate (counted in ``info``), so the rates see one window set, and ``--max-test-windows`` (one count, or
  ``RATE=COUNT,...``) picks an evenly spread subset per rate.

Methods: lin_pred, vel_pred, ja_multistep, ja_trajopt (joint angles) and gp_trajopt (arm); one process, windows
in turn, each prediction timed alone (``time_s_median``). The JSON is written after each rate.

    python benchmarks/reach_1s.py --data synthetic-reaches|PATH [--max-windows 300] [--jobs 1]
        [--scheduler ADDRESS|local] [--max-test-windows N] [--stride 6] [--out benchmarks/results/reach_1s_<data>.json]
    python benchmarks/reach_1s.py --data PATH --rate 120,60,30 [--horizon 1s] [--max-test-windows 30=122,60=30,120=8]
        [--out benchmarks/results/reach_1s_rates.json]
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from typing import Any

import numpy as np

from humanpred._io import atomic_write_text
from humanpred.cli.common import steps_or_seconds
from humanpred.cli.options import add_scheduler_options
from humanpred.cli.predict import on_input_grid
from humanpred.data.rates import same_rate
from humanpred.data.resample import CUTOFF_FRACTION, filter_description, lowpass, resample_dataset, spline_at
from humanpred.data.windows import Windows
from humanpred.errors import HumanPredError, InputError
from humanpred.evaluation.long_reach import LONG_STRIDE, onset_windows, per_clip_summary, whole_test_clips
from humanpred.evaluation.metrics import diverged, per_step_distance
from humanpred.evaluation.parallel import Executor
from humanpred.evaluation.reproduce import (
    PAPER_1S,
    ReproduceConfig,
    dataset_label,
    fit_gp_methods,
    fit_simple,
    load_reaches,
    long_reach_experiment,
    resolve_data,
)
from humanpred.evaluation.runner import standard_split
from humanpred.representation import goal_of, joint_positions

#: the methods of the rates' study and the representation each predicts in
RATE_METHODS = {"lin_pred": "joint_angles", "vel_pred": "joint_angles", "ja_multistep": "joint_angles",
                "ja_trajopt": "joint_angles", "gp_trajopt": "arm"}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default="synthetic-reaches")
    ap.add_argument("--max-windows", type=int, default=300, help="GP training windows")
    ap.add_argument("--gp-iter", type=int, default=200)
    ap.add_argument("--max-test-windows", default=None,
                    help="cap on the study's windows (default all): a count, or RATE=COUNT,... with --rate")
    ap.add_argument("--stride", type=int, default=LONG_STRIDE,
                    help="frames between window starts (default %(default)s)")
    ap.add_argument("--rate", default=None, help="model rates (Hz), comma-separated, e.g. 120,60,30")
    ap.add_argument("--horizon", type=steps_or_seconds(), default=steps_or_seconds()("1s"),
                    help="with --rate: the prediction horizon, seconds (1s) or frames at the data's rate")
    ap.add_argument("--window-rate", type=float, default=None,
                    help="with --rate: keep the windows whose clip holds the past at this rate (default: the lowest)")
    ap.add_argument("--update", action="store_true",
                    help="with --rate: add these rates to --out's (same settings), the commands joined by &&")
    ap.add_argument("--out", default=None)
    add_scheduler_options(ap)
    args = ap.parse_args(argv)
    args.command = shlex.join(["python", "benchmarks/reach_1s.py", *(sys.argv[1:] if argv is None else argv)])
    args.rates = None if args.rate is None else [float(r) for r in args.rate.split(",")]
    args.caps = _caps(args.max_test_windows, args.rates)
    return args


def _caps(text: str | None, rates: list[float] | None) -> dict[float | None, int | None]:
    """``--max-test-windows``: {rate: cap} (rate None: the study without --rate); "N" caps every rate."""
    keys: list[float | None] = list(rates) if rates else [None]
    if text is None or "=" not in text:
        return dict.fromkeys(keys, None if text is None else int(text))
    caps: dict[float | None, int | None] = dict.fromkeys(keys, None)
    for part in text.split(","):
        rate, _, n = part.partition("=")
        match = [r for r in keys if r is not None and same_rate(r, float(rate))]
        if not match:
            raise InputError(f"--max-test-windows {text}: {rate} Hz is not among --rate {rates}")
        caps[match[0]] = int(n)
    return caps


# ---- the study at the data's rate ----------------------------------------------------------------------------
def native_study(args: argparse.Namespace) -> None:
    """:func:`long_reach_experiment` at the data's own rate (D = 120)."""
    spec = resolve_data(args.data)
    label = dataset_label(spec)
    cfg = ReproduceConfig.sized(train_windows=args.max_windows, gp_max_iter=args.gp_iter, jobs=args.jobs,
                                scheduler=args.scheduler, n_long_windows=args.caps[None], long_stride=args.stride,
                                progress=False)
    t0 = time.perf_counter()
    reaches = load_reaches(spec, cfg.seed)
    splits = {rep: standard_split(d, cfg.seed) for rep, d in reaches.items()}
    ja = fit_gp_methods(splits["joint_angles"][0], cfg.train_windows, cfg, long=True)
    tests = {rep: s[1] for rep, s in splits.items()}
    with Executor(cfg.jobs, cfg.scheduler) as ex:
        res, detail = long_reach_experiment(ja, tests, cfg)
        where = ex.describe()
    info = detail["info"]
    lines = [f"{label}: {info.get('n_windows')} windows from {info.get('n_clips')} test clips, D = {cfg.long_horizon}",
             *_table(res)]
    if "ja_trajopt_over_lin_pred_wrist" in info:
        lines.append(f"ja_trajopt / lin_pred (wrist) = {info['ja_trajopt_over_lin_pred_wrist']:.3f}; elbow ja_trajopt "
                     f"{info['elbow_ja_trajopt_vs_ja_multistep'][0]:.3f} m vs ja_multistep "
                     f"{info['elbow_ja_trajopt_vs_ja_multistep'][1]:.3f} m")
    table = "\n".join(lines)
    print(table)
    out = args.out or os.path.join("benchmarks", "results", f"reach_1s_{label}.json")
    atomic_write_text(out, json.dumps({"command": args.command, "data": label, "results": res, "info": info,
                                       "markdown": table, "total_s": time.perf_counter() - t0, "scheduler": where,
                                       "gp": ja["ja_multistep"].dynamics.get_config()}, indent=1) + "\n")
    print(f"wrote {out}")


def _g(x: float | None) -> str:
    return "" if x is None else f"{x:.3g}"


def _table(res: dict[str, Any]) -> list[str]:
    timed = all("time_s_median" in e for e in res.values())  # the rates' study times each prediction alone
    lines = ["| method | wrist (m) | wrist SD over clips | elbow (m) | shoulder (m) | trajopt success |"
             + (" time median (s) |" if timed else ""), "|---|---|---|---|---|---|" + ("---|" if timed else "")]
    for m, e in res.items():
        lines.append(f"| {m} | {e['wrist']['mean']:.3f} | {e['wrist']['sd']:.3f} | {e['elbow']['mean']:.3f} | "
                     f"{e['shoulder']['mean']:.3f} | {e.get('trajopt_success_rate', '')} |"
                     + (f" {_g(e['time_s_median'])} |" if timed else ""))
    return lines


# ---- the study at several rates ----------------------------------------------------------------------------
def study_windows(tests: dict[str, Any], history: int, horizon: int, stride: int, lowest_rate: float
                  ) -> tuple[dict[str, Any], dict[str, Windows], dict[str, Any]]:
    """The whole test clips, the study's windows at the data's rate (those with the past at ``lowest_rate``),
    and what was left out."""
    clips, spans = whole_test_clips(tests)
    wins = onset_windows(clips, spans, history, horizon, stride=stride)
    fps = tests["arm"].fps
    t0 = wins["arm"].start + history - 1  # the last observed frame
    keep = t0 / fps - (history - 1) / lowest_rate >= -1e-9
    if not keep.any():
        raise InputError(f"no window's clip holds {history} frames at {lowest_rate:g} Hz before its last observed "
                         "frame; lower --rate's lowest rate or give longer clips")
    wins = {r: Windows(w.past[keep], w.future[keep], w.trajectory[keep], w.start[keep]) for r, w in wins.items()}
    return clips, wins, {"n_windows_available": int(len(keep)), "n_windows_without_the_past": int((~keep).sum())}


def past_at_rate(clip: np.ndarray, fps: float, last: int, history: int, rate: float) -> np.ndarray:
    """The ``history`` states (history, d) at ``t0 - k / rate`` (k = history-1 .. 0), t0 = ``last`` / fps, of
    ``clip`` (n, d) at ``fps`` Hz, low-passed for ``rate`` as :func:`humanpred.data.resample.resample` does."""
    if same_rate(fps, rate):
        return clip[last - history + 1 : last + 1]
    times = last / fps - np.arange(history - 1, -1, -1) / rate
    return spline_at(clip, np.arange(len(clip)) / fps, times)


def _predict_one(pred: Any, past: np.ndarray, goal: np.ndarray, steps: int) -> tuple[np.ndarray, bool, int, float]:
    """One window: states (steps, d), solver success (True for methods without one), iterations, seconds. A solver
    that raises or diverges counts as a failure, scored as the GP rollout (the runner's rule)."""
    t0 = time.perf_counter()
    try:
        res = pred.predict_result(past, steps, goal if pred.uses_goal else None)
        x, solver = res.states, res.solver
    except HumanPredError:
        x, solver = np.full((steps, past.shape[1]), np.nan), None
    dt = time.perf_counter() - t0
    ok = bool(solver.success) if solver is not None else not pred.solves_per_window
    if diverged(x).any():
        x = pred.dynamics.rollout(past, steps)[0] if pred.uses_gp else np.repeat(past[-1:], steps, axis=0)
        ok = False
    return x, ok, int(solver.n_iter) if solver is not None else 0, dt


def rate_study(rate: float, splits: dict[str, Any], clips: dict[str, Any], wins: dict[str, Windows],
               cfg: ReproduceConfig, horizon_s: float, progress: bool = True) -> tuple[dict[str, Any], dict[str, Any]]:
    """Every method of :data:`RATE_METHODS` with models at ``rate`` on ``wins`` (see the module docstring)."""
    fps = clips["arm"].fps
    steps = int(round(horizon_s * rate))
    if abs(steps - horizon_s * rate) > 1e-6:
        raise InputError(f"--horizon {horizon_s:g} s is not a whole number of steps at {rate:g} Hz")
    train = {rep: resample_dataset(splits[rep][0], rate) for rep in ("arm", "joint_angles")}
    t_fit = time.perf_counter()
    long = steps > ReproduceConfig().horizon  # the SQP's iterations: cfg.long_trajopt_max_iter beyond D = 30
    methods = {**fit_simple(resample_dataset(splits["joint_angles"][1], rate), ["lin_pred", "vel_pred"], cfg),
               **fit_gp_methods(train["joint_angles"], cfg.train_windows, cfg, long=long),
               "gp_trajopt": fit_gp_methods(train["arm"], cfg.train_windows, cfg, long=long)["gp_trajopt"]}
    fit_s = time.perf_counter() - t_fit
    tw = wins["arm"]
    last = tw.start + cfg.history - 1
    low = {rep: [c if same_rate(fps, rate) or rate > fps else lowpass(c, fps, CUTOFF_FRACTION * rate / 2)
                 for c in clips[rep].trajectories] for rep in ("arm", "joint_angles")}
    pasts = {rep: np.stack([past_at_rate(low[rep][c], fps, t, cfg.history, rate)
                            for c, t in zip(tw.trajectory, last, strict=True)]) for rep in low}
    times_in = np.arange(1, tw.future.shape[1] + 1) / fps
    truth = joint_positions("arm", tw.future)
    goals = goal_of("arm", tw.future[:, -1, :])  # the wrist at t0 + horizon, for every method (as the study's)
    res: dict[str, Any] = {}
    for name, rep in RATE_METHODS.items():
        pred = methods[name]
        parts = [_predict_one(pred, pasts[rep][b], goals[b], steps) for b in range(len(tw))]
        states = np.stack([p[0] if same_rate(fps, rate) else on_input_grid(pasts[rep][b], p[0], rate, times_in)
                           for b, p in enumerate(parts)])
        pos = joint_positions(rep, states)
        t = np.array([p[3] for p in parts])
        entry: dict[str, Any] = {j: per_clip_summary(per_step_distance(pos[j], truth[j]), tw.trajectory) for j in truth}
        entry.update(representation=rep, fit_time_s=float(getattr(pred, "fit_time_s_", 0.0)),
                     predict_time_s_per_window=float(t.mean()), time_s_median=float(np.median(t)),
                     time_s_p90=float(np.percentile(t, 90)))
        if pred.solves_per_window:
            entry.update(trajopt_success_rate=float(np.mean([p[1] for p in parts])),
                         n_iter_median=float(np.median([p[2] for p in parts])))
        res[name] = entry
        if progress:
            print(f"  {rate:g} Hz {name}: wrist {entry['wrist']['mean']:.3f} m, {np.median(t):.3g} s a window",
                  flush=True)
    info = {"rate": rate, "steps": steps, "horizon_s": horizon_s, "history_s": cfg.history / rate,
            "n_windows": len(tw), "n_clips": int(len(np.unique(tw.trajectory))), "fit_s": fit_s,
            "resample": filter_description(fps, rate), "scored_at_hz": fps,
            "ja_trajopt_over_lin_pred_wrist": res["ja_trajopt"]["wrist"]["mean"] / res["lin_pred"]["wrist"]["mean"],
            "elbow_ja_trajopt_vs_ja_multistep": [res["ja_trajopt"]["elbow"]["mean"],
                                                 res["ja_multistep"]["elbow"]["mean"]]}
    return res, info


def _cap(wins: dict[str, Windows], n: int | None) -> dict[str, Windows]:
    """An evenly spread subset of ``n`` windows (the study's cap), all of them for None."""
    if n is None or len(wins["arm"]) <= n:
        return wins
    keep = np.unique(np.linspace(0, len(wins["arm"]) - 1, n).round().astype(int))
    return {r: Windows(w.past[keep], w.future[keep], w.trajectory[keep], w.start[keep]) for r, w in wins.items()}


def _rate_lines(out: dict[str, Any], key: str) -> str:
    info, res = out["info"][key], out["results"][key]
    return "\n".join([f"{out['data']} at {key} Hz: {info['n_windows']} windows of {info['n_clips']} clips, "
                      f"D = {info['steps']} ({out['horizon_s']:g} s), scored at {out['input_fps']:g} Hz; ja_trajopt / "
                      f"lin_pred (wrist) = {info['ja_trajopt_over_lin_pred_wrist']:.3f}", *_table(res)])


SAME_SETTINGS = ("data", "input_fps", "horizon_s", "history", "train_windows", "gp_max_iter", "stride",
                 "window_rate", "windows")


def _updated(old: dict[str, Any], new: dict[str, Any], path: str) -> dict[str, Any]:
    """``old`` (the file at ``path``) to add ``new``'s rates to; InputError where their settings differ."""
    differ = [k for k in SAME_SETTINGS if old.get(k) != new[k]]
    if differ:
        raise InputError(f"{path}: --update adds rates to a study with the same settings; {differ} differ "
                         f"({[old.get(k) for k in differ]} there, {[new[k] for k in differ]} here)")
    commands = [*old.get("commands", [old["command"]]), new["command"]]
    rates = [*(r for r in old["rates"] if not any(r == q for q in new["rates"])), *new["rates"]]
    return {**old, "command": " && ".join(commands), "commands": commands, "rates": rates}


def rates_study(args: argparse.Namespace) -> dict[str, Any]:
    """The study at every rate of ``args.rates``; writes ``args.out`` after each rate."""
    spec = resolve_data(args.data)
    label = dataset_label(spec)
    cfg = ReproduceConfig.sized(train_windows=args.max_windows, gp_max_iter=args.gp_iter, long_stride=args.stride,
                                progress=False)
    reaches = load_reaches(spec, cfg.seed)
    splits = {rep: standard_split(d, cfg.seed) for rep, d in reaches.items()}
    fps = reaches["arm"].fps
    horizon_s = args.horizon.seconds if args.horizon.seconds is not None else args.horizon.frames(fps) / fps
    window_rate = args.window_rate or min(args.rates)
    clips, wins, left_out = study_windows({rep: s[1] for rep, s in splits.items()}, cfg.history,
                                          int(round(horizon_s * fps)), cfg.long_stride, window_rate)
    out: dict[str, Any] = {"command": args.command, "commands": [args.command], "data": label, "input_fps": fps,
                           "horizon_s": horizon_s, "rates": args.rates, "history": cfg.history,
                           "train_windows": cfg.train_windows, "gp_max_iter": cfg.gp_max_iter,
                           "stride": cfg.long_stride, "window_rate": window_rate, "windows": left_out,
                           "paper": PAPER_1S, "results": {}, "info": {}, "markdown": ""}
    path = args.out or os.path.join("benchmarks", "results", "reach_1s_rates.json")
    if args.update and os.path.exists(path):
        out = _updated(json.loads(open(path).read()), out, path)
    for rate in args.rates:
        key = f"{rate:g}"
        t0 = time.perf_counter()
        res, info = rate_study(rate, splits, clips, _cap(wins, args.caps[rate]), cfg, horizon_s)
        info.update(study_s=time.perf_counter() - t0, load_average=list(os.getloadavg()))
        out["results"][key], out["info"][key] = res, info
        out["markdown"] = "\n\n".join(_rate_lines(out, k) for k in out["results"])
        atomic_write_text(path, json.dumps(out, indent=1) + "\n")
        print(_rate_lines(out, key), flush=True)
    print(f"wrote {path}")
    return out


def main(argv: list[str] | None = None) -> dict[str, Any] | None:
    args = parse_args(argv)
    if args.rates is None:
        native_study(args)
        return None
    return rates_study(args)


if __name__ == "__main__":
    main()
