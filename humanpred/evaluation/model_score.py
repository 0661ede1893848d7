"""Scoring a fitted GP dynamics model (e.g. a model file of ``humanpred fit``) on test data: ``humanpred evaluate
--model``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from humanpred import predictors
from humanpred.data.dataset import Dataset
from humanpred.errors import InputError
from humanpred.evaluation.parallel import Executor
from humanpred.evaluation.runner import ExperimentConfig, score_predictors
from humanpred.predictors.base import Predictor

__all__ = ["score_model"]


def score_model(
    dynamics: Any,
    test: Dataset,
    methods: Sequence[str],
    config: ExperimentConfig | None = None,
    dataset_name: str | None = None,
    progress: bool = True,
    split: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Score a fitted GP dynamics model (e.g. loaded from a model file) on windows of ``test``, with the
    DESIGN.md results layout of :func:`run_experiment`.

    The GP methods (``uses_gp``: gp_multistep, gp_trajopt, ja_*) use ``dynamics`` as it is; the analytic
    baselines need nothing learned. T is the model's (``config.history`` is not used). The results ``config``
    lists the scored windows (``test_windows``: trajectory name and last observed frame, for
    ``humanpred predict --data ... --trajectory NAME --at FRAME``).

    Raises:
        InputError: a method that must be trained (the LSTM), or test data of another representation or
            dimension than the model's.
    """
    cfg = config or ExperimentConfig()
    if test.dim != dynamics.dim_:
        raise InputError(f"the test data ({test.representation}) has d = {test.dim}; the model needs "
                         f"d = {dynamics.dim_}")
    fitted: dict[str, Predictor] = {}
    for name in methods:
        cls = predictors.get_class(name)
        if cls.needs_fit and not cls.uses_gp:
            raise InputError(f"{name} is trained on data and a model file holds GP dynamics only; leave {name} "
                             "out of --methods, or evaluate without --model to train it")
        fitted[name] = predictors.from_dynamics(name, dynamics, representation=test.representation,
                                                **cfg.method_options.get(name, {}))
    rep, history = test.representation, dynamics.history
    with Executor(cfg.jobs, cfg.scheduler) as ex:
        res, detail = score_predictors(fitted, {rep: test}, rep, cfg.horizon, history, cfg.n_test_windows,
                                       cfg.goal, cfg.seed, progress=progress)
        where = ex.describe()
    tw = detail["windows"]
    config_entry = {k: v for k, v in cfg.entry().items() if k not in ("max_train_windows", "preset")}  # the model's
    config_entry.update(
        history=history, fps=test.fps, horizon_s=cfg.horizon / test.fps, representation=rep,
        n_test_trajectories=len(test), split=dict(split or {"kind": "given"}), methods=list(methods),
        test_windows=[{"trajectory": test.names[i], "frame": int(s) + history - 1}
                      for i, s in zip(tw.trajectory, tw.start, strict=True)],
        scheduler=where,
    )
    return {dataset_name or str(test.meta.get("source", rep)): res, "config": config_entry}
