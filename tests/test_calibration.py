"""Held-out-group calibration of GPDynamics: residual weight s, variance scale c, ridge penalty."""

import json
from dataclasses import replace

import numpy as np
import pytest
from fdcheck import assert_jacobian

from humanpred.dynamics import calibration as cal
from humanpred.dynamics.calibration_value import SPEED_FLOOR, Calibration, window_accel, window_speed
from humanpred.dynamics.gp import GPDynamics
from humanpred.errors import InputError, ModelFileError, UnknownNameError


def _trajs(n=8, length=90, d=3, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, length)[:, None]
    return [np.sin(t * rng.uniform(0.5, 1.5, d) + rng.uniform(0, 6, d)) for _ in range(n)]


def _model(mean="linear", rep="relative", **kw):
    gp = {"alpha1": 0.8, "alpha2": 0.7, "theta": np.full((4, 3), 0.2), "beta": 1e3}
    return GPDynamics(history=4, window_encoding=rep, mean=mean, max_windows=60, optimize=False, gp_options=gp, **kw)


@pytest.mark.parametrize("rep", ["absolute", "relative"])
@pytest.mark.parametrize("mean", ["zero", "linear"])
def test_weighted_residual_gradients_match_finite_differences(rep, mean):
    dyn = _model(mean, rep).fit(_trajs())
    dyn.calibration_ = Calibration(residual_weight=0.37)
    w = _trajs(1, 30, seed=5)[0][10:14] + 0.05
    m, v, dmean, dvar = dyn.predict_next_with_gradients(w[None])
    np.testing.assert_allclose(m, dyn.predict_next(w[None])[0], rtol=1e-12)
    assert_jacobian(lambda x: dyn.predict_next(x[None])[0][0], w, dmean[0], rtol=1e-5, atol=1e-8)
    assert_jacobian(lambda x: dyn.predict_next(x[None])[1][0], w, dvar[0], rtol=1e-5, atol=1e-9)


def test_residual_weight_interpolates_between_the_prior_and_the_gp():
    dyn = _model("linear").fit(_trajs())
    W = np.stack([_trajs(1, 30, seed=5)[0][i:i + 4] for i in range(5)])
    full = dyn.predict_next(W)[0]
    dyn.calibration_ = Calibration(residual_weight=0.0)
    np.testing.assert_allclose(dyn.predict_next(W)[0], dyn.prior_(W), atol=1e-12)  # s = 0: the prior alone
    dyn.calibration_ = Calibration(residual_weight=0.25)
    np.testing.assert_allclose(dyn.predict_next(W)[0], dyn.prior_(W) + 0.25 * (full - dyn.prior_(W)), atol=1e-12)


def test_variance_scale_scales_rollout_variance_and_sample_spread():
    dyn = _model("constant_velocity").fit(_trajs())
    past = _trajs(1, 20, seed=9)[0][:4]
    mean, var = dyn.rollout(past, 5)
    s1 = dyn.sample(past, 1, n=50, seed=3, noise=True)
    speed = np.linalg.norm(past[-1] - past[-2])  # c(w) = c0 (speed / ref)^p = 4 here
    dyn.calibration_ = Calibration(variance_scale=1.0, variance_speed_power=2.0, variance_speed_ref=speed / 2.0)
    mean4, var4 = dyn.rollout(past, 5)
    np.testing.assert_allclose(mean4, mean, rtol=1e-12)  # the mean does not depend on c
    np.testing.assert_allclose(var4, 4.0 * var, rtol=1e-12)
    s4 = dyn.sample(past, 1, n=50, seed=3, noise=True)  # same draws, twice the deviation at the first step
    m0 = dyn.predict_next(past[None])[0]
    np.testing.assert_allclose(s4[:, 0] - m0, 2.0 * (s1[:, 0] - m0), rtol=1e-10, atol=1e-14)


def test_group_folds_keep_groups_whole():
    groups = ["a"] * 3 + ["b"] * 2 + ["c"] * 4 + ["d"]
    folds = cal.group_folds(10, groups, 3, seed=0)
    assert len(folds) == 3 and sorted(np.concatenate(folds).tolist()) == list(range(10))
    for f in folds:  # no group is split between folds
        for g in {groups[i] for i in f}:
            assert {i for i, x in enumerate(groups) if x == g} <= set(f.tolist())
    assert len(cal.group_folds(10, None, 4, seed=0)) == 4  # no groups: trajectories
    assert len(cal.group_folds(10, ["x"] * 10, 4, seed=0)) == 4  # one group: trajectories as well
    with pytest.raises(InputError, match="one group per trajectory"):
        cal.group_folds(10, ["a"] * 3, 3, seed=0)
    # None: every group alone; without groups TRAJECTORY_FOLDS parts
    alone = cal.group_folds(10, groups, None, seed=0)
    assert sorted(sorted({groups[i] for i in f}) for f in alone) == [["a"], ["b"], ["c"], ["d"]]
    assert len(cal.group_folds(10, None, None, seed=0)) == cal.TRAJECTORY_FOLDS
    GPDynamics(calibrate=True, calibration_folds=None)  # accepted


class _Stub:
    """A fake model: the mean rollout is s A + (1 - s) B, samples N(0, c sd^2)."""

    def __init__(self, A, B, sd):
        self.A, self.B, self.sd = A, B, sd
        self.calibration_ = Calibration()

    def rollout_batch(self, past, steps, return_var=True):
        s = self.calibration_.residual_weight
        return s * self.A + (1 - s) * self.B, None

    def sample(self, past, steps, n, seed=0, noise=False):
        rng = np.random.default_rng(seed)
        B, d = len(past), self.A.shape[2]
        c = np.repeat(self.calibration_.rollout_scale(past), n)[:, None, None]
        return np.sqrt(c) * self.sd * rng.standard_normal((B * n, steps, d))


def _fold(truth, past):
    f = cal.HeldOut.__new__(cal.HeldOut)
    f.past, f.future, f.ok = past, truth, True
    f.vel_error = cal.mean_error(cal.velocity_rollout(past, truth.shape[1]), truth)
    return f


def test_residual_weight_and_variance_scale_are_recovered_on_a_known_case():
    rng = np.random.default_rng(0)
    past = rng.normal(size=(40, 4, 3))
    A, B = rng.normal(size=(40, 6, 3)), rng.normal(size=(40, 6, 3))
    truth = 0.3 * A + 0.7 * B  # the best weight is 0.3
    s, info = cal.choose_residual_weight([_Stub(A, B, 1.0)], [_fold(truth, past)])
    assert s == pytest.approx(0.3) and np.argmin(info["residual_ratio"]) == 3
    truth = 2.0 * rng.standard_normal((40, 6, 3))  # samples sd 0.5 around 0: c = (2 / 0.5)^2 = 16
    c, p, q, info = cal.choose_variance_scale([_Stub(A, B, 0.5)], [_fold(truth, past)], 40, seed=1)
    assert c == pytest.approx(16.0, rel=0.2)  # 30 samples a window: their mean and sd are noisy
    assert p == 0.0 and q == 0.0  # the errors do not grow with the speed or the acceleration
    assert info["variance_passes"][0]["coverage_90"] < 0.5 and info["variance_passes"][1]["coverage_90"] > 0.8


def test_the_variance_scale_grows_with_speed_when_the_errors_do():
    rng = np.random.default_rng(4)
    past = rng.normal(size=(60, 4, 3))
    speed = window_speed(past)  # errors with sd 0.8 * speed / v_ref: variance ~ speed^2, p = 2
    ref = float(np.median(speed))
    truth = 0.8 * (speed / ref)[:, None, None] * rng.standard_normal((60, 6, 3))
    A = np.zeros((60, 6, 3))
    c, p, q, info = cal.choose_variance_scale([_Stub(A, A, 0.2)], [_fold(truth, past)], 60, seed=1, refs=(ref, 1.0))
    assert (p, q) == (2.0, 0.0) and c == pytest.approx(16.0, rel=0.25)  # c0 = (0.8 / 0.2)^2
    assert info["variance_powers"][int(np.argmin(info["variance_power_nll"]))] == (2.0, 0.0)
    accel = window_accel(past)  # now errors that grow with the acceleration (variance ~ a^1)
    aref = float(np.median(accel))
    truth = 0.8 * np.sqrt(accel / aref)[:, None, None] * rng.standard_normal((60, 6, 3))
    c, p, q, _ = cal.choose_variance_scale([_Stub(A, A, 0.2)], [_fold(truth, past)], 60, seed=1, refs=(ref, aref))
    assert (p, q) == (0.0, 1.0) and c == pytest.approx(16.0, rel=0.25)
    c = Calibration(variance_scale=3.0, variance_speed_power=2.0, variance_speed_ref=ref)
    still = np.zeros((1, 4, 3))  # at rest the factor is floored, not zero
    np.testing.assert_allclose(c.rollout_scale(np.concatenate([past[:2], still])),
                               [3.0 * (speed[0] / ref) ** 2, 3.0 * (speed[1] / ref) ** 2, 3.0 * SPEED_FLOOR**2])


def test_calibrated_fit_is_chosen_on_held_out_groups_and_saved(tmp_path):
    trajs = _trajs(9, 90)
    groups = ["slow"] * 3 + ["mid"] * 3 + ["fast"] * 3
    dyn = _model("linear", calibrate=True, calibration_folds=3, calibration_horizon=10,
                 calibration_windows=8).fit(trajs, groups=groups)
    c = dyn.calibration_
    info = c.info
    assert info["n_folds"] == 3 and info["grouped"]
    assert 0.0 <= c.residual_weight <= 1.0 and c.residual_weight in cal.RESIDUAL_GRID
    assert c.residual_weight == cal.RESIDUAL_GRID[int(np.argmin(info["residual_ratio"]))]
    assert c.variance_scale > 0 and np.isfinite(c.variance_scale)
    assert dyn.prior_.info["ridge_lambda_relative"] == info["ridge_lambda_relative"]  # the chosen penalty
    json.dumps(c.to_dict())  # stored in the JSON header
    back = GPDynamics.load(dyn.save(tmp_path / "c.npz"))
    assert back.calibration_ == c and back.calibration_.to_dict() == json.loads(json.dumps(c.to_dict()))
    assert c.variance_speed_ref > 0 and c.variance_speed_power in cal.SPEED_POWERS
    with pytest.raises(AttributeError):  # a value: changed only by replacing it
        c.residual_weight = 0.5
    past = trajs[0][:4]
    np.testing.assert_array_equal(back.rollout(past, 5)[1], dyn.rollout(past, 5)[1])
    np.testing.assert_array_equal(back.rollout(past, 5)[0], dyn.rollout(past, 5)[0])
    plain = _model("linear").fit(trajs)
    assert plain.calibration_ == Calibration() and plain.calibration_.info == {}
    assert Calibration().to_dict() == {"residual_weight": 1.0, "variance_scale": 1.0, "variance_speed_power": 0.0,
                                       "variance_speed_ref": 1.0, "variance_accel_power": 0.0,
                                       "variance_accel_ref": 1.0, "info": {}}


def test_bad_calibration_in_a_file_is_refused(tmp_path):
    dyn = _model("constant_velocity").fit(_trajs())
    path = dyn.save(tmp_path / "good.npz")
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(str(arrays["header"][()]))
    for field, value in (("residual_weight", 1.5), ("variance_scale", 0.0), ("variance_accel_power", -1.0)):
        bad = dict(header, calibration={**header["calibration"], field: value})
        np.savez(tmp_path / "bad.npz", **dict(arrays, header=np.array(json.dumps(bad))))
        with pytest.raises(ModelFileError, match=f"bad.npz: header\\['calibration'\\]\\['{field}'\\]"):
            GPDynamics.load(tmp_path / "bad.npz")
    for field, value in (("residual_weight", -0.1), ("variance_speed_ref", 0.0), ("variance_scale", np.inf)):
        with pytest.raises(InputError, match=f"Calibration.{field}"):
            Calibration(**{field: value})
    with pytest.raises(InputError, match="calibration_folds"):
        GPDynamics(calibrate=True, calibration_folds=1)
    with pytest.raises(InputError, match="at least 4 \\+ 500 frames"):
        _model("zero", calibrate=True, calibration_horizon=500).fit(_trajs())


def test_the_worst_objective_protects_the_worst_fold():
    rng = np.random.default_rng(2)
    past = rng.normal(size=(30, 4, 3))
    A, B = rng.normal(size=(30, 6, 3)), rng.normal(size=(30, 6, 3))
    folds = [_fold(0.1 * A + 0.9 * B, past), _fold(0.1 * A + 0.9 * B, past), _fold(A, past)]
    stubs = [_Stub(A, B, 1.0) for _ in folds]
    s_mean, info = cal.choose_residual_weight(stubs, folds)
    s_worst, _ = cal.choose_residual_weight(stubs, folds, objective="worst")
    assert s_mean < s_worst  # two folds want s = 0.1, one wants 1: the worst-case weight lies between
    worst = [max(cal.mean_error(s * A + (1 - s) * B, f.future) / f.vel_error for f in folds)
             for s in cal.RESIDUAL_GRID]
    assert s_worst == cal.RESIDUAL_GRID[int(np.argmin(worst))]
    with pytest.raises(UnknownNameError, match="worst"):
        GPDynamics(calibration_objective="median")


def test_the_guarded_objective_takes_the_best_mean_whose_worst_fold_is_at_most_one():
    # three choices over two folds: the best mean breaks the guard, the best worst has a poor mean
    ratios = np.array([[0.50, 0.80, 0.95],
                       [1.20, 0.99, 0.97]])
    assert cal._best(ratios, "mean") == 0
    assert cal._best(ratios, "worst") == 2
    assert cal._best(ratios, "guarded") == 1  # mean 0.895 beside 0.96, worst 0.99 <= 1
    # no choice within the guard: the worst-fold rule
    assert cal._best(ratios + 0.5, "guarded") == 2
    # the held-out folds of the rule above, through choose_residual_weight (one fold wants s = 1)
    rng = np.random.default_rng(2)
    past = rng.normal(size=(30, 4, 3))
    A, B = rng.normal(size=(30, 6, 3)), rng.normal(size=(30, 6, 3))
    folds = [_fold(0.1 * A + 0.9 * B, past), _fold(0.1 * A + 0.9 * B, past), _fold(A, past)]
    stubs = [_Stub(A, B, 1.0) for _ in folds]
    s, info = cal.choose_residual_weight(stubs, folds, objective="guarded")
    mean, worst = np.array(info["residual_ratio"]), np.array(info["residual_ratio_worst"])
    ok = worst <= cal.GUARD
    expected = cal.RESIDUAL_GRID[int(np.argmin(np.where(ok, mean, np.inf)))] if ok.any() \
        else cal.RESIDUAL_GRID[int(np.argmin(worst))]
    assert s == expected


def test_the_balanced_objective_averages_the_mean_and_the_worst_fold():
    # mean objective: choice 0 (mean 0.85, worst 1.20); worst: choice 2 (worst 0.97, mean 0.96); balanced: choice 1
    # ((0.895 + 0.99) / 2 = 0.9425 below (0.85 + 1.2) / 2 = 1.025 and (0.96 + 0.97) / 2 = 0.965)
    ratios = np.array([[0.50, 0.80, 0.95],
                       [1.20, 0.99, 0.97]])
    assert (cal._best(ratios, "mean"), cal._best(ratios, "worst"), cal._best(ratios, "balanced")) == (0, 2, 1)
    # choice 0 has the better mean (0.90 beside 0.925), but its worst fold costs it: 1.10 beside 0.9375
    assert cal._best(np.array([[0.5, 0.9], [1.3, 0.95]]), "balanced") == 1
    assert "balanced" in cal.OBJECTIVES
    GPDynamics(calibration_objective="balanced")  # accepted


def test_the_balanced_objective_keeps_the_worst_fold_for_the_ridge_penalty():
    trajs = _trajs(9, 90)
    groups = ["slow"] * 3 + ["mid"] * 3 + ["fast"] * 3
    dyn = _model("linear", calibrate=True, calibration_folds=3, calibration_horizon=10, calibration_windows=8,
                 calibration_objective="balanced").fit(trajs, groups=groups)
    info = dyn.calibration_.info
    worst = np.array(info["ridge_ratio_worst"])
    assert info["ridge_lambda_relative"] == cal.CALIBRATION_RIDGE_GRID[int(np.argmin(worst))]
    balanced = 0.5 * (np.array(info["residual_ratio"]) + np.array(info["residual_ratio_worst"]))
    assert dyn.calibration_.residual_weight == cal.RESIDUAL_GRID[int(np.argmin(balanced))]


def test_the_calibration_ridge_grid_reaches_constant_velocity():
    from humanpred.dynamics.means import constant_velocity, linear_autoregressive

    rng = np.random.default_rng(0)
    X = np.cumsum(rng.normal(size=(200, 12, 2)), axis=1)
    top = linear_autoregressive(X[:, :10], X[:, 10], penalty=float(cal.CALIBRATION_RIDGE_GRID[-1]))
    np.testing.assert_allclose(top.A, constant_velocity(10, 2).A, atol=1e-4)
    assert cal.CALIBRATION_RIDGE_GRID[-1] >= 1e6 and np.all(np.diff(cal.CALIBRATION_RIDGE_GRID) > 0)


def test_goal_informed_view_has_the_full_residual_and_trajopt_uses_it():
    from humanpred.dynamics import goal_informed
    from humanpred.predictors import from_dynamics

    rng = np.random.default_rng(4)
    trajs = [np.cumsum(rng.normal(scale=0.01, size=(40, 3)), axis=0) for _ in range(6)]
    dyn = GPDynamics(history=4, window_encoding="relative", mean="linear", max_windows=120, optimize=False)
    dyn.fit(trajs)
    assert dyn.goal_informed() is dyn  # s = 1 already
    dyn.calibration_ = replace(dyn.calibration_, residual_weight=0.3)
    view = dyn.goal_informed()
    assert goal_informed(dyn).calibration_ == view.calibration_ and goal_informed(view) is view
    assert view is not dyn and view.calibration_.residual_weight == 1.0 and dyn.calibration_.residual_weight == 0.3
    assert view.gp_ is dyn.gp_  # shared, not refitted
    w = trajs[0][None, :4]
    full = GPDynamics.__new__(GPDynamics)
    full.__dict__.update(dyn.__dict__, calibration_=Calibration())
    np.testing.assert_array_equal(view.predict_next(w)[0], full.predict_next(w)[0])
    assert not np.allclose(view.predict_next(w)[0], dyn.predict_next(w)[0])
    # gp_trajopt's problem is built on the view: its solution is the one of the s = 1 model
    goal = trajs[0][4 + 9]
    a = from_dynamics("gp_trajopt", dyn, representation="wrist").predict(trajs[0][:4], 10, goal)
    b = from_dynamics("gp_trajopt", full, representation="wrist").predict(trajs[0][:4], 10, goal)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_calibration_of_a_gp_with_unset_lengthscales_and_a_pickled_calibrated_model():
    import pickle

    trajs = _trajs(8, 90)  # optimize=False without theta: the GP's theta stays None (ones), the folds reuse it
    dyn = GPDynamics(history=4, window_encoding="relative", mean="linear", max_windows=60, optimize=False,
                     calibrate=True, calibration_folds=3, calibration_horizon=10, calibration_windows=8).fit(trajs)
    assert dyn.gp_.theta is None and dyn.calibration_.info["n_folds"] == 3
    back = pickle.loads(pickle.dumps(dyn))  # what joblib and Dask workers do with fitted predictors
    assert back.calibration_ == dyn.calibration_
    np.testing.assert_array_equal(back.rollout(trajs[0][:5], 5)[1], dyn.rollout(trajs[0][:5], 5)[1])
