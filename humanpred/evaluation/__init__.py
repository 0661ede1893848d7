"""Experiments: metrics, the experiment runner, the paper's experiments (reproduce) and their reports."""

from __future__ import annotations

from humanpred.evaluation.runner import (  # noqa: F401
    GOAL_MODES,
    ExperimentConfig,
    evaluate,
    per_step_distance,
    results_markdown,
    run_experiment,
    save_json,
    standard_split,
    summarize,
    training_size_sweep,
    window_goals,
)

__all__ = [
    "ExperimentConfig",
    "GOAL_MODES",
    "evaluate",
    "per_step_distance",
    "results_markdown",
    "run_experiment",
    "save_json",
    "standard_split",
    "summarize",
    "training_size_sweep",
    "window_goals",
]
