import json

import numpy as np
import pytest

from humanpred.data import Dataset, synthetic_dataset
from humanpred.errors import InputError
from humanpred.evaluation.runner import (
    ExperimentConfig,
    per_step_distance,
    results_markdown,
    run_experiment,
    save_json,
    standard_split,
    summarize,
    training_size_sweep,
)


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
