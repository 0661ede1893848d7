"""The GP presets: the "auto" rules, the paper's GP, overrides, and what a settings object builds and records."""

import json

import pytest

from humanpred.data import synthetic_dataset
from humanpred.dynamics.presets import (
    MAX_WINDOWS,
    N_INDUCING,
    SPARSE_ABOVE,
    dynamics_for_data,
    resolve_preset,
    training_windows,
)
from humanpred.errors import InputError, UnknownNameError


def test_the_default_rules():
    wrist = resolve_preset("default", "wrist", 5000)
    assert (wrist.window_encoding, wrist.mean, wrist.gp, wrist.calibrate) == ("relative", "linear", "sparse", True)
    assert wrist.n_inducing == N_INDUCING and wrist.overrides == ()
    # the wrist's calibration: every class alone (None), the balanced objective; the arm's: 5 folds, the worst fold
    assert (wrist.calibration_folds, wrist.calibration_objective) == (None, "balanced")
    assert wrist.build().calibration_folds is None and wrist.dynamics_options()["calibration_objective"] == "balanced"
    assert json.loads(json.dumps(wrist.to_dict()))["calibration_folds"] is None
    arm = resolve_preset("default", "arm", 5000)
    assert (arm.gp, arm.mean, arm.calibration_folds, arm.calibration_objective) == ("sparse", "linear", 5, "worst")
    assert "calibration_folds" not in arm.to_dict()  # the default number is left out of the record
    given = resolve_preset("default", "wrist", 5000, calibration_folds=3, calibration_objective="worst")
    assert (given.calibration_folds, given.calibration_objective) == (3, "worst")
    assert given.overrides == ("calibration_objective", "calibration_folds")
    with pytest.raises(InputError, match="calibration_folds must be"):
        resolve_preset("default", "wrist", 5000, calibration_folds=0)
    assert resolve_preset("default", "wrist", SPARSE_ABOVE).gp == "exact"  # every window fits the exact GP
    state = resolve_preset("default", "state", 10**9)
    assert (state.window_encoding, state.mean, state.gp, state.calibrate) == ("absolute", "zero", "exact", False)
    angles = resolve_preset("default", "joint_angles", 10**9)
    assert (angles.window_encoding, angles.mean, angles.gp, angles.calibrate) == ("relative", "zero", "exact", False)
    assert angles.max_windows == MAX_WINDOWS
    assert resolve_preset("default", "arm", 5000, history=2).mean == "zero"  # the linear prior needs T >= 3


def test_max_windows_caps_the_gp_before_the_exact_or_sparse_switch():
    capped = resolve_preset("default", "wrist", 50_000, max_windows=300)
    assert capped.gp == "exact" and capped.max_windows == 300 and capped.overrides == ("max_windows",)
    assert resolve_preset("default", "wrist", 50_000, max_windows=SPARSE_ABOVE + 1).gp == "sparse"


def test_the_paper_preset_and_overrides():
    paper = resolve_preset("paper", "wrist", 50_000)
    assert (paper.window_encoding, paper.mean, paper.gp, paper.calibrate) == ("absolute", "zero", "exact", False)
    given = resolve_preset("paper", "wrist", 50_000, mean="linear", gp="auto", calibrate=None, n_inducing=30)
    assert given.mean == "linear" and given.gp == "exact" and given.overrides == ("mean", "n_inducing")
    assert resolve_preset("default", "state", 10, gp="sparse").gp == "sparse"
    with pytest.raises(UnknownNameError, match="preset"):
        resolve_preset("fast", "wrist", 10)
    with pytest.raises(UnknownNameError, match="GP kind"):
        resolve_preset("default", "wrist", 10, gp="dense")
    with pytest.raises(UnknownNameError, match="GP setting"):
        resolve_preset("default", "wrist", 10, kernel="rbf")
    with pytest.raises(InputError, match="calibrate must be"):
        resolve_preset("default", "wrist", 10, calibrate="yes")
    with pytest.raises(InputError, match="max_windows must be"):
        resolve_preset("default", "wrist", 10, max_windows=0)


def test_settings_build_the_gp_they_record():
    data = synthetic_dataset(8, seed=0)
    dyn, settings = dynamics_for_data(data, "paper", seed=4, max_windows=40, gp_options={"max_iter": 3})
    assert settings.representation == "state" and training_windows(data.trajectories, 10) > 40
    config = dyn.get_config()
    for key, value in settings.dynamics_options().items():
        assert config[key] == value, key
    assert config["seed"] == 4
    recorded = json.loads(json.dumps(settings.to_dict()))
    assert recorded["preset"] == "paper" and recorded["overrides"] == ["max_windows", "gp_options"]
    with pytest.raises(AttributeError):
        settings.gp = "sparse"  # frozen


def test_max_windows_caps_the_sparse_gp_too_and_the_sparse_search_is_budgeted():
    from humanpred.dynamics.presets import SPARSE_GP_OPTIONS, estimated_fit_s

    full = resolve_preset("default", "wrist", 50_000)
    assert full.gp == "sparse" and full.max_windows is None  # all windows
    assert dict(full.gp_options) == SPARSE_GP_OPTIONS
    capped = resolve_preset("default", "wrist", 50_000, max_windows=5000)
    assert capped.gp == "sparse" and capped.max_windows == 5000
    dyn = capped.build()
    assert dyn.max_windows == 5000 and dyn.gp_options == SPARSE_GP_OPTIONS
    given = resolve_preset("default", "wrist", 50_000, gp_options={"max_iter": 200})
    assert dict(given.gp_options) == {**SPARSE_GP_OPTIONS, "max_iter": 200}
    assert dict(resolve_preset("paper", "wrist", 50_000, gp="sparse").gp_options) == {}
    # the estimate grows with the windows, linearly for the sparse GP and as N^3 for the exact GP
    assert estimated_fit_s(full, 50_000) > estimated_fit_s(full, 10_000) > 0
    exact = resolve_preset("default", "joint_angles", 10**6)
    assert estimated_fit_s(exact, 500) == pytest.approx(estimated_fit_s(exact, 1000) / 8)
    # one posterior pass per calibration fold: the wrist's folds are its classes, the arm's at most 5
    wrist, arm = full, resolve_preset("default", "arm", 50_000)
    assert wrist.calibration_folds is None and arm.calibration_folds == 5
    assert estimated_fit_s(wrist, 50_000, 9) > estimated_fit_s(wrist, 50_000, 3)
    assert estimated_fit_s(wrist, 50_000, 1) == estimated_fit_s(wrist, 50_000, 5)  # one class: 5 parts of it
    assert estimated_fit_s(arm, 50_000, 9) == estimated_fit_s(arm, 50_000, 5) > estimated_fit_s(arm, 50_000, 3)
    assert estimated_fit_s(wrist, 50_000, 0) == estimated_fit_s(arm, 50_000, 0)  # no classes: 5 parts each


def test_the_sparse_gp_fits_only_max_windows():
    from humanpred.data import synthetic_reaches

    data = synthetic_reaches(n_reaches=6, seed=0, representation="wrist")
    n = training_windows(data.trajectories, 10)
    settings = resolve_preset("default", "wrist", n, gp="sparse", max_windows=60, n_inducing=10, calibrate=False,
                              gp_options={"max_iter": 2})
    dyn = settings.build().fit(data.trajectories)
    assert n > 60 and dyn.n_windows_ == 60 == dyn.training_windows_["n"] and len(dyn.gp_.X_train_) == 60
