"""Matplotlib figures: per-step errors, training-size sweeps, Theta, predictions, pose fits, reaches."""

from __future__ import annotations

from humanpred.plots.data import (  # noqa: F401
    plot_reach,
)
from humanpred.plots.figures import (  # noqa: F401
    plot_per_step_error,
    plot_pose_fit,
    plot_predictions,
    plot_theta,
    plot_training_size,
)

__all__ = [
    "plot_per_step_error",
    "plot_pose_fit",
    "plot_predictions",
    "plot_reach",
    "plot_theta",
    "plot_training_size",
]
