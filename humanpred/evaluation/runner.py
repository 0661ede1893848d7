"""The one experiment runner: fit predictors, predict test windows (locally or on Dask), score them.

:func:`fit_methods` fits methods by name (those with equal GP settings share one GP fit);
:func:`score_predictors` predicts matched test windows with fitted predictors and scores them with the
paper's metric (:mod:`humanpred.evaluation.metrics`); :func:`evaluate`, :func:`run_experiment` and
:func:`training_size_sweep` are the train/test experiments of ``humanpred evaluate`` and ``demo``, and
:mod:`humanpred.evaluation.reproduce` builds the paper's experiments and :mod:`humanpred.evaluation.model_score`
scores a saved model with the same two functions. GP methods get the settings of a GP preset
(:mod:`humanpred.dynamics.presets`, ``ExperimentConfig.preset``), recorded in the results' ``config``.
Results follow DESIGN.md: {dataset: {method: {joint: {"per_step_mean", "per_step_sem", "mean"}}},
"config": {...}}.

Methods that solve one optimisation per window (``solves_per_window``) are predicted one task per window
through the active :class:`~humanpred.evaluation.parallel.Executor` (``jobs`` processes or a Dask
``scheduler``); the others predict all windows in one batch in this process. Nothing depends on how the work
was split: each window's prediction depends only on the window (and the fitted predictor), and every task
runs with single-threaded BLAS, so the results are the same bits with any ``jobs`` or scheduler.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from contextlib import nullcontext
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from humanpred import predictors
from humanpred.data.dataset import Dataset
from humanpred.data.windows import Windows, make_windows, split_indices
from humanpred.dynamics.presets import HISTORY, HORIZON, GPSettings, resolve_preset, training_windows
from humanpred.errors import HumanPredError, InputError
from humanpred.evaluation.metrics import diverged, per_step_distance, summarize
from humanpred.evaluation.parallel import Executor, active, check_scheduler, current
from humanpred.predictors.base import Predictor
from humanpred.representation import goal_of, joint_positions

GOAL_MODES = ("last_step", "reach_end")


@dataclass
class ExperimentConfig:
    """Settings of one evaluation.

    Attributes:
        horizon: D, predicted steps per window.
        history: T, observed states per window.
        n_test_windows: test windows drawn at random start indices (None: every start index).
        max_train_windows: training windows of the exact GP (the paper's training size; None: the preset's).
        preset: the GP preset of the GP methods (:mod:`humanpred.dynamics.presets`).
        seed: seed of the window draws and of the split where one is drawn.
        goal: ``"last_step"`` (the true state at the last predicted step, as in the paper's Fig. 5-6) or
            ``"reach_end"`` (the dataset's goal of the trajectory, as in the 1 s study).
        method_options: per-method keyword arguments for :func:`humanpred.predictors.get`.
        jobs: worker processes for the per-window solves (or the LocalCluster's workers).
        scheduler: None (local processes), ``"local"`` (a Dask LocalCluster) or a Dask scheduler address.
    """

    horizon: int = HORIZON
    history: int = HISTORY
    n_test_windows: int | None = 200
    max_train_windows: int | None = None
    preset: str = "default"
    seed: int = 0
    goal: str = "last_step"
    method_options: dict[str, dict[str, Any]] = field(default_factory=dict)
    jobs: int = 1
    scheduler: str | None = None

    def __post_init__(self) -> None:
        if self.horizon < 1 or self.history < 2:
            raise InputError(f"need horizon >= 1 and history >= 2, got {self.horizon}, {self.history}")
        if self.goal not in GOAL_MODES:
            raise InputError(f"goal must be one of {GOAL_MODES}, got {self.goal!r}")
        if self.jobs < 1:
            raise InputError(f"jobs must be >= 1, got {self.jobs}")
        self.scheduler = check_scheduler(self.scheduler)

    def entry(self) -> dict[str, Any]:
        """The settings for a results ``config`` entry (where the work ran goes under ``"scheduler"``)."""
        return {k: v for k, v in asdict(self).items() if k not in ("jobs", "scheduler")}


def standard_split(data: Dataset, seed: int = 0) -> tuple[Dataset, Dataset, dict[str, Any]]:
    """The dataset's standard train/test split: by actor (meta['test_actors']), by name
    (meta['test_names']), or a seeded 70/30 split by trajectory. Returns (train, test, description)."""
    if data.meta.get("test_actors"):
        actors = list(data.meta["test_actors"])
        train, test = data.split_by_actor(actors)
        return train, test, {"kind": "actor", "test": actors}
    if data.meta.get("test_names"):
        names = set(data.meta["test_names"])
        test_idx = [i for i, n in enumerate(data.names) if n in names]
        train_idx = [i for i, n in enumerate(data.names) if n not in names]
        return data.subset(train_idx), data.subset(test_idx), {"kind": "names", "test": sorted(names)}
    train_idx, test_idx = split_indices(len(data), 0.3, seed)
    return (
        data.subset(train_idx),
        data.subset(test_idx),
        {"kind": "random", "seed": seed, "test": [data.names[i] for i in test_idx]},
    )


def window_goals(test: Dataset, windows: Windows, goal: str) -> np.ndarray:
    """The goal each window's goal-informed methods get: (B, g)."""
    if goal == "reach_end":
        if test.goals is None:
            raise InputError("goal='reach_end' needs a dataset with goals")
        return np.stack([test.goals[i] for i in windows.trajectory])
    return goal_of(test.representation, windows.future[:, -1, :])


def matched_windows(tests: Mapping[str, Dataset], history: int, horizon: int, n: int | None, seed: int
                    ) -> dict[str, Windows]:
    """One seeded window draw per representation; raises unless all give the same (trajectory, start)."""
    wins = {rep: make_windows(d.trajectories, history, horizon, n, seed) for rep, d in tests.items()}
    first = next(iter(wins.values()))
    if len(first) == 0:
        raise InputError(f"no test trajectory has history + horizon = {history + horizon} frames; "
                         "shorten the horizon")
    for rep, w in wins.items():
        if not (np.array_equal(w.trajectory, first.trajectory) and np.array_equal(w.start, first.start)):
            raise InputError(f"test windows of {rep} differ from the others; the datasets are not the same reaches")
    return wins


# ---- fitting -----------------------------------------------------------------------------------------
def gp_settings(train: Dataset, history: int, max_train_windows: int | None, preset: str = "default",
                options: Mapping[str, Any] | None = None) -> GPSettings:
    """The preset's settings for a GP fitted on ``train``; ``options`` (a method's options) may override any
    of them (:func:`humanpred.dynamics.presets.resolve_preset`)."""
    given = {k: v for k, v in (options or {}).items() if k in GPSettings.__dataclass_fields__}
    given.setdefault("max_windows", max_train_windows)
    return resolve_preset(preset, train.representation, training_windows(train.trajectories, history), history,
                          **{k: v for k, v in given.items() if k not in ("preset", "representation", "history")})


def _fit_predictor(method: Predictor, train: Dataset) -> None:
    """Fit ``method`` on ``train``; a GP's calibration holds out the training data's motion classes."""
    if method.uses_gp:
        method.dynamics.fit(train.trajectories, groups=train.classes)
        method.dim_ = method.dynamics.dim_
    else:
        method.fit(train.trajectories)


def fit_methods(train: Dataset, names: Sequence[str], history: int, max_train_windows: int | None, seed: int,
                method_options: Mapping[str, Mapping[str, Any]] | None = None, progress: bool = False,
                preset: str = "default") -> dict[str, Predictor]:
    """Fit methods by name on ``train``. GP methods (``uses_gp``) get the settings of ``preset`` for ``train``
    (:func:`gp_settings`: ``max_train_windows`` and a method's options override them) and ``seed``; methods
    whose GP settings are equal (e.g. ja_multistep and ja_trajopt) share one fit. Each predictor gets
    ``fit_time_s_``: seconds of the fit it uses, and a GP method ``gp_settings_``: its :class:`GPSettings`."""
    out: dict[str, Predictor] = {}
    shared: dict[str, Predictor] = {}
    for name in tqdm(list(names), desc="fitting", disable=not progress):
        options: dict[str, Any] = {"representation": train.representation, "history": history}
        cls = predictors.get_class(name)
        given = dict((method_options or {}).get(name, {}))
        settings = None
        if cls.uses_gp:
            settings = gp_settings(train, history, max_train_windows, preset, given)
            options.update({k: v for k, v in settings.dynamics_options().items() if k != "history"}, seed=seed)
            given = {k: v for k, v in given.items() if k not in GPSettings.__dataclass_fields__}
        options.update(given)
        method = predictors.get(name, **options)
        key = json.dumps(method.dynamics.get_config(), sort_keys=True, default=str) if cls.uses_gp else None
        if key is not None and key in shared:  # one GP fit serves every method with these settings
            first = shared[key]
            method.dynamics, method.dim_ = first.dynamics, first.dim_
            method.fit_time_s_ = first.fit_time_s_
        else:
            t0 = time.perf_counter()
            _fit_predictor(method, train)
            method.fit_time_s_ = time.perf_counter() - t0
            if key is not None:
                shared[key] = method
        if settings is not None:
            method.gp_settings_ = settings
        out[name] = method
    return out


# ---- prediction and scoring ----------------------------------------------------------------------------
def _solve_window(pred: Predictor, past: np.ndarray, goal: np.ndarray | None, steps: int
                  ) -> tuple[np.ndarray, bool, float]:
    """One window of a per-window solver: (states (steps, d), solver success, max constraint violation).
    A solver that raises or returns non-finite states counts as a failure (violation inf) and is scored as
    the GP rollout, the solver's starting point."""
    try:
        res = pred.predict_result(past, steps, goal)
        x = res.states
        ok = bool(res.solver.success) if res.solver is not None else True
        viol = float(res.solver.constraint_violation["max"]) if res.solver is not None else 0.0
    except HumanPredError:
        x, ok, viol = np.full((steps, past.shape[1]), np.nan), False, float("inf")
    if diverged(x).any():
        if pred.uses_gp:
            x = pred.dynamics.rollout(past, steps)[0]
        ok, viol = False, float("inf")
    return x, ok, viol


def _predict_batch(pred: Predictor, pasts: np.ndarray, goals: np.ndarray | None, steps: int) -> np.ndarray:
    return pred.predict_batch(pasts, steps, goals)


def predict_windows(pred: Predictor, pasts: np.ndarray, goals: np.ndarray | None, steps: int,
                    progress: bool = False) -> tuple[np.ndarray, dict[str, Any]]:
    """All windows' predictions (B, steps, d) and solver statistics. Per-window solvers run one task per
    window on the active executor (:func:`humanpred.evaluation.parallel.current`); diverged predictions are
    scored as standing still (the last observed state) and counted."""
    g = goals if pred.uses_goal else None
    ex = current()
    stats: dict[str, Any] = {}
    if pred.solves_per_window:
        items = [(pasts[b], None if g is None else g[b], steps) for b in range(len(pasts))]
        parts = ex.map(_solve_window, pred, items, desc=f"  {pred.name}", progress=progress)
        pred_all = np.stack([p[0] for p in parts])
        viol = np.array([p[2] for p in parts])
        finite = viol[np.isfinite(viol)]
        stats = {"trajopt_success_rate": float(np.mean([p[1] for p in parts])),
                 "trajopt_solver_errors": int(np.sum(~np.isfinite(viol))),
                 "trajopt_max_violation_mean": float(finite.mean()) if finite.size else 0.0}
    else:
        pred_all = Executor().map(_predict_batch, pred, [(pasts, g, steps)])[0]  # in this process
    bad = diverged(pred_all.reshape(len(pred_all), -1))
    if bad.any():
        pred_all[bad] = pasts[bad][:, -1:, :]
        stats["non_finite_windows"] = int(bad.sum())
    return pred_all, stats


def score_predictors(methods: Mapping[str, Predictor], tests: Mapping[str, Dataset], truth_rep: str, horizon: int,
                     history: int, n_windows: int | None, goal: str, seed: int, per_window: bool = False,
                     progress: bool = False, desc: str = "methods") -> tuple[dict[str, Any], dict[str, Any]]:
    """Score fitted methods on matched test windows: each method sees the windows of its own representation's
    test set; all are scored against the positions and goals of ``truth_rep``'s windows.

    Returns:
        ({method: {joint: summary (+ "per_window_mean" with ``per_window``), "fit_time_s",
        "predict_time_s_per_window", "representation", solver statistics}},
        {"windows": Windows of truth_rep, "truth": {joint: (B, D, 3)}, "predictions": {method: positions}}).
    """
    reps = {truth_rep, *(m.representation for m in methods.values())}
    wins = matched_windows({r: tests[r] for r in reps}, history, horizon, n_windows, seed)
    tw = wins[truth_rep]
    goals = window_goals(tests[truth_rep], tw, goal)
    truth = joint_positions(truth_rep, tw.future)
    results: dict[str, Any] = {}
    positions: dict[str, Any] = {}
    for name, pred in tqdm(list(methods.items()), desc=desc, disable=not progress):
        t0 = time.perf_counter()
        states, stats = predict_windows(pred, wins[pred.representation].past, goals, horizon, progress)
        dt = time.perf_counter() - t0
        pos = joint_positions(pred.representation, states)
        entry: dict[str, Any] = {}
        for j in truth:
            dist = per_step_distance(pos[j], truth[j])
            entry[j] = {**summarize(dist), **({"per_window_mean": dist.mean(axis=1).tolist()} if per_window else {})}
        entry.update(fit_time_s=float(getattr(pred, "fit_time_s_", 0.0)), predict_time_s_per_window=dt / len(tw),
                     representation=pred.representation, **stats)
        results[name] = entry
        positions[name] = pos
    return results, {"windows": tw, "truth": truth, "predictions": positions}


# ---- train/test experiments ----------------------------------------------------------------------------
def evaluate(
    train: Dataset,
    test: Dataset,
    methods: Sequence[str],
    config: ExperimentConfig | None = None,
    progress: bool = True,
    fitted: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Fit each method on ``train`` and score it on windows of ``test``.

    ``fitted``, if given, receives the fitted predictors by method name (e.g. to draw them afterwards).

    Returns:
        {method: {joint: summary, "fit_time_s": x, "predict_time_s_per_window": y, ...}} with summaries from
        :func:`summarize`, positions in metres (joint angles mapped by forward kinematics).
    """
    cfg = config or ExperimentConfig()
    if train.representation != test.representation or train.dim != test.dim:
        raise InputError(
            f"train ({train.representation}, d={train.dim}) and test ({test.representation}, "
            f"d={test.dim}) data differ in representation"
        )
    rep = test.representation
    methods = fit_methods(train, methods, cfg.history, cfg.max_train_windows, cfg.seed, cfg.method_options, progress,
                          cfg.preset)
    if fitted is not None:
        fitted.update(methods)
    with nullcontext() if active() is not None else Executor(cfg.jobs, cfg.scheduler):
        results, _ = score_predictors(methods, {rep: test}, rep, cfg.horizon, cfg.history, cfg.n_test_windows,
                                      cfg.goal, cfg.seed, progress=progress)
    return results


def run_experiment(
    data: Dataset,
    methods: Sequence[str],
    config: ExperimentConfig | None = None,
    test_data: Dataset | None = None,
    dataset_name: str | None = None,
    progress: bool = True,
    fitted: dict[str, Any] | None = None,
    scheduler: str | None = None,
) -> dict[str, Any]:
    """Train/test evaluation with the DESIGN.md results layout.

    With ``test_data``: train on all of ``data``, test on ``test_data``; otherwise the standard split
    (:func:`standard_split`). ``fitted`` receives the fitted predictors. ``scheduler`` (or
    ``config.scheduler``) runs the per-window solves on Dask: ``"local"`` or a scheduler address.
    """
    cfg = config or ExperimentConfig()
    if test_data is None:
        train, test, split = standard_split(data, cfg.seed)
    else:
        train, test, split = data, test_data, {"kind": "given"}
    name = dataset_name or str(data.meta.get("source", data.representation))
    fitted = {} if fitted is None else fitted
    with Executor(cfg.jobs, scheduler or cfg.scheduler) as ex:
        res = evaluate(train, test, methods, cfg, progress, fitted)
        where = ex.describe()
    settings = gp_settings_entry(fitted)
    config_entry = cfg.entry()
    config_entry.update(
        fps=data.fps,
        horizon_s=cfg.horizon / data.fps,
        representation=data.representation,
        n_train_trajectories=len(train),
        n_test_trajectories=len(test),
        training_size=_training_size(cfg.max_train_windows, settings),
        split=split,
        methods=list(methods),
        gp_settings=settings,
        scheduler=where,
    )
    return {name: res, "config": config_entry}


def gp_settings_entry(fitted: Mapping[str, Predictor]) -> dict[str, Any]:
    """{method: its resolved GP settings (:meth:`GPSettings.to_dict`)} of the fitted GP methods, for a results
    ``config``."""
    return {name: m.gp_settings_.to_dict() for name, m in fitted.items() if isinstance(
        getattr(m, "gp_settings_", None), GPSettings)}


def _training_size(max_train_windows: int | None, settings: Mapping[str, Any]) -> int | None:
    """The GP training windows a results file reports: the given cap, else the first GP method's."""
    if max_train_windows is not None or not settings:
        return max_train_windows
    first = next(iter(settings.values()))
    return None if first["gp"] == "sparse" else first["max_windows"]


def training_size_sweep(
    data: Dataset,
    methods: Sequence[str],
    sizes: Sequence[int],
    config: ExperimentConfig | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """The paper's Fig. 5 (first row): mean error vs GP training size.

    Returns:
        {"sizes": [...], "results": {size: {method: {joint: summary}}}, "config": {...}}. Methods that do
        not learn (vel_pred, zero_vel, lin_pred) are evaluated once and repeated for every size.
    """
    cfg = config or ExperimentConfig()
    train, test, split = standard_split(data, cfg.seed)
    learned = [m for m in methods if predictors.get_class(m).needs_fit]
    fixed = [m for m in methods if m not in learned]
    out: dict[str, Any] = {}
    with Executor(cfg.jobs, cfg.scheduler) as ex:
        fixed_res = evaluate(train, test, fixed, cfg, progress=False) if fixed else {}
        for size in tqdm(list(sizes), desc="training sizes", disable=not progress):
            c = ExperimentConfig(**{**asdict(cfg), "max_train_windows": int(size)})
            res = evaluate(train, test, learned, c, progress=False) if learned else {}
            out[str(size)] = {**fixed_res, **res}
        where = ex.describe()
    config_entry = cfg.entry()
    config_entry.update(fps=data.fps, split=split, representation=data.representation, sizes=list(sizes),
                        scheduler=where)
    return {"sizes": [int(s) for s in sizes], "results": out, "config": config_entry}

