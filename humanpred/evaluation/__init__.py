"""Experiments: metrics, the experiment runner (local or Dask), the paper's experiments (reproduce), reports."""

from __future__ import annotations

from humanpred.evaluation.metrics import per_step_distance, summarize
from humanpred.evaluation.parallel import Executor
from humanpred.evaluation.report import results_markdown, save_json
from humanpred.evaluation.runner import (
    GOAL_MODES,
    ExperimentConfig,
    evaluate,
    fit_methods,
    matched_windows,
    run_experiment,
    score_predictors,
    standard_split,
    training_size_sweep,
    window_goals,
)

__all__ = [
    "GOAL_MODES",
    "ExperimentConfig",
    "Executor",
    "evaluate",
    "fit_methods",
    "matched_windows",
    "per_step_distance",
    "results_markdown",
    "run_experiment",
    "save_json",
    "score_predictors",
    "standard_split",
    "summarize",
    "training_size_sweep",
    "window_goals",
]
