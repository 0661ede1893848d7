"""Matplotlib figures: per-step error with SEM bars, training-size sweeps, Theta heat maps.

Every function writes a PNG (Agg backend, no display needed) and returns its path.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def _save(fig: Any, path: str | Path) -> Path:
    """Save a figure atomically (temporary file, then rename) and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=120, bbox_inches="tight")
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def plot_per_step_error(
    results: Mapping[str, Any],
    path: str | Path,
    fps: float | None = None,
    joints: Sequence[str] | None = None,
    title: str = "",
) -> Path:
    """Mean error per prediction step with SEM error bars, one panel per joint, one line per method.

    Args:
        results: {method: {joint: {"per_step_mean", "per_step_sem", ...}}} (one dataset's entry).
        fps: frame rate; with it the x axis is in seconds, otherwise in steps.
    """
    first = next(iter(results.values()))
    joints = list(joints or [j for j, v in first.items() if isinstance(v, Mapping)])
    fig, axes = plt.subplots(1, len(joints), figsize=(4.5 * len(joints), 3.6), squeeze=False)
    for ax, joint in zip(axes[0], joints, strict=True):
        for method, entry in results.items():
            if joint not in entry:
                continue
            m = np.asarray(entry[joint]["per_step_mean"])
            s = np.asarray(entry[joint]["per_step_sem"])
            x = np.arange(1, len(m) + 1) / (fps or 1.0)
            ax.errorbar(x, m, yerr=s, label=method, capsize=2, lw=1.3, elinewidth=0.8)
        ax.set_xlabel("prediction time (s)" if fps else "prediction step")
        ax.set_ylabel("mean error (m)" if joint != "state" else "mean error")
        ax.set_title(joint)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def plot_training_size(sweep: Mapping[str, Any], path: str | Path, joint: str | None = None) -> Path:
    """Mean error (with SEM of the per-window mean) against GP training size, per method."""
    sizes = sweep["sizes"]
    res = sweep["results"]
    methods = list(res[str(sizes[0])])
    joint = joint or next(j for j, v in res[str(sizes[0])][methods[0]].items() if isinstance(v, Mapping))
    fig, ax = plt.subplots(figsize=(5, 3.6))
    for m in methods:
        means = [res[str(s)][m][joint]["mean"] for s in sizes]
        sems = [res[str(s)][m][joint]["sd"] / np.sqrt(res[str(s)][m][joint]["n_windows"]) for s in sizes]
        ax.errorbar(sizes, means, yerr=sems, marker="o", label=m, capsize=2)
    ax.set_xscale("log")
    ax.set_xlabel("training windows")
    ax.set_ylabel(f"mean {joint} error")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_theta(theta: np.ndarray, path: str | Path, state_names: Sequence[str] | None = None) -> Path:
    """The learned Theta (T, d) as a heat map: state dimensions x time steps, latest step right (Fig. 4)."""
    theta = np.asarray(theta)
    T, d = theta.shape
    fig, ax = plt.subplots(figsize=(0.5 * T + 2.5, 0.28 * d + 1.5))
    im = ax.imshow(theta.T, aspect="auto", cmap="viridis", origin="upper")
    ax.set_xticks(range(T), [f"t-{T - 1 - t}" if t < T - 1 else "t" for t in range(T)], fontsize=7)
    ax.set_yticks(range(d), list(state_names) if state_names else [str(j) for j in range(d)], fontsize=7)
    ax.set_xlabel("time step in the window (latest right)")
    fig.colorbar(im, ax=ax, label="Theta")
    return _save(fig, path)


def plot_predictions(
    past: np.ndarray,
    truth: np.ndarray,
    predictions: Mapping[str, np.ndarray],
    path: str | Path,
    fps: float | None = None,
    labels: Sequence[str] | None = None,
) -> Path:
    """A prediction beside the ground truth, one panel per coordinate: past (T, k), truth (D, k),
    predictions {method: (D, k)} (positions or states)."""
    past, truth = np.asarray(past), np.asarray(truth)
    k = truth.shape[1]
    fig, axes = plt.subplots(1, k, figsize=(3.6 * k, 3.0), squeeze=False)
    dt = 1.0 / (fps or 1.0)
    tp = (np.arange(len(past)) - len(past) + 1) * dt
    tf = np.arange(1, len(truth) + 1) * dt
    for c, ax in enumerate(axes[0]):
        ax.plot(tp, past[:, c], color="0.4", lw=2, label="observed")
        ax.plot(tf, truth[:, c], color="k", lw=2, ls="--", label="ground truth")
        for m, p in predictions.items():
            ax.plot(tf, np.asarray(p)[:, c], lw=1.4, label=m)
        ax.set_title(labels[c] if labels else f"coordinate {c}")
        ax.set_xlabel("time (s)" if fps else "step")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    return _save(fig, path)


def plot_pose_fit(
    model_positions: Mapping[str, np.ndarray],
    measured: Mapping[str, np.ndarray],
    path: str | Path,
    title: str = "",
) -> Path:
    """A fitted pose beside the measured joint centres, in three views (front, side, top).

    Args:
        model_positions: {frame: (3,)} the model's frame positions (e.g. FK of the IK solution), metres.
        measured: {frame: (3,)} the mocap joint centres the IK was fitted to, same frame names.
    """
    chain = [f for f in ("pelvis", "thorax", "shoulder", "elbow", "wrist") if f in model_positions]
    views = (("front (y-z)", 1, 2), ("side (x-z)", 0, 2), ("top (x-y)", 0, 1))
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.2))
    for ax, (name, i, j) in zip(axes, views, strict=True):
        m = np.array([model_positions[f] for f in chain])
        ax.plot(m[:, i], m[:, j], "-o", color="tab:blue", lw=2.5, ms=6, label="model (IK fit)")
        for f in chain:
            if f in measured:
                p = np.asarray(measured[f])
                ax.plot(p[i], p[j], "x", color="tab:red", ms=10, mew=2)
                ax.plot([p[i], model_positions[f][i]], [p[j], model_positions[f][j]], ":", color="tab:red")
                err = 1000 * np.linalg.norm(p - model_positions[f])
                ax.annotate(f"{f} {err:.0f} mm", (p[i], p[j]), fontsize=7, xytext=(4, 4), textcoords="offset points")
        ax.plot([], [], "x", color="tab:red", label="mocap joint centre")
        ax.set_title(name)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="lower left")
    if title:
        fig.suptitle(title)
    return _save(fig, path)
