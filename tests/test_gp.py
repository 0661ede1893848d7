"""TrajectoryGP (humanpred/gp/exact.py): equations (1)-(3) and (6) against scikit-learn, every analytic gradient
against finite differences, fitting, save/load, and the error classes of bad input."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from fdcheck import assert_jacobian
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import CubicSpline
from scipy.ndimage import gaussian_filter1d

from humanpred._io import atomic_savez
from humanpred.errors import (
    HumanPredError,
    InputError,
    ModelFileError,
    NotFittedError,
    NumericalError,
    UnknownNameError,
)
from humanpred.gp.exact import TrajectoryGP


def random_problem(seed=0, N=30, T=3, d=2, k=2):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(N, T, d))
    Y = np.sin(X.sum(axis=(1, 2)))[:, None] * np.arange(1, k + 1) + 0.1 * rng.normal(size=(N, k))
    hyper = dict(alpha1=rng.uniform(0.5, 2), alpha2=rng.uniform(0.5, 1.5),
                 theta=rng.uniform(0.1, 1.5, (T, d)), beta=rng.uniform(20, 200))
    return X, Y, hyper, rng


def spline_windows(seed=0, n=80, T=10):
    """The paper's synthetic 1-D data: values from {0, 0.3, 0.8, 1} joined by cubic interpolation."""
    rng = np.random.default_rng(seed)
    knots = rng.choice([0.0, 0.3, 0.8, 1.0], 12)
    traj = CubicSpline(np.arange(12) * 50, knots)(np.arange(551))
    idx = rng.choice(len(traj) - T, n, replace=False)
    return np.stack([traj[i:i + T, None] for i in idx]), np.stack([traj[i + T, None] for i in idx])


def joint_angle_windows(seed=0, n=60, T=10, d=17):
    """Smooth 17-D trajectories (cumulative sums of smoothed noise), like joint angles in radians."""
    rng = np.random.default_rng(seed)
    traj = np.cumsum(gaussian_filter1d(rng.normal(size=(400, d)), 8, axis=0), axis=0) * 0.02
    idx = rng.choice(len(traj) - T, n, replace=False)
    return np.stack([traj[i:i + T] for i in idx]), np.stack([traj[i + T] for i in idx])


def sklearn_gpr(X, Y, h):
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    ls = 1.0 / np.sqrt(h["alpha2"] * h["theta"].ravel())
    kernel = ConstantKernel(h["alpha1"], "fixed") * RBF(ls, "fixed") + WhiteKernel(1.0 / h["beta"], "fixed")
    gpr = GaussianProcessRegressor(kernel, optimizer=None, alpha=1e-12, normalize_y=False)
    return gpr.fit(X.reshape(len(X), -1), Y)


# ---------------------------------------------------------------- equations against scikit-learn
@pytest.mark.parametrize("k", [1, 3])
def test_matches_sklearn(k):
    X, Y, h, rng = random_problem(k=k)
    gp = TrajectoryGP(**h).fit(X, Y, optimize=False)
    sk = sklearn_gpr(X, Y, h)
    Xs = rng.normal(size=(9, *X.shape[1:]))
    mean, var = gp.predict(Xs, return_var=True)
    sk_mean, sk_std = sk.predict(Xs.reshape(9, -1), return_std=True)
    sk_mean, sk_var = sk_mean.reshape(9, k), (sk_std**2).reshape(9, -1)[:, 0]
    np.testing.assert_allclose(mean, sk_mean, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(var + 1.0 / h["beta"], sk_var, rtol=1e-6)  # sklearn's std includes the noise
    # sklearn sums the LML over output columns, as eq. (6) summed over k does
    np.testing.assert_allclose(gp.log_marginal_likelihood(), sk.log_marginal_likelihood_value_, rtol=1e-6)
    # eq. (1) itself
    np.testing.assert_allclose(gp.kernel(Xs, X), sk.kernel_.k1(Xs.reshape(9, -1), X.reshape(len(X), -1)),
                               rtol=1e-6, atol=1e-12)


def test_theta_none_means_ones_and_y_vector():
    X, Y, _, _ = random_problem(k=1)
    a = TrajectoryGP(beta=30.0).fit(X, Y[:, 0], optimize=False)
    b = TrajectoryGP(theta=np.ones(X.shape[1:]), beta=30.0).fit(X, Y, optimize=False)
    assert a.n_outputs_ == 1 and a.theta is None
    np.testing.assert_array_equal(a.predict(X[:4]), b.predict(X[:4]))


# ---------------------------------------------------------------- gradients
def test_lml_gradient_finite_differences():
    X, Y, h, rng = random_problem(seed=3, N=25, T=2, d=3, k=2)
    gp = TrajectoryGP(**h).fit(X, Y, optimize=False)
    lml, grad = gp.log_marginal_likelihood(eval_gradient=True)
    assert grad.shape == (2 * 3 + 3,)
    np.testing.assert_allclose(lml, gp.log_marginal_likelihood())
    assert_jacobian(lambda v: gp._lml_and_grad(v)[0], gp.log_hyperparameters, grad, rtol=1e-5, atol=1e-6)
    for _ in range(2):  # other random hyperparameters
        v = gp.log_hyperparameters + rng.normal(scale=0.5, size=grad.size)
        assert_jacobian(lambda u: gp._lml_and_grad(u)[0], v, gp._lml_and_grad(v)[1], rtol=1e-5, atol=1e-6)


def test_set_log_hyperparameters_roundtrip():
    X, Y, h, _ = random_problem()
    gp = TrajectoryGP(**h).fit(X, Y, optimize=False)
    v = gp.log_hyperparameters
    gp.set_log_hyperparameters(v + 0.1)
    np.testing.assert_allclose(gp.alpha1_, h["alpha1"] * np.exp(0.1))
    np.testing.assert_allclose(gp.theta_, h["theta"] * np.exp(0.1))
    ref = TrajectoryGP(**{key: val * np.exp(0.1) for key, val in h.items()}).fit(X, Y, optimize=False)
    np.testing.assert_allclose(gp.log_marginal_likelihood(), ref.log_marginal_likelihood(), rtol=1e-10)


def test_predict_gradients_finite_differences():
    X, Y, h, rng = random_problem(seed=5, N=20, T=3, d=2, k=2)
    gp = TrajectoryGP(**h).fit(X, Y, optimize=False)
    Xs = X[:3] + 0.3 * rng.normal(size=(3, 3, 2))
    mean, var, dmean, dvar = gp.predict_with_gradients(Xs)
    m0, v0 = gp.predict(Xs, return_var=True)
    np.testing.assert_allclose(mean, m0, rtol=1e-12)
    np.testing.assert_allclose(var, v0, rtol=1e-10, atol=1e-14)
    assert dmean.shape == (3, 2, 3, 2) and dvar.shape == (3, 3, 2)
    eye = np.eye(3)  # each window only affects its own prediction: block-diagonal full Jacobians
    assert_jacobian(lambda x: gp.predict(x), Xs, np.einsum("mctj,mn->mcntj", dmean, eye),
                    rtol=1e-5, atol=1e-8)
    assert_jacobian(lambda x: gp.predict(x, True)[1], Xs, np.einsum("mtj,mn->mntj", dvar, eye),
                    rtol=1e-5, atol=1e-8)
    from humanpred.gp import kernel as gp_kernel

    w = gp.alpha2_ * gp.theta_.ravel()  # the uncached path (loop over output columns) gives the same
    _, _, dm2, _ = gp_kernel.predictive_gradients(Xs.reshape(3, -1) - gp._mu, gp._Xc, gp.L_, gp.alpha_,
                                                  gp.alpha1_, w)
    np.testing.assert_allclose(dm2.reshape(dmean.shape), dmean, rtol=1e-12, atol=1e-14)
    # the mean and its Jacobian alone: float64 as above; float32's product within its precision
    m64, dm64 = gp.predict_mean_jacobian(Xs, np.float64)
    np.testing.assert_allclose(m64, mean, rtol=1e-10)
    np.testing.assert_allclose(dm64, dmean, rtol=1e-9, atol=1e-12 * np.abs(dmean).max())
    m32, dm32 = gp.predict_mean_jacobian(Xs, np.float32)
    assert m32.dtype == dm32.dtype == np.float64 and dm32.shape == dmean.shape
    err = np.abs(dm32 - dmean).max() / np.abs(dmean).max()
    assert 0 < err < 1e-5, err  # float32's rounding, not float64's (> 0) and not a wrong Jacobian
    # "auto": float32 for these small weights; float64 once the weights are large enough to cancel
    assert np.abs(gp.alpha_).max() < 100
    np.testing.assert_array_equal(gp.predict_mean_jacobian(Xs)[1], dm32)
    from humanpred.gp.kernel import F32_JACOBIAN_TOL, jacobian_dtype

    big = 1.01 * F32_JACOBIAN_TOL / (2 * np.finfo(np.float32).eps)
    assert jacobian_dtype("auto", np.array([0.99 * big])) == np.float32
    assert jacobian_dtype("auto", np.array([-big])) == np.float64 and jacobian_dtype(np.float64, 0.0) == np.float64
    with pytest.raises(UnknownNameError, match="auto"):
        jacobian_dtype("half", np.zeros(1))
    noisy = TrajectoryGP(**{**h, "beta": 1e12}).fit(np.concatenate([X, X + 1e-6]), np.concatenate([Y, Y + 0.1]),
                                                    optimize=False)  # near-duplicate windows: alpha ~ 1e5
    assert jacobian_dtype("auto", noisy.alpha_) == np.float64
    np.testing.assert_array_equal(noisy.predict_mean_jacobian(Xs)[1], noisy.predict_mean_jacobian(Xs, np.float64)[1])


# ---------------------------------------------------------------- fitting
@pytest.mark.parametrize("optimizer", ["cg", "lbfgsb"])
@pytest.mark.parametrize("data", ["spline_1d", "joint_angles_17d"])
def test_fit_increases_lml(optimizer, data):
    X, Y = spline_windows() if data == "spline_1d" else joint_angle_windows()
    gp = TrajectoryGP(optimizer=optimizer, max_iter=30).fit(X, Y)
    info = gp.fit_info_
    assert set(info) >= {"success", "message", "n_iter", "n_eval", "initial_value", "final_value", "time_s",
                         "at_bounds"}
    assert info["final_value"] > info["initial_value"] + 1.0
    np.testing.assert_allclose(gp.log_marginal_likelihood(), info["final_value"], rtol=1e-8)
    lo, hi = gp.bounds_["beta"]
    assert lo <= gp.beta_ <= hi * (1 + 1e-9)
    # one-step predictions beat "the state stays where it is"
    Xt, Yt = (spline_windows(seed=1, n=30) if data == "spline_1d" else joint_angle_windows(seed=0, n=90))
    err = np.abs(gp.predict(Xt[-30:]) - Yt[-30:]).mean()
    assert err < 0.5 * np.abs(Xt[-30:, -1] - Yt[-30:]).mean()


def test_cg_respects_bounds():
    X, Y = spline_windows(n=40)
    bounds = {"beta": (1.0, 50.0), "alpha1": (0.01, 0.2)}
    gp = TrajectoryGP(optimizer="cg", max_iter=20, bounds=bounds).fit(X, Y)
    assert 1.0 <= gp.beta_ <= 50.0 * (1 + 1e-12) and 0.01 <= gp.alpha1_ <= 0.2 * (1 + 1e-12)


def test_verbose_progress_and_given_init(capsys):
    X, Y = spline_windows(n=30)
    gp = TrajectoryGP(alpha1=0.1, beta=100.0, init="given", max_iter=3, verbose=True).fit(X, Y)
    info = gp.fit_info_
    assert info["n_iter"] <= 3
    # "given": the optimiser starts from the given values (LML there), and improves on them
    start = TrajectoryGP(alpha1=0.1, beta=100.0).fit(X, Y, optimize=False).log_marginal_likelihood()
    assert info["initial_value"] == pytest.approx(start, rel=1e-10)
    assert info["final_value"] == pytest.approx(gp.log_marginal_likelihood(), rel=1e-10) and info["final_value"] > start
    assert "TrajectoryGP" in capsys.readouterr().err  # verbose: a progress bar


# ---------------------------------------------------------------- jitter
def test_jitter_warns_then_raises():
    X, Y, _, _ = random_problem(N=10)
    X = np.concatenate([X, X])  # duplicate windows: K is singular
    Y = np.concatenate([Y, Y])
    with pytest.warns(RuntimeWarning, match="jitter"):
        gp = TrajectoryGP(beta=1e30, max_jitter=1e-2).fit(X, Y, optimize=False)
    assert gp.jitter_ > 0
    with pytest.raises(NumericalError, match="beta"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            TrajectoryGP(beta=1e30, jitter=1e-30, max_jitter=1e-29).fit(X, Y, optimize=False)


# ---------------------------------------------------------------- save / load
def test_save_load_roundtrip(tmp_path):
    X, Y = joint_angle_windows(n=40, T=4)
    gp = TrajectoryGP(optimizer="lbfgsb", max_iter=5).fit(X, Y)
    path = gp.save(tmp_path / "gp.npz")
    gp2 = TrajectoryGP.load(path)
    Xs = X[:5] + 0.01
    for a, b in zip(gp.predict(Xs, return_var=True), gp2.predict(Xs, return_var=True), strict=True):
        assert np.array_equal(a, b)
    assert gp2.fit_info_ == json.loads(json.dumps(gp.fit_info_))
    assert (gp2.alpha1_, gp2.alpha2_, gp2.beta_, gp2.optimizer) == (gp.alpha1_, gp.alpha2_, gp.beta_, "lbfgsb")
    assert (gp2.alpha1, gp2.theta) == (None, None)  # the settings as given
    header, arrays = gp.state_dict()
    gp3 = TrajectoryGP.from_state_dict(json.loads(json.dumps(header)), arrays)
    assert np.array_equal(gp3.predict(Xs), gp.predict(Xs))
    unfitted = TrajectoryGP.load(TrajectoryGP(alpha1=2.0, bounds={"beta": (1, 10)}).save(tmp_path / "u.npz"))
    assert not unfitted.is_fitted and unfitted.alpha1 == 2.0 and unfitted.bounds == {"beta": (1, 10)}


def test_bad_files_raise_model_file_error(tmp_path):
    X, Y, h, _ = random_problem()
    good = TrajectoryGP(**h).fit(X, Y, optimize=False).save(tmp_path / "gp.npz")
    with pytest.raises(ModelFileError):
        TrajectoryGP.load(tmp_path / "missing.npz")
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(good.read_bytes()[:200])
    with pytest.raises(ModelFileError):
        TrajectoryGP.load(corrupt)
    header, arrays = TrajectoryGP(**h).fit(X, Y, optimize=False).state_dict()
    for name, change in [("foreign", {"format": "humanpred.dataset"}), ("newer", {"format_version": 99}),
                         ("incomplete", {"settings": None})]:
        bad_header = np.array(json.dumps({**header, **change}))
        atomic_savez(tmp_path / f"{name}.npz", {"header": bad_header, **arrays})
        with pytest.raises(ModelFileError):
            TrajectoryGP.load(tmp_path / f"{name}.npz")


# ---------------------------------------------------------------- bad input
def test_not_fitted():
    gp = TrajectoryGP()
    X = np.zeros((3, 2, 1))
    for call in (lambda: gp.predict(X), lambda: gp.predict_with_gradients(X), gp.log_marginal_likelihood,
                 lambda: gp._lml_and_grad(np.zeros(5))):
        with pytest.raises(NotFittedError, match="call fit first"):
            call()


BAD_FIT = {
    "X 2-D": (np.zeros((5, 3)), np.zeros((5, 1))),
    "Y rows": (np.random.default_rng(0).normal(size=(5, 2, 1)), np.zeros((4, 1))),
    "Y 3-D": (np.random.default_rng(0).normal(size=(5, 2, 1)), np.zeros((5, 1, 1))),
    "strings": (np.array([[["a"]], [["b"]]]), np.zeros((2, 1))),
    "object": (np.array([[[None]], [[1.0]]], dtype=object), np.zeros((2, 1))),
    "NaN X": (np.array([[[np.nan]], [[1.0]]]), np.zeros((2, 1))),
    "inf Y": (np.array([[[0.0]], [[1.0]]]), np.array([[np.inf], [0.0]])),
    "one window": (np.zeros((1, 2, 1)), np.zeros((1, 1))),
    "complex": (np.ones((3, 2, 1)) * 1j, np.zeros((3, 1))),
}


@pytest.mark.parametrize("case", sorted(BAD_FIT))
def test_bad_fit_input(case):
    X, Y = BAD_FIT[case]
    with pytest.raises(InputError):
        TrajectoryGP().fit(X, Y, optimize=False)


@pytest.mark.parametrize("kwargs", [dict(alpha1=0.0), dict(alpha2=-1.0), dict(beta=0.0), dict(beta=np.nan),
                                    dict(theta=-np.ones((2, 1))), dict(optimizer="adam"), dict(init="x"),
                                    dict(bounds={"gamma": (1, 2)})])
def test_bad_settings(kwargs):
    with pytest.raises(InputError):
        TrajectoryGP(**kwargs)


def test_bad_predict_input_and_hand_set_hyperparameters():
    X, Y, h, _ = random_problem()
    gp = TrajectoryGP(**h).fit(X, Y, optimize=False)
    for bad in (X[0], X[:, :2], np.full((2, *X.shape[1:]), np.nan)):
        with pytest.raises(InputError):
            gp.predict(bad)
        with pytest.raises(InputError):
            gp.predict_with_gradients(bad)
    with pytest.raises(InputError):
        TrajectoryGP(theta=np.ones((4, 4))).fit(X, Y, optimize=False)
    with pytest.raises(InputError):
        gp.set_log_hyperparameters(np.zeros(3))
    gp.theta = -gp.theta  # a setting changed by hand is checked by the next fit
    with pytest.raises(InputError, match="theta"):
        gp.fit(X, Y, optimize=False)
    assert gp.is_fitted  # a refused fit leaves the fitted model as it was
    gp.theta = -gp.theta
    gp.alpha1 *= 2  # and takes effect there
    gp.fit(X, Y, optimize=False)
    ref = TrajectoryGP(**{**h, "alpha1": 2 * h["alpha1"]}).fit(X, Y, optimize=False)
    np.testing.assert_allclose(gp.predict(X[:3]), ref.predict(X[:3]), rtol=1e-12)
    with pytest.raises(AttributeError):  # the learned values change only through set_log_hyperparameters
        gp.alpha1_ = 1.0
    with pytest.raises(HumanPredError, match="theta"):  # what callers catch; the message names the setting
        TrajectoryGP(theta=-np.ones(X.shape[1:])).fit(X, Y, optimize=False)


# ---------------------------------------------------------------- properties
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), a1=st.floats(0.05, 20.0), log_beta=st.floats(-1.0, 6.0))
def test_variance_bounds_and_kernel_symmetry(seed, a1, log_beta):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(12, 3, 2))
    Y = rng.normal(size=(12, 2))
    gp = TrajectoryGP(alpha1=a1, theta=rng.uniform(0, 2, (3, 2)), beta=10.0**log_beta)
    gp.fit(X, Y, optimize=False)
    Xs = np.concatenate([X[:3], rng.normal(scale=3, size=(5, 3, 2))])
    _, var = gp.predict(Xs, return_var=True)
    assert np.all(var >= 0) and np.all(var <= a1 * (1 + 1e-12))
    K = gp.kernel(Xs, Xs)
    np.testing.assert_allclose(K, K.T, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(np.diag(K), a1, rtol=1e-12)


# ---------------------------------------------------------------- None = "not set" (scikit-learn behaviour)
def test_none_defaults_and_documented_values_without_optimisation():
    X, Y, _, _ = random_problem()
    gp = TrajectoryGP()
    assert (gp.alpha1, gp.alpha2, gp.theta, gp.beta) == (None, None, None, None)
    gp.fit(X, Y, optimize=False)
    assert (gp.alpha1_, gp.alpha2_, gp.beta_) == (1.0, 1.0, 1e4)
    np.testing.assert_array_equal(gp.theta_, np.ones(X.shape[1:]))
    assert (gp.alpha1, gp.alpha2, gp.theta, gp.beta) == (None, None, None, None)  # the settings stay as given
    ref = TrajectoryGP(alpha1=1.0, alpha2=1.0, theta=np.ones(X.shape[1:]), beta=1e4).fit(X, Y, optimize=False)
    np.testing.assert_allclose(gp.predict(X), ref.predict(X), rtol=1e-12)


def test_explicit_alpha1_equal_to_the_old_default_is_honoured():
    X, Y, _, _ = random_problem()
    v = float(Y.var(axis=0).mean())
    assert abs(v - 1.0) > 0.1  # so that the data-driven start differs from 1
    given = TrajectoryGP(alpha1=1.0, max_iter=3).fit(X, Y)
    auto = TrajectoryGP(max_iter=3).fit(X, Y)
    assert given.fit_info_["start"]["alpha1"] == 1.0
    np.testing.assert_allclose(auto.fit_info_["start"]["alpha1"], v, rtol=1e-12)
    np.testing.assert_allclose(auto.fit_info_["start"]["beta"], 100.0 / v, rtol=1e-12)
    # after fit the learned attributes hold the fitted values, the start is kept apart
    assert auto.alpha1_ != auto.fit_info_["start"]["alpha1"]
    np.testing.assert_allclose(auto.log_hyperparameters[0], np.log(auto.alpha1_))


def test_fitting_the_same_data_twice_gives_the_same_model():
    X, Y, _, _ = random_problem(seed=3)
    gp = TrajectoryGP(max_iter=15).fit(X, Y)
    first, lml1, info1 = gp.log_hyperparameters.copy(), gp.log_marginal_likelihood(), dict(gp.fit_info_)
    gp.fit(X, Y)
    np.testing.assert_array_equal(gp.log_hyperparameters, first)
    assert gp.log_marginal_likelihood() == lml1 and gp.fit_info_["initial_value"] == info1["initial_value"]
    # a setting changed by hand after a fit is the next fit's start
    gp.alpha1 = 2.5
    gp.fit(X, Y, optimize=False)
    assert gp.alpha1_ == 2.5
    # and the constructor's values survive a save/load round trip
    back = TrajectoryGP.from_state_dict(*TrajectoryGP(max_iter=15).fit(X, Y).state_dict())
    back.fit(X, Y)
    np.testing.assert_array_equal(back.log_hyperparameters, first)


def test_hyperparameters_object():
    from dataclasses import FrozenInstanceError

    from humanpred.gp import Hyperparameters

    h = Hyperparameters(2.0, 0.5, np.array([[1.0, 0.0], [3.0, 4.0]]), 50.0)
    back = Hyperparameters.from_log_vector(h.log_vector(), (2, 2))
    np.testing.assert_allclose(back.theta, h.theta, rtol=1e-15)
    assert back.theta[0, 1] == 0.0 and back.alpha1 == pytest.approx(2.0, rel=1e-15)  # log 0 = -inf: off
    np.testing.assert_array_equal(h.ard_weights(), [0.5, 0.0, 1.5, 2.0])
    header, arrays = h.to_state("theta")
    again = Hyperparameters.from_state(json.loads(json.dumps(header)), arrays, "theta")
    assert (again.alpha1, again.alpha2, again.beta) == (2.0, 0.5, 50.0)
    np.testing.assert_array_equal(again.theta, h.theta)
    with pytest.raises(FrozenInstanceError):
        h.alpha1 = 3.0
    with pytest.raises(ValueError):  # theta is a read-only copy
        h.theta[0, 0] = 2.0
    unset = Hyperparameters(beta=10.0)
    assert not unset.is_complete and unset.resolved((2, 1)).is_complete
    assert (unset.resolved((2, 1)).alpha1, unset.resolved((2, 1)).beta) == (1.0, 10.0)
    for bad in (dict(alpha1=0.0), dict(alpha2=np.inf), dict(beta=True), dict(beta=[1.0]), dict(theta=[[-1.0]]),
                dict(theta=np.ones(3))):
        with pytest.raises(InputError):
            Hyperparameters(**bad)
    with pytest.raises(InputError, match="theta has shape"):
        Hyperparameters(theta=np.ones((2, 2))).resolved((3, 2))
