"""benchmarks/generalisation.py's idea_scores: the other residual weights are the same fit rolled out with
another s (s = 0: the linear prior alone), and the objectives pick from the calibration's own record."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from humanpred.data import synthetic_reaches
from humanpred.data.windows import make_windows
from humanpred.dynamics.calibration import RESIDUAL_GRID, affine_rollout, velocity_rollout
from humanpred.dynamics.presets import resolve_preset, training_windows

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))


def test_idea_scores_are_the_same_fit_under_other_residual_weights():
    import generalisation as gen

    data = synthetic_reaches(n_reaches=12, seed=0, representation="wrist")
    settings = resolve_preset("default", "wrist", training_windows(data.trajectories, 10), max_windows=400,
                              gp="sparse", n_inducing=15, gp_options={"max_iter": 3})
    dyn = settings.build().fit(data.trajectories, groups=[f"g{i % 3}" for i in range(len(data))])
    test = make_windows(synthetic_reaches(n_reaches=4, seed=5, representation="wrist").trajectories, 10, 30,
                        n_windows=12, seed=0)
    vel = gen.wrist_error("wrist", velocity_rollout(test.past, 30), test.future)
    s_fit = dyn.calibration_.residual_weight
    ideas = gen.idea_scores("wrist", dyn, test.past, test.future, vel)
    assert dyn.calibration_.residual_weight == s_fit  # restored
    own = gen.wrist_error("wrist", dyn.rollout_batch(test.past, 30, return_var=False)[0], test.future) / vel
    assert np.isclose(ideas["residual_sweep"][str(round(s_fit, 2))], own)
    prior = gen.wrist_error("wrist", affine_rollout(dyn.prior_, test.past, 30), test.future) / vel
    assert np.isclose(ideas["residual_sweep"]["0.0"], prior)
    mean = np.array(dyn.calibration_.info["residual_ratio"])
    assert ideas["objective_mean"]["residual_weight"] == round(float(RESIDUAL_GRID[np.argmin(mean)]), 2)
    blend = ideas["variance_blend"]["gp_multistep/vel_pred"]
    lo, hi = sorted([ideas["residual_sweep"]["0.0"], ideas["residual_sweep"]["1.0"]])
    assert 0 <= ideas["variance_blend"]["rho_median"] <= 1 and lo - 0.05 <= blend <= hi + 0.05
