"""Experiments: per-step Euclidean error of predictors on test windows, mean and SEM, sweeps, reports.

The metric follows the paper: for each test window and prediction step, the Euclidean distance
between predicted and true position of each joint; the figure of merit is the mean over test windows
per step, with error bars the standard error of the mean (SD / sqrt(n_windows)).
Results follow DESIGN.md: {dataset: {method: {joint: {"per_step_mean", "per_step_sem", "mean"}}},
"config": {...}}.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from humanpred import predictors
from humanpred.data.dataset import Dataset, atomic_write_text
from humanpred.data.windows import Windows, make_windows, split_indices
from humanpred.errors import InputError
from humanpred.representation import goal_of, joint_positions

GOAL_MODES = ("last_step", "reach_end")


@dataclass
class ExperimentConfig:
    """Settings of one evaluation.

    Attributes:
        horizon: D, predicted steps per window.
        history: T, observed states per window.
        n_test_windows: test windows drawn at random start indices (None: every start index).
        max_train_windows: GP training windows (the paper's training size).
        seed: seed of the window draws and of the split where one is drawn.
        goal: ``"last_step"`` (the true state at the last predicted step, as in the paper's Fig. 5-6) or
            ``"reach_end"`` (the dataset's goal of the trajectory, as in the 1 s study).
        method_options: per-method keyword arguments for :func:`humanpred.predictors.get`.
    """

    horizon: int = 30
    history: int = 10
    n_test_windows: int | None = 200
    max_train_windows: int = 500
    seed: int = 0
    goal: str = "last_step"
    method_options: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.horizon < 1 or self.history < 2:
            raise InputError(f"need horizon >= 1 and history >= 2, got {self.horizon}, {self.history}")
        if self.goal not in GOAL_MODES:
            raise InputError(f"goal must be one of {GOAL_MODES}, got {self.goal!r}")


def per_step_distance(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Euclidean distance per window and step: (B, D, k), (B, D, k) -> (B, D)."""
    pred, truth = np.asarray(pred, dtype=np.float64), np.asarray(truth, dtype=np.float64)
    if pred.shape != truth.shape:
        raise InputError(f"prediction shape {pred.shape} != ground truth shape {truth.shape}")
    return np.linalg.norm(pred - truth, axis=-1)


def summarize(distances: np.ndarray) -> dict[str, Any]:
    """Per-step mean and SEM over windows, and the overall mean, of (B, D) distances."""
    d = np.asarray(distances, dtype=np.float64)
    n = d.shape[0]
    sem = d.std(axis=0, ddof=1) / np.sqrt(n) if n > 1 else np.zeros(d.shape[1])
    return {
        "per_step_mean": d.mean(axis=0).tolist(),
        "per_step_sem": sem.tolist(),
        "mean": float(d.mean()),
        "sd": float(d.mean(axis=1).std(ddof=1)) if n > 1 else 0.0,
        "n_windows": int(n),
    }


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
        {method: {joint: summary, "fit_time_s": x, "predict_time_s": y}} with summaries from
        :func:`summarize`, positions in metres (joint angles mapped by forward kinematics).
    """
    cfg = config or ExperimentConfig()
    if train.representation != test.representation or train.dim != test.dim:
        raise InputError(
            f"train ({train.representation}, d={train.dim}) and test ({test.representation}, "
            f"d={test.dim}) data differ in representation"
        )
    windows = make_windows(test.trajectories, cfg.history, cfg.horizon, cfg.n_test_windows, cfg.seed)
    if len(windows) == 0:
        raise InputError(
            f"no test trajectory has history + horizon = {cfg.history + cfg.horizon} frames; "
            "shorten the horizon"
        )
    goals = window_goals(test, windows, cfg.goal)
    truth = joint_positions(test.representation, windows.future)
    results: dict[str, Any] = {}
    shared_dynamics: dict[str, Any] = {}
    for name in tqdm(list(methods), desc="methods", disable=not progress):
        options = {"representation": train.representation, "history": cfg.history}
        if name in ("gp_multistep", "ja_multistep", "gp_trajopt", "ja_trajopt"):
            options.update(max_windows=cfg.max_train_windows, seed=cfg.seed)
        options.update(cfg.method_options.get(name, {}))
        method = predictors.get(name, **options)
        t0 = time.perf_counter()
        dynamics = getattr(method, "dynamics", None)
        key = json.dumps(dynamics.get_config(), sort_keys=True, default=str) if dynamics is not None else None
        if key is not None and key in shared_dynamics:
            # same GP settings as a method fitted before (e.g. ja_multistep and ja_trajopt): one fit serves both
            method.dynamics, method.dim_ = shared_dynamics[key], train.dim
        else:
            method.fit(train.trajectories)
            if key is not None:
                shared_dynamics[key] = method.dynamics
        if fitted is not None:
            fitted[name] = method
        t1 = time.perf_counter()
        pred = method.predict_batch(windows.past, cfg.horizon, goals if method.uses_goal else None)
        t2 = time.perf_counter()
        positions = joint_positions(test.representation, pred)
        entry: dict[str, Any] = {j: summarize(per_step_distance(positions[j], truth[j])) for j in truth}
        entry["fit_time_s"] = t1 - t0
        entry["predict_time_s_per_window"] = (t2 - t1) / len(windows)
        results[name] = entry
    return results


def run_experiment(
    data: Dataset,
    methods: Sequence[str],
    config: ExperimentConfig | None = None,
    test_data: Dataset | None = None,
    dataset_name: str | None = None,
    progress: bool = True,
    fitted: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Train/test evaluation with the DESIGN.md results layout.

    With ``test_data``: train on all of ``data``, test on ``test_data``; otherwise the standard split.
    ``fitted`` receives the fitted predictors and, under ``"_test"``, the test Dataset.
    """
    cfg = config or ExperimentConfig()
    if test_data is None:
        train, test, split = standard_split(data, cfg.seed)
    else:
        train, test, split = data, test_data, {"kind": "given"}
    name = dataset_name or str(data.meta.get("source", data.representation))
    res = evaluate(train, test, methods, cfg, progress, fitted)
    if fitted is not None:
        fitted["_test"] = test
    config_entry = asdict(cfg)
    config_entry.update(
        fps=data.fps,
        horizon_s=cfg.horizon / data.fps,
        representation=data.representation,
        n_train_trajectories=len(train),
        n_test_trajectories=len(test),
        training_size=cfg.max_train_windows,
        split=split,
        methods=list(methods),
    )
    return {name: res, "config": config_entry}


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
    learned = [m for m in methods if predictors.get(m, representation=data.representation).needs_fit]
    fixed = [m for m in methods if m not in learned]
    fixed_res = evaluate(train, test, fixed, cfg, progress=False) if fixed else {}
    out: dict[str, Any] = {}
    for size in tqdm(list(sizes), desc="training sizes", disable=not progress):
        c = ExperimentConfig(**{**asdict(cfg), "max_train_windows": int(size)})
        res = evaluate(train, test, learned, c, progress=False) if learned else {}
        out[str(size)] = {**fixed_res, **res}
    config_entry = asdict(cfg)
    config_entry.update(fps=data.fps, split=split, representation=data.representation, sizes=list(sizes))
    return {"sizes": [int(s) for s in sizes], "results": out, "config": config_entry}


def results_markdown(results: Mapping[str, Any], unit_scale: float = 1.0, unit: str = "") -> str:
    """A Markdown table: one row per (dataset, method), one column per joint: mean error ± SEM of the
    per-window mean, and the error at the last step."""
    lines = []
    for dataset, methods in results.items():
        if dataset == "config" or not isinstance(methods, Mapping):
            continue
        joints = [j for j in next(iter(methods.values())) if isinstance(next(iter(methods.values()))[j], dict)]
        head = " | ".join(f"{j} mean{unit} | {j} last step{unit}" for j in joints)
        lines += [f"**{dataset}**", "", f"| method | {head} |", "|---" * (1 + 2 * len(joints)) + "|"]
        for method, entry in methods.items():
            cells = []
            for j in joints:
                s = entry[j]
                sem_mean = s["sd"] / np.sqrt(s["n_windows"]) if s["n_windows"] > 1 else 0.0
                cells.append(f"{s['mean'] * unit_scale:.4f} ± {sem_mean * unit_scale:.4f}")
                cells.append(
                    f"{s['per_step_mean'][-1] * unit_scale:.4f} ± {s['per_step_sem'][-1] * unit_scale:.4f}"
                )
            lines.append(f"| {method} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def save_json(obj: Any, path: str | Path) -> Path:
    """Write JSON atomically (indent 1, finite floats only)."""
    return atomic_write_text(path, json.dumps(obj, indent=1, allow_nan=False) + "\n")
