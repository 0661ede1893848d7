"""Scenes from data and fitted predictors: the window to show, the predictions and sampled rollouts, the page
that ``humanpred demo`` writes."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from humanpred.data.dataset import Dataset
from humanpred.dynamics.presets import HISTORY, HORIZON
from humanpred.errors import InputError
from humanpred.representation import goal_of
from humanpred.viewer.core import PredictionTrack, ViewerScene, wrist_path, write_html
from humanpred.viewer.placement import body_origin_of


# ---- scenes from data and predictors -------------------------------------------------------------
def pick_start(trajectory: np.ndarray, representation: str, history: int, horizon: int) -> int:
    """The frame where the prediction starts: the one whose next ``horizon`` frames move the wrist most
    (the middle of the reach), with at least ``history`` frames before it."""
    n = len(trajectory)
    if n < history + horizon:
        raise InputError(f"a trajectory of {n} frames is too short for history {history} + horizon {horizon}")
    wrist = wrist_path(representation, trajectory)
    starts = np.arange(history, n - horizon + 1)
    travel = np.linalg.norm(wrist[starts + horizon - 1] - wrist[starts - 1], axis=1)
    return int(starts[int(np.argmax(travel))])


def scene_from_predictors(
    test: Dataset,
    predictors: Mapping[str, Any],
    *,
    trajectory: int = 0,
    start: int | None = None,
    horizon: int = HORIZON,
    history: int = HISTORY,
    n_samples: int = 8,
    seed: int = 0,
    robot: str = "panda",
    title: str | None = None,
) -> ViewerScene:
    """A scene of one test window: past = frames [start - history, start), truth = [start, start + horizon).

    Each fitted predictor predicts ``horizon`` steps; goal-informed methods get the true wrist at the last
    predicted step (as in the evaluation). Predictors with GP dynamics (``.dynamics.sample``) also get
    ``n_samples`` sampled rollouts and the wrist's standard deviation over them.
    """
    if not 0 <= trajectory < len(test):
        raise InputError(f"trajectory index {trajectory} out of range: the test set has {len(test)} trajectories")
    traj = test.trajectories[trajectory]
    rep = test.representation
    if start is None:
        start = pick_start(traj, rep, history, horizon)
    if not history <= start <= len(traj) - horizon:
        raise InputError(f"start {start} must lie in [{history}, {len(traj) - horizon}] for this trajectory")
    past, truth = traj[start - history:start], traj[start:start + horizon]
    goal = goal_of(rep, truth[-1])
    tracks = []
    for name, pred in predictors.items():
        states = pred.predict(past, horizon, goal)
        samples = std = None
        dyn = getattr(pred, "dynamics", None)
        if n_samples > 1 and dyn is not None and hasattr(dyn, "sample"):
            samples = dyn.sample(past, horizon, n_samples, seed=seed)
            w = wrist_path(rep, samples)  # (n, D, 3)
            std = np.sqrt(np.sum(w.var(axis=0), axis=-1))
        tracks.append(PredictionTrack(name, states, wrist_std=std, samples=samples))
    target = test.goals[trajectory] if test.goals is not None else goal
    label = title or f"{test.names[trajectory]} frames {start - history}-{start + horizon}"
    return ViewerScene(rep, test.fps, past, truth, tracks, target=np.asarray(target)[-3:], robot=robot,
                       title=f"humanpred: {label}", body_origin=body_origin_of(test.meta))


def write_demo_page(
    test: Dataset,
    predictors: Mapping[str, Any],
    out: str | os.PathLike[str],
    *,
    trajectory: int = 0,
    horizon: int = HORIZON,
    history: int = HISTORY,
    **options: Any,
) -> Path | None:
    """For ``humanpred demo``: write ``out`` (e.g. ``results/page.html``) showing one test window with the
    fitted ``predictors``; returns the path, or None for data the viewer cannot show (the 1-D ``state``)."""
    if test.representation not in ("wrist", "arm", "joint_angles"):
        return None
    scene = scene_from_predictors(test, predictors, trajectory=trajectory, horizon=horizon, history=history,
                                  **options)
    return write_html(scene, out)
