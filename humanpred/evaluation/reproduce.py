"""``humanpred reproduce``: the paper's experiments (Figures 4-7, the 1 s study) on one reaching dataset.

:func:`reproduce` runs, on a reaching dataset (the built-in synthetic reaches or a mocap folder such as
HDM05 grabHighR, standard split) and on the paper's 1-D synthetic splines:

- ``fig4_theta``: the learned Theta (T, d) of the joint-angle GP.
- ``fig5_training_size``: mean error vs GP training size on the 1-D data and the wrist data, and per-step
  error at the smallest and largest size (vel_pred, lin_pred, lstm, gp_multistep, gp_trajopt).
- ``fig6_arm``: per-joint error (shoulder, elbow, wrist) vs prediction step of all seven methods; arm-space
  methods on the arm data, joint-angle methods on joint-angle data of the same reaches (mapped to positions
  by FK), scored on the same test windows against the same measured positions.
- ``reach_1s``: D = 120 (1 s at 120 Hz), goal = the reach's end: wrist error of ja_trajopt vs lin_pred
  (and ja_multistep, vel_pred), with Fig. 7-style example plots.

Fitting and scoring are the experiment runner's (:func:`humanpred.evaluation.runner.fit_methods`,
:func:`~humanpred.evaluation.runner.score_predictors`): gp_trajopt / ja_trajopt share the GP of
gp_multistep / ja_multistep; the trajectory optimisation runs one task per window in ``jobs`` worker
processes or on a Dask ``scheduler`` (:mod:`humanpred.evaluation.parallel`).
Figures, tables and claims are written by :mod:`humanpred.evaluation.figures`.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from contextlib import nullcontext
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from humanpred import predictors
from humanpred.data.dataset import Dataset
from humanpred.data.windows import Windows
from humanpred.dynamics.presets import HISTORY, HORIZON, PRESETS
from humanpred.errors import InputError, UnknownNameError
from humanpred.evaluation.long_reach import LONG_STRIDE, onset_windows, per_clip_summary, whole_test_clips
from humanpred.evaluation.metrics import per_step_distance
from humanpred.evaluation.parallel import Executor, active, check_scheduler
from humanpred.evaluation.runner import fit_methods, gp_settings_entry, score_predictors, standard_split
from humanpred.evaluation.runner import predict_windows as runner_predict_windows
from humanpred.representation import MOCAP_REPRESENTATIONS as REACH_REPRESENTATIONS
from humanpred.representation import goal_of, joint_positions
from humanpred.trajopt import SQP

#: the paper's 1 s study (Humanoids 2018, Sec. V): wrist error mean and SD in metres
PAPER_1S = {"ja_trajopt": {"mean": 0.078, "sd": 0.061}, "lin_pred": {"mean": 0.087, "sd": 0.045}}
#: What every preset's GP gets in these experiments: Fig. 5 sweeps the exact GP's training size, and the
#: paper's experiments have no calibration.
GP_OVERRIDES = {"gp": "exact", "calibrate": False}


@dataclass
class ReproduceConfig:
    """Sizes of the experiments. :meth:`sized` gives the full run or ``quick`` (tests, CI, ~1 minute).

    Attributes:
        quick: the smoke run's sizes (:meth:`sized`).
        preset: the GP preset of the GP methods (:mod:`humanpred.dynamics.presets`): ``"default"`` (its window
            encoding and prior mean) or ``"paper"`` (the paper's GP); either way the training-size
            experiments fit the exact GP on their windows, uncalibrated (:data:`GP_OVERRIDES`).
        history, horizon, long_horizon: T, D of Fig. 5-6 and D of the 1 s study (frames).
        sizes: GP training sizes (windows) of the Fig. 5 sweep.
        train_windows: GP training windows of Fig. 4, 6 and the 1 s study.
        n_test_windows, n_long_windows: test windows (seeded draw) of Fig. 5-6 and of the 1 s study.
        long_stride: frames between the 1 s study's window starts (benchmarks/reach_1s.py takes --stride).
        n_examples: Fig. 7-style example plots.
        gp_max_iter: marginal-likelihood optimiser iterations of each GP fit.
        trajopt_max_iter, long_trajopt_max_iter: SQP iterations per window (D = horizon, long_horizon).
        lstm: options of :class:`humanpred.dynamics.LSTMDynamics`.
        seed: seed of the data generator, the split, the window draws, the GP and LSTM training windows.
        jobs: worker processes for the trajectory optimisation (1: in this process), or the LocalCluster's
            workers with ``scheduler="local"``.
        scheduler: None (local processes), ``"local"`` (a Dask LocalCluster) or a Dask scheduler address.
        progress: tqdm progress bars.
        skip: method -> why it is left out (e.g. lstm without PyTorch); filled by :func:`reproduce`.
    """

    quick: bool = False
    preset: str = "default"
    history: int = HISTORY
    horizon: int = HORIZON
    long_horizon: int = 120
    sizes: tuple[int, ...] = (25, 50, 100, 200, 400)
    train_windows: int = 300
    n_test_windows: int = 60
    n_long_windows: int | None = None  # all windows of the 1 s study (a cap when set)
    long_stride: int = LONG_STRIDE  # frames between the 1 s study's window starts
    n_examples: int = 3
    gp_max_iter: int = 200
    trajopt_max_iter: int = 100
    long_trajopt_max_iter: int = 200  # iterations at D = 120: benchmarks/results/trajopt_speed_d120.json
    lstm: dict[str, Any] = field(
        default_factory=lambda: {"hidden_size": 64, "epochs": 60, "patience": 8, "max_windows": 2000}
    )
    seed: int = 0
    jobs: int = 1
    scheduler: str | None = None
    progress: bool = True
    skip: dict[str, str] = field(default_factory=dict)

    @classmethod
    def sized(cls, quick: bool = False, **overrides: Any) -> ReproduceConfig:
        """The full run, or with ``quick`` a smoke run of well under a minute (tiny sizes, few windows, short
        solves, and a 1/3 s instead of a 1 s horizon for the long-reach study: SLSQP on 120 states is slow)."""
        if quick:
            base = cls(
                quick=True, sizes=(10, 30), train_windows=40, n_test_windows=4, n_long_windows=2, n_examples=1,
                long_horizon=40, gp_max_iter=30, trajopt_max_iter=10, long_trajopt_max_iter=5,
                lstm={"hidden_size": 16, "epochs": 3, "patience": 2, "max_windows": 300},
            )
        else:
            base = cls()
        return replace(base, **overrides)

    def __post_init__(self) -> None:
        if self.jobs < 1:
            raise InputError(f"jobs must be >= 1, got {self.jobs}")
        if self.preset not in PRESETS:
            raise UnknownNameError("preset", str(self.preset), PRESETS)
        if not self.sizes or min(self.sizes) < 2:
            raise InputError(f"sizes must be training window counts >= 2, got {self.sizes}")
        self.sizes = tuple(int(s) for s in self.sizes)
        if int(self.long_stride) != self.long_stride or self.long_stride < 1:
            raise InputError(f"long_stride must be a positive number of frames, got {self.long_stride!r}")
        self.scheduler = check_scheduler(self.scheduler)


# ---- data --------------------------------------------------------------------------------------------
def resolve_data(spec: str | os.PathLike[str]) -> str:
    """``hdm05`` -> the shared HDM05 grabHighR folder ($HUMANPRED_DATA/hdm05_reach, default ../shared/data);
    built-in names and paths pass through, and so does a list of sources (the CLI resolves each)."""
    if not isinstance(spec, (str, os.PathLike)):
        return spec
    if str(spec) != "hdm05":
        return str(spec)
    root = Path(os.environ.get("HUMANPRED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
    path = root / "hdm05_reach"
    if not path.is_dir():
        raise InputError(f"HDM05 data not found at {path}; set HUMANPRED_DATA to the folder holding hdm05_reach")
    return str(path)


def dataset_label(spec: str) -> str:
    """A short name for results: the built-in name, ``hdm05_grabHighR`` or the folder/file name."""
    if not isinstance(spec, str):  # several sources (humanpred.data.sources.Source)
        return " + ".join(Path(s.spec).name + (" (clips)" if s.whole_clips else "") for s in spec)
    if spec in ("synthetic", "synthetic-reaches"):
        return spec
    name = Path(spec).name
    return "hdm05_grabHighR" if "hdm05" in name.lower() else name


def load_reaches(spec: str, seed: int = 0) -> dict[str, Dataset]:
    """The reaches of ``spec`` in the three representations ({rep: Dataset}), checked to be the same
    reaches (names, actors, frame counts), so that one window draw gives the same windows in each."""
    from humanpred.data.sources import open_dataset

    data = {rep: open_dataset(spec, rep, seed=seed) for rep in REACH_REPRESENTATIONS}
    ref = data["arm"]
    for rep, d in data.items():
        lengths = [len(t) for t in d.trajectories]
        if d.names != ref.names or d.actors != ref.actors or lengths != [len(t) for t in ref.trajectories]:
            raise InputError(f"{spec}: the {rep} and arm datasets hold different reaches; rebuild the cache")
    return data


# ---- fitting -----------------------------------------------------------------------------------------
def fit_gp_methods(train: Dataset, size: int, cfg: ReproduceConfig, long: bool = False) -> dict[str, Any]:
    """gp_multistep and gp_trajopt (ja_* for joint angles) sharing one GP fitted on ``size`` windows."""
    names = ["ja_multistep", "ja_trajopt"] if train.representation == "joint_angles" else ["gp_multistep",
                                                                                           "gp_trajopt"]
    gp = {"gp_options": {"max_iter": cfg.gp_max_iter}, **GP_OVERRIDES}
    max_iter = cfg.long_trajopt_max_iter if long else cfg.trajopt_max_iter
    options = {names[0]: gp, names[1]: {**gp, "solver": SQP(max_iter=max_iter)}}
    return fit_methods(train, names, cfg.history, size, cfg.seed, options, preset=cfg.preset)


def fit_simple(train: Dataset, names: list[str], cfg: ReproduceConfig) -> dict[str, Any]:
    """Baselines and the LSTM, fitted on ``train``."""
    names = [n for n in names if n not in cfg.skip]
    return fit_methods(train, names, cfg.history, cfg.train_windows, cfg.seed, {"lstm": dict(cfg.lstm, seed=cfg.seed)})


# ---- prediction and scoring: the experiment runner's --------------------------------------------------
def predict_windows(pred: Any, pasts: np.ndarray, goals: np.ndarray | None, steps: int, jobs: int = 1,
                    progress: bool = False) -> tuple[np.ndarray, dict[str, Any]]:
    """:func:`humanpred.evaluation.runner.predict_windows` in ``jobs`` worker processes, or on the executor of
    the run in progress if there is one."""
    with nullcontext() if active() is not None else Executor(jobs):
        return runner_predict_windows(pred, pasts, goals, steps, progress)


def score_methods(methods: Mapping[str, Any], tests: Mapping[str, Dataset], truth_rep: str, horizon: int,
                  n_windows: int | None, goal: str, cfg: ReproduceConfig, desc: str = "methods"
                  ) -> tuple[dict[str, Any], dict[str, Any]]:
    """:func:`humanpred.evaluation.runner.score_predictors` with this run's history, seed and progress, and
    each window's error kept (``per_window_mean``, for the paired claims)."""
    return score_predictors(methods, tests, truth_rep, horizon, cfg.history, n_windows, goal, cfg.seed,
                            per_window=True, progress=cfg.progress, desc=desc)


# ---- the experiments ------------------------------------------------------------------------------------
def _config_entry(cfg: ReproduceConfig, data: Dataset, split: Any, **extra: Any) -> dict[str, Any]:
    c = {k: v for k, v in asdict(cfg).items() if k not in ("progress",)}
    c.update(fps=data.fps, split=split, seeds={"data": cfg.seed, "split": cfg.seed, "windows": cfg.seed,
                                               "gp_windows": cfg.seed, "lstm": cfg.seed}, **extra)
    return c


def training_size_experiment(data: Dataset, label: str, cfg: ReproduceConfig) -> dict[str, Any]:
    """Fig. 5 on one dataset: {"sizes", "results": {size: {method: entry}}, "split", "n_train", "n_test"}.
    vel_pred, lin_pred and lstm do not depend on the GP training size: fitted and scored once."""
    train, test, split = standard_split(data, cfg.seed)
    tests = {data.representation: test}
    fixed = fit_simple(train, ["vel_pred", "lin_pred", "lstm"], cfg)
    fixed_res, _ = score_methods(fixed, tests, data.representation, cfg.horizon, cfg.n_test_windows,
                                 "last_step", cfg, desc=f"{label}: baselines")
    out = {}
    for size in tqdm(cfg.sizes, desc=f"{label}: training sizes", disable=not cfg.progress):
        gp = fit_gp_methods(train, size, cfg)
        res, _ = score_methods(gp, tests, data.representation, cfg.horizon, cfg.n_test_windows, "last_step", cfg,
                               desc=f"{label}: n={size}")
        out[str(size)] = {**fixed_res, **res}
    return {"sizes": list(cfg.sizes), "results": out, "split": split, "n_train_trajectories": len(train),
            "n_test_trajectories": len(test)}


def arm_experiment(reaches: Mapping[str, Dataset], cfg: ReproduceConfig) -> tuple[dict[str, Any], dict[str, Any]]:
    """Fig. 6 (all seven methods, per joint) and the fitted joint-angle methods (for Fig. 4 and the 1 s study).

    Returns: (results {method: entry}, {"gp": {gp_multistep, gp_trajopt}, "ja": {ja_multistep, ja_trajopt},
    "tests": ..., "split": ..., "train": ..., "detail": ...}).
    """
    splits = {rep: standard_split(d, cfg.seed) for rep, d in reaches.items()}
    tests = {rep: s[1] for rep, s in splits.items()}
    methods = fit_simple(splits["arm"][0], ["vel_pred", "lin_pred", "lstm"], cfg)
    gp = fit_gp_methods(splits["arm"][0], cfg.train_windows, cfg)
    ja = fit_gp_methods(splits["joint_angles"][0], cfg.train_windows, cfg)
    methods.update(gp)
    methods.update(ja)
    res, detail = score_methods(methods, tests, "arm", cfg.horizon, cfg.n_test_windows, "last_step", cfg,
                                desc="fig6: methods")
    return res, {"gp": gp, "ja": ja, "tests": tests, "split": splits["arm"][2],
                 "train": {r: s[0] for r, s in splits.items()}, "detail": detail}


def long_reach_experiment(ja: Mapping[str, Any], tests: Mapping[str, Dataset], cfg: ReproduceConfig
                          ) -> tuple[dict[str, Any], dict[str, Any]]:
    """The 1 s study: on whole test clips, windows from the reach onset every cfg.long_stride frames to
    the middle of the reach, D = long_horizon, goal = the true wrist D frames later (the hand may then rest
    on the shelf); joint-angle methods vs lin_pred (joint angles, the wrist tracks the straight line by IK)
    and vel_pred, scored on the wrist, elbow and shoulder, errors averaged per clip first."""
    D = cfg.long_horizon
    clips, spans = whole_test_clips(tests)
    info: dict[str, Any] = {"horizon": D, "horizon_s": D / tests["joint_angles"].fps, "frames_needed": cfg.history + D,
                            "goal": "last_step", "stride": cfg.long_stride,
                            "windows": "reach onset + every stride frames up to the middle of the reach, whole clips",
                            "n_test_reaches": len(spans), "n_windows_available": 0, "n_reaches_long_enough": 0}
    try:
        wins = onset_windows(clips, spans, cfg.history, D, stride=cfg.long_stride)
    except InputError as err:
        info["skipped"] = str(err)
        return {}, {"info": info}
    info.update(n_windows_available=len(wins["arm"]),
                n_reaches_long_enough=int(len(np.unique(wins["arm"].trajectory))))
    if cfg.n_long_windows is not None and len(wins["arm"]) > cfg.n_long_windows:  # a cap (quick runs)
        keep = np.unique(np.linspace(0, len(wins["arm"]) - 1, cfg.n_long_windows).round().astype(int))
        wins = {r: Windows(w.past[keep], w.future[keep], w.trajectory[keep], w.start[keep]) for r, w in wins.items()}
    opt = predictors.from_dynamics("ja_trajopt", ja["ja_multistep"].dynamics, representation="joint_angles",
                                   solver=SQP(max_iter=cfg.long_trajopt_max_iter))
    opt.fit_time_s_ = ja["ja_multistep"].fit_time_s_
    simple = fit_simple(tests["joint_angles"], ["vel_pred", "lin_pred"], cfg)  # analytic: nothing learned
    methods = {"lin_pred": simple["lin_pred"], "vel_pred": simple["vel_pred"], "ja_multistep": ja["ja_multistep"],
               "ja_trajopt": opt}
    tw = wins["arm"]
    truth = joint_positions("arm", tw.future)
    goals = goal_of("arm", tw.future[:, -1, :])
    res: dict[str, Any] = {}
    positions: dict[str, Any] = {}
    for name, pred in tqdm(list(methods.items()), desc="1 s reaches", disable=not cfg.progress):
        t0 = time.perf_counter()
        states, stats = predict_windows(pred, wins["joint_angles"].past, goals, D, cfg.jobs, cfg.progress)
        dt = time.perf_counter() - t0
        pos = joint_positions("joint_angles", states)
        entry: dict[str, Any] = {j: per_clip_summary(per_step_distance(pos[j], truth[j]), tw.trajectory)
                                 for j in truth}
        entry.update(fit_time_s=float(getattr(pred, "fit_time_s_", 0.0)), predict_time_s_per_window=dt / len(tw),
                     representation="joint_angles", **stats)
        res[name] = entry
        positions[name] = pos
    info.update(n_windows=len(tw), n_clips=int(len(np.unique(tw.trajectory))))
    if "ja_trajopt" in res and "lin_pred" in res:
        info["ja_trajopt_over_lin_pred_wrist"] = res["ja_trajopt"]["wrist"]["mean"] / res["lin_pred"]["wrist"]["mean"]
        info["elbow_ja_trajopt_vs_ja_multistep"] = [res["ja_trajopt"]["elbow"]["mean"],
                                                    res["ja_multistep"]["elbow"]["mean"]]
    return res, {"info": info, "windows": tw, "truth": truth, "predictions": positions}


def reproduce(data: str = "synthetic-reaches", out: str | os.PathLike[str] = "reproduce_out",
              config: ReproduceConfig | None = None) -> dict[str, Any]:
    """Run every experiment on ``data`` (and Fig. 5 also on the 1-D synthetic data); write the figures,
    results.json and results.md into ``out``. Returns the results dict (the content of results.json)."""
    from humanpred.data.sources import open_dataset
    from humanpred.evaluation.figures import write_outputs

    cfg = config or ReproduceConfig.sized()
    try:
        import torch  # noqa: F401 - only whether the lstm baseline can run
    except ImportError:
        cfg = replace(cfg, skip={**cfg.skip, "lstm": 'PyTorch is not installed; pip install "humanpred[lstm]" '
                                 "(the CPU wheel: torch==2.13.0) to include it"})
    t_start = time.perf_counter()
    spec = resolve_data(data)
    label = dataset_label(spec)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    reaches = load_reaches(spec, cfg.seed)
    splines = open_dataset("synthetic", seed=cfg.seed)
    timings["load_s"] = time.perf_counter() - t0

    with Executor(cfg.jobs, cfg.scheduler) as executor:  # where the trajectory optimisation of every experiment runs
        t0 = time.perf_counter()
        fig5 = {"synthetic (state)": training_size_experiment(splines, "synthetic", cfg),
                f"{label} (wrist)": training_size_experiment(reaches["wrist"], "wrist", cfg)}
        timings["fig5_s"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        fig6, arm = arm_experiment(reaches, cfg)
        timings["fig6_s"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        long_res, long_detail = long_reach_experiment(arm["ja"], arm["tests"], cfg)
        timings["reach_1s_s"] = time.perf_counter() - t0
        where = executor.describe()
    fk = joint_positions("joint_angles", arm["tests"]["joint_angles"].trajectories[0])
    meas = joint_positions("arm", arm["tests"]["arm"].trajectories[0])
    fk_residual = {j: float(np.linalg.norm(fk[j] - meas[j], axis=-1).mean()) for j in fk}

    theta = np.asarray(arm["ja"]["ja_multistep"].dynamics.gp_.theta_)
    q_data = reaches["joint_angles"]
    results: dict[str, Any] = {
        "fig4_theta": {f"{label} (joint_angles)": {
            "theta": theta.tolist(), "state_names": list(q_data.state_names), "shape": list(theta.shape),
            "training_windows": int(arm["ja"]["ja_multistep"].dynamics.n_windows_)},
            "config": _config_entry(cfg, q_data, arm["split"], representation="joint_angles")},
        "fig5_training_size": {**fig5, "config": _config_entry(cfg, reaches["wrist"], fig5[f"{label} (wrist)"]["split"],
                                                              horizon_s=cfg.horizon / q_data.fps)},
        "fig6_arm": {f"{label} (arm)": fig6, "config": _config_entry(
            cfg, reaches["arm"], arm["split"], horizon_s=cfg.horizon / q_data.fps, truth="arm positions",
            joint_angle_fk_residual_m=fk_residual, training_size=cfg.train_windows,
            gp_dynamics=arm["ja"]["ja_multistep"].dynamics.get_config(),
            n_train_trajectories=len(arm["train"]["arm"]), n_test_trajectories=len(arm["tests"]["arm"]))},
        "reach_1s": {label: long_res, "paper": PAPER_1S,
                     "config": _config_entry(cfg, q_data, arm["split"], **long_detail["info"],
                                             training_size=cfg.train_windows)},
    }
    results["config"] = {"data": label, "data_spec": str(data), "quick": cfg.quick, "preset": cfg.preset,
                         "gp_settings": gp_settings_entry({**arm["gp"], **arm["ja"]}), "seed": cfg.seed,
                         "jobs": cfg.jobs, "scheduler": where, "timings": timings, "skipped": dict(cfg.skip)}
    results["config"]["timings"]["total_s"] = time.perf_counter() - t_start
    write_outputs(results, Path(out), q_data.fps, long_detail, cfg.n_examples)
    return results
