import json

import numpy as np
import pytest

from humanpred.data import Dataset, synthetic_dataset
from humanpred.errors import InputError
from humanpred.evaluation.metrics import DIVERGED, per_step_distance, summarize
from humanpred.evaluation.parallel import Executor
from humanpred.evaluation.report import results_markdown, save_json
from humanpred.evaluation.runner import (
    ExperimentConfig,
    fit_methods,
    predict_windows,
    run_experiment,
    standard_split,
    training_size_sweep,
)
from humanpred.predictors.base import Predictor
from humanpred.trajopt import SQP


def test_metric_and_sem():
    pred = np.zeros((4, 2, 3))
    truth = np.zeros((4, 2, 3))
    truth[:, :, 0] = [[3.0, 1.0], [3.0, 1.0], [1.0, 1.0], [1.0, 5.0]]
    d = per_step_distance(pred, truth)
    np.testing.assert_allclose(d[:, 0], [3, 3, 1, 1])
    s = summarize(d)
    np.testing.assert_allclose(s["per_step_mean"], [2.0, 2.0])
    np.testing.assert_allclose(s["per_step_sem"][0], np.std([3, 3, 1, 1], ddof=1) / 2)
    assert s["mean"] == pytest.approx(2.0)
    with pytest.raises(InputError):
        per_step_distance(np.zeros((2, 3)), np.zeros((3, 3)))


def test_split_by_actor_and_names():
    trajs = [np.zeros((5, 3)) + i for i in range(4)]
    ds = Dataset("wrist", trajs, 120.0, ["x", "y", "z"], actors=["a", "a", "b", "c"],
                 meta={"test_actors": ["b", "c"]})
    train, test, split = standard_split(ds)
    assert train.actors == ["a", "a"] and test.actors == ["b", "c"] and split["kind"] == "actor"
    syn = synthetic_dataset(20, seed=1)
    train, test, _ = standard_split(syn)
    assert set(train.names).isdisjoint(test.names) and len(train) + len(test) == 20


def test_run_experiment_layout_and_paper_claim(tmp_path):
    data = synthetic_dataset(60, seed=0)
    cfg = ExperimentConfig(horizon=30, history=10, n_test_windows=120, max_train_windows=250)
    res = run_experiment(data, ["zero_vel", "vel_pred", "lin_pred", "gp_multistep"], cfg, progress=False)
    assert set(res) == {"synthetic", "config"}
    for m in ("zero_vel", "vel_pred", "lin_pred", "gp_multistep"):
        s = res["synthetic"][m]["state"]
        assert len(s["per_step_mean"]) == 30 and len(s["per_step_sem"]) == 30
        assert np.isfinite(s["mean"])
    # lin_pred gets the true last state as its goal, so its last-step error is zero
    assert res["synthetic"]["lin_pred"]["state"]["per_step_mean"][-1] == pytest.approx(0.0, abs=1e-12)
    # the paper's first claim: gp_multistep beats vel_pred
    assert res["synthetic"]["gp_multistep"]["state"]["mean"] < res["synthetic"]["vel_pred"]["state"]["mean"]
    assert res["config"]["horizon"] == 30 and res["config"]["fps"] == 120.0
    path = save_json(res, tmp_path / "r.json")
    assert json.loads(path.read_text())["config"]["training_size"] == 250
    table = results_markdown(res)
    assert "| gp_multistep |" in table


def test_training_size_sweep_improves():
    data = synthetic_dataset(60, seed=0)
    cfg = ExperimentConfig(n_test_windows=100)
    sweep = training_size_sweep(data, ["vel_pred", "gp_multistep"], [20, 300], cfg, progress=False)
    small = sweep["results"]["20"]["gp_multistep"]["state"]["mean"]
    large = sweep["results"]["300"]["gp_multistep"]["state"]["mean"]
    assert large < small
    assert sweep["results"]["20"]["vel_pred"] == sweep["results"]["300"]["vel_pred"]


def test_equal_gp_settings_share_one_fit_and_options_reach_the_methods():
    data = synthetic_dataset(20, seed=0)
    names = ["vel_pred", "gp_multistep", "gp_trajopt"]
    fitted = fit_methods(data, names, 10, 40, 3, {"gp_trajopt": {"solver": SQP(max_iter=7)}})
    assert fitted["gp_trajopt"].dynamics is fitted["gp_multistep"].dynamics  # one GP fit for both
    assert fitted["gp_trajopt"].solver.max_iter == 7
    assert fitted["gp_trajopt"].fit_time_s_ == fitted["gp_multistep"].fit_time_s_
    dyn = fitted["gp_multistep"].dynamics
    assert (dyn.max_windows, dyn.seed, dyn.n_windows_) == (40, 3, 40)
    other = fit_methods(data, names, 10, 40, 3, {"gp_trajopt": {"gp_options": {"max_iter": 2}}})
    assert other["gp_trajopt"].dynamics is not other["gp_multistep"].dynamics  # other GP settings: its own fit
    with pytest.raises(InputError, match="no option 'max_windows'"):
        fit_methods(data, ["vel_pred"], 10, 40, 3, {"vel_pred": {"max_windows": 5}})


def test_run_experiment_with_worker_processes_gives_the_same_results():
    data = synthetic_dataset(20, seed=2)
    cfg = ExperimentConfig(horizon=12, n_test_windows=4, max_train_windows=40,
                           method_options={"gp_trajopt": {"solver": SQP(max_iter=15)}})
    one = run_experiment(data, ["lin_pred", "gp_trajopt"], cfg, progress=False)
    two = run_experiment(data, ["lin_pred", "gp_trajopt"], ExperimentConfig(**{**cfg.__dict__, "jobs": 2}),
                         progress=False)
    assert one["config"]["scheduler"] == {"backend": "local", "jobs": 1} and two["config"]["scheduler"]["jobs"] == 2
    for m in ("lin_pred", "gp_trajopt"):
        assert one["synthetic"][m]["state"] == two["synthetic"][m]["state"]
    assert one["synthetic"]["gp_trajopt"]["trajopt_success_rate"] == two["synthetic"]["gp_trajopt"][
        "trajopt_success_rate"] > 0


class _Diverging(Predictor):
    """A stand-in solver whose second window blows up (tests the runner's bookkeeping)."""

    solves_per_window = True

    def _predict(self, past, steps, goal):
        return np.full((steps, past.shape[1]), 10 * DIVERGED if past[-1, 0] > 0.5 else past[-1, 0])


def test_diverged_predictions_are_scored_as_standing_still_and_counted():
    pasts = np.stack([np.zeros((3, 1)), np.ones((3, 1))])
    with Executor(jobs=1):
        states, stats = predict_windows(_Diverging(history=2), pasts, None, 4)
    np.testing.assert_array_equal(states[1], np.ones((4, 1)))  # the last observed state
    np.testing.assert_array_equal(states[0], np.zeros((4, 1)))
    assert stats == {"trajopt_success_rate": 0.5, "trajopt_solver_errors": 1, "trajopt_max_violation_mean": 0.0,
                     "non_finite_windows": 1}


def test_results_record_the_preset_and_the_gp_settings():
    from humanpred.data.sources import open_dataset

    data = open_dataset("synthetic-reaches", "wrist").subset(list(range(12)))
    cfg = ExperimentConfig(horizon=5, n_test_windows=4, max_train_windows=40, preset="paper",
                           method_options={"gp_multistep": {"gp_options": {"max_iter": 3}}})
    fitted: dict = {}
    res = run_experiment(data, ["vel_pred", "gp_multistep"], cfg, progress=False, fitted=fitted)
    settings = res["config"]["gp_settings"]
    assert res["config"]["preset"] == "paper" and set(settings) == {"gp_multistep"}
    assert (settings["gp_multistep"]["window_encoding"], settings["gp_multistep"]["mean"]) == ("absolute", "zero")
    assert settings["gp_multistep"]["overrides"] == ["max_windows", "gp_options"]
    assert fitted["gp_multistep"].dynamics.get_config()["gp_options"] == {"max_iter": 3}
    assert res["config"]["training_size"] == 40
