"""The paper's metric: per-step Euclidean error of predicted joint positions, its mean and SEM over windows.

For each test window and prediction step, the Euclidean distance between predicted and true position of
each joint; the figure of merit is the mean over test windows per step, with error bars the standard error
of the mean (SD / sqrt(n_windows)).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from humanpred.errors import InputError

#: predictions beyond this (state units: metres, radians) count as diverged
DIVERGED = 1e6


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


def diverged(x: np.ndarray) -> np.ndarray:
    """(...,) bool: rows of predictions (..., d) that are non-finite or beyond :data:`DIVERGED` state units."""
    with np.errstate(invalid="ignore"):
        return ~np.all(np.isfinite(x) & (np.abs(x) < DIVERGED), axis=-1)
