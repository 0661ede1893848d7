"""SparseTrajectoryGP (humanpred/gp/sparse.py): the collapsed bound of Titsias (2009) against eq. (6) (inducing =
training windows) and GPyTorch's SGPR, every analytic gradient against finite differences, convergence to the
exact GP as M -> N, fitting, save/load, and the error classes of bad input."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from fdcheck import assert_jacobian
from test_gp import random_problem  # random windows, outputs and hyperparameters (N=30, T=3, d=2)

from humanpred._io import atomic_savez
from humanpred.errors import HumanPredError, InputError, ModelFileError, NotFittedError, NumericalError
from humanpred.gp import FIT_INFO_KEYS, SparseTrajectoryGP, TrajectoryGP
from humanpred.gp.inducing import kmeans_pp


# ---------------------------------------------------------------- the bound against eq. (6) and GPyTorch
@pytest.mark.parametrize("k", [1, 3])
def test_bound_equals_eq6_with_inducing_training_windows(k):
    X, Y, h, rng = random_problem(1, k=k)
    exact = TrajectoryGP(**h).fit(X, Y, optimize=False)
    sparse = SparseTrajectoryGP(**h).fit(X, Y, optimize=False, inducing=X)
    lml, g = exact.log_marginal_likelihood(eval_gradient=True)
    bound, gs = sparse.log_marginal_likelihood(eval_gradient=True)
    assert abs(bound - lml) <= 1e-8 * abs(lml)
    np.testing.assert_allclose(gs, g, rtol=1e-7, atol=1e-8 * np.abs(g).max())
    Xs = rng.normal(size=(7, 3, 2))
    for a, b in zip(sparse.predict(Xs, return_var=True), exact.predict(Xs, return_var=True), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-10)


def test_bound_is_below_eq6_and_rises_with_m():
    X, Y, h, _ = random_problem(2, N=60)
    lml = TrajectoryGP(**h).fit(X, Y, optimize=False).log_marginal_likelihood()
    bounds = [SparseTrajectoryGP(n_inducing=m, **h).fit(X, Y, optimize=False, inducing=X[:m])
              .log_marginal_likelihood() for m in (5, 20, 40, 60)]
    assert all(b <= lml + 1e-9 * abs(lml) for b in bounds)
    assert np.all(np.diff(bounds) > 0)  # nested inducing sets: the bound cannot fall
    assert abs(bounds[-1] - lml) <= 1e-8 * abs(lml)


def _gpytorch():
    try:
        import gpytorch
        import torch
    except ImportError:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail("gpytorch is not installed (pip install -e .[test])")
        pytest.skip("gpytorch not installed")
    torch.set_num_threads(1)  # the machine's cores are shared; one thread is also what numpy gets here
    return gpytorch, torch


def gpytorch_sgpr_bound(X, Y, Z, a1, w, beta):
    """GPyTorch's SGPR objective (InducingPointKernel over ScaleKernel(ARD RBF), float64) summed over the k
    columns (its mll is divided by N: multiplied back)."""
    gpytorch, torch = _gpytorch()
    Xt, Zt, Yt = (torch.as_tensor(a, dtype=torch.float64) for a in (X, Z, Y.T.copy()))
    lik = gpytorch.likelihoods.GaussianLikelihood(noise_constraint=gpytorch.constraints.GreaterThan(1e-12))
    lik.double()
    lik.noise = 1.0 / beta  # the default floor 1e-4 would clip beta = 1e4

    class SGPR(gpytorch.models.ExactGP):
        def __init__(self):
            super().__init__(Xt, Yt, lik)
            base = gpytorch.kernels.ScaleKernel(gpytorch.kernels.RBFKernel(ard_num_dims=X.shape[1])).double()
            base.outputscale = a1
            base.base_kernel.lengthscale = torch.as_tensor(1.0 / np.sqrt(w))[None]
            self.covar_module = gpytorch.kernels.InducingPointKernel(base, Zt.clone(), lik)

        def forward(self, x):
            return gpytorch.distributions.MultivariateNormal(torch.zeros(len(x), dtype=x.dtype),
                                                             self.covar_module(x))

    model = SGPR().double()
    model.train()
    mll = gpytorch.mlls.ExactMarginalLogLikelihood(lik, model)
    with torch.no_grad():
        out = model(Xt)
        return sum(float(mll(out, y)) for y in Yt) * len(X)


@pytest.mark.slow  # importing torch + gpytorch takes 10-30 s on the shared machine
@pytest.mark.parametrize("beta", [50.0, 1e4])
def test_bound_matches_gpytorch_sgpr(beta):
    _gpytorch()
    X, Y, h, _ = random_problem(3, N=150, T=4, d=3, k=3)
    h["beta"] = beta
    gp = SparseTrajectoryGP(n_inducing=25, **h).fit(X, Y, optimize=False)
    Z = gp.inducing_.reshape(25, -1)
    ref = gpytorch_sgpr_bound(X.reshape(len(X), -1), Y, Z, h["alpha1"], h["alpha2"] * h["theta"].ravel(), beta)
    assert abs(gp.log_marginal_likelihood() - ref) <= 1e-6 * abs(ref)


# ---------------------------------------------------------------- gradients against finite differences
@pytest.mark.parametrize("k,chunk", [(1, 4096), (3, 7)])
def test_bound_gradient_fd(k, chunk):
    X, Y, h, _ = random_problem(4, N=50, k=k)
    gp = SparseTrajectoryGP(n_inducing=10, chunk_size=chunk, **h).fit(X, Y, optimize=False)
    v0 = gp.log_hyperparameters
    _, g, gZ = gp.log_marginal_likelihood(eval_gradient=True, wrt_inducing=True)

    def bound_at(v):
        gp.set_log_hyperparameters(v)
        return np.array(gp.log_marginal_likelihood())

    assert_jacobian(bound_at, v0, g, rtol=1e-5, atol=1e-6 * np.abs(g).max())
    gp.set_log_hyperparameters(v0)
    Z0 = gp.inducing_.copy()

    def bound_z(Z):
        return np.array(SparseTrajectoryGP(**h).fit(X, Y, optimize=False, inducing=Z).log_marginal_likelihood())

    assert_jacobian(bound_z, Z0, gZ, rtol=1e-5, atol=1e-6 * np.abs(gZ).max())


def test_chunking_does_not_change_the_bound():
    X, Y, h, _ = random_problem(5, N=53)
    a = SparseTrajectoryGP(n_inducing=9, chunk_size=4096, **h).fit(X, Y, optimize=False)
    b = SparseTrajectoryGP(n_inducing=9, chunk_size=5, **h).fit(X, Y, optimize=False)
    assert abs(a.log_marginal_likelihood() - b.log_marginal_likelihood()) <= 1e-11 * abs(b.log_marginal_likelihood())
    np.testing.assert_allclose(a.log_marginal_likelihood(True)[1], b.log_marginal_likelihood(True)[1], rtol=1e-9)


def test_predictive_gradients_fd_and_layout():
    X, Y, h, rng = random_problem(6, N=60, k=3)
    gp = SparseTrajectoryGP(n_inducing=12, **h).fit(X, Y, optimize=False)
    Xs = rng.normal(size=(4, 3, 2))
    mean, var, dmean, dvar = gp.predict_with_gradients(Xs)
    exact = TrajectoryGP(**h).fit(X, Y, optimize=False).predict_with_gradients(Xs)
    assert [a.shape for a in (mean, var, dmean, dvar)] == [a.shape for a in exact]
    m2, v2 = gp.predict(Xs, return_var=True)
    np.testing.assert_allclose(mean, m2, rtol=1e-12)
    np.testing.assert_allclose(var, v2, rtol=1e-12)
    for i in range(len(Xs)):
        assert_jacobian(lambda x: gp.predict(x[None])[0], Xs[i], dmean[i], rtol=1e-5, atol=1e-8)
        assert_jacobian(lambda x: gp.predict(x[None], return_var=True)[1][0], Xs[i], dvar[i], rtol=1e-5, atol=1e-8)
    m64, dm64 = gp.predict_mean_jacobian(Xs, np.float64)  # the mean and its Jacobian alone
    np.testing.assert_allclose(m64, mean, rtol=1e-12)
    np.testing.assert_allclose(dm64, dmean, rtol=1e-12, atol=1e-14)
    err = np.abs(gp.predict_mean_jacobian(Xs, np.float32)[1] - dmean).max() / np.abs(dmean).max()  # float32's product
    assert 0 < err < 1e-5, err


# ---------------------------------------------------------------- convergence to the exact GP as M -> N
def test_predictions_converge_to_exact_gp():
    X, Y, h, rng = random_problem(7, N=120, k=2)
    Xs = X[:30] + 0.1 * rng.normal(size=(30, 3, 2))  # test windows near the data
    m_ex, v_ex = TrajectoryGP(**h).fit(X, Y, optimize=False).predict(Xs, return_var=True)
    errs = []
    for m in (5, 20, 60, 100, 120):
        m_sp, v_sp = SparseTrajectoryGP(n_inducing=m, **h).fit(X, Y, optimize=False).predict(Xs, return_var=True)
        errs.append((np.sqrt(np.mean((m_sp - m_ex) ** 2)), np.sqrt(np.mean((v_sp - v_ex) ** 2))))
    errs = np.array(errs)  # RMS differences of mean and variance (k-means++ inducing windows)
    assert np.all(np.diff(errs[:, 0]) < 0) and np.all(np.diff(errs[:, 1]) < 0)
    assert errs[-1].max() < 1e-9  # M = N: all training windows are the inducing windows
    assert errs[0].min() > 0.1  # M = 5 is a real approximation (the test could not fail otherwise)


def test_variance_keeps_its_digits_for_a_confident_gp():
    """With a large signal (a1), a large noise precision (beta) and long lengthscales, k*^T Cv k* cancels against
    a1: Cv's entries reach 1e5 while the variance is 1e-7. The sparse GP computes it in a stable form; with M = N
    (every training window an inducing one) it must equal the exact GP's (triangular-solve) variance."""
    X, Y, h, rng = random_problem(11, N=60, k=2)
    h = {**h, "alpha1": 200.0, "beta": 1e7, "alpha2": 0.01 * h["alpha2"]}
    Xs = X[:20] + 1e-3 * rng.normal(size=(20, 3, 2))  # near the data
    _, v_ex, _, dv_ex = TrajectoryGP(**h).fit(X, Y, optimize=False).predict_with_gradients(Xs)
    gp = SparseTrajectoryGP(n_inducing=60, **h).fit(X, Y, optimize=False)
    _, v_sp = gp.predict(Xs, return_var=True)
    assert 0 < v_ex.min() and v_ex.max() < 1e-6 and np.abs(gp.Cv_).max() > 1e4
    np.testing.assert_allclose(v_sp, v_ex, rtol=1e-3, atol=1e-4 * v_ex.max())
    _, v2, _, dv = gp.predict_with_gradients(Xs)  # the same variance on the gradient path; its gradient the
    np.testing.assert_allclose(v2, v_sp, rtol=1e-12)  # exact GP's (itself checked by finite differences)
    np.testing.assert_allclose(dv, dv_ex, rtol=1e-3, atol=1e-4 * np.abs(dv_ex).max())
    Ks = gp._kstar(gp._flat(Xs))
    direct = gp._a1 - np.einsum("mb,mb->m", Ks @ gp.Cv_, Ks)  # the direct form: errors above the variance
    assert np.abs(direct - v_ex).max() > v_ex.max()


# ---------------------------------------------------------------- fitting
@pytest.mark.parametrize("optimizer", ["lbfgsb", "cg"])
def test_fit_raises_the_bound(optimizer):
    X, Y, _, _ = random_problem(8, N=80)
    gp = SparseTrajectoryGP(n_inducing=15, optimizer=optimizer, max_iter=40).fit(X, Y)
    info = gp.fit_info_
    assert info["final_value"] > info["initial_value"]
    assert info["n_eval"] >= 2 and gp.inducing_source_ == "k-means++" and len(gp.inducing_) == 15
    assert gp.theta_.shape == (3, 2) and gp.alpha1_ > 0 and gp.beta_ > 0
    assert np.isclose(gp.fit_info_["value"], gp.log_marginal_likelihood())


def test_subset_and_inducing_optimisation():
    X, Y, _, _ = random_problem(9, N=120)
    sub = SparseTrajectoryGP(n_inducing=10, n_subset=50, max_iter=30).fit(X, Y)
    assert sub.fit_info_["n_optimized_on"] == 50 and sub.fit_info_["n_train"] == 120
    fixed = SparseTrajectoryGP(n_inducing=6, max_iter=30).fit(X, Y)
    moved = SparseTrajectoryGP(n_inducing=6, max_iter=30, optimize_inducing=True).fit(X, Y)
    assert moved.log_marginal_likelihood() > fixed.log_marginal_likelihood()
    assert not np.allclose(moved.inducing_, fixed.inducing_)


@pytest.mark.parametrize("optimizer", ["lbfgsb", "cg"])
def test_bounds_are_honoured_and_reported(optimizer):
    X, Y, _, _ = random_problem(16, N=60)  # noise SD 0.1, and 8 inducing windows explain less: beta < 100
    gp = SparseTrajectoryGP(n_inducing=8, max_iter=20, optimizer=optimizer, bounds={"beta": (1e3, 2e3)}).fit(X, Y)
    assert 1e3 * (1 - 1e-12) <= gp.beta_ <= 2e3 and "beta:lower" in gp.fit_info_["at_bounds"]


def test_unset_hyperparameters_without_optimisation():
    X, Y, _, _ = random_problem(10)
    gp = SparseTrajectoryGP(n_inducing=5).fit(X, Y, optimize=False)
    assert (gp.alpha1_, gp.alpha2_, gp.beta_) == (1.0, 1.0, 1e4)
    np.testing.assert_array_equal(gp.theta_, np.ones((3, 2)))


def test_kmeans_pp_is_seeded_and_spreads():
    rng = np.random.default_rng(11)
    centres = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    X = np.concatenate([c + 0.1 * rng.normal(size=(50, 2)) for c in centres])
    Z = kmeans_pp(X, 3, seed=4)
    np.testing.assert_array_equal(Z, kmeans_pp(X, 3, seed=4))
    d = np.linalg.norm(Z[:, None] - centres[None], axis=2)
    assert np.all(d.min(axis=0) < 0.1)  # one centre found per cluster
    with pytest.raises(InputError, match="n_inducing"):
        kmeans_pp(X, 151)


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("kwargs,match", [
    ({"n_inducing": 0}, "n_inducing"), ({"n_inducing": 2.5}, "n_inducing"), ({"n_inducing": True}, "n_inducing"),
    ({"optimizer": "adam"}, "lbfgsb"), ({"bounds": {"gamma": (1, 2)}}, "bounds"), ({"alpha1": -1.0}, "alpha1"),
    ({"theta": np.full((3, 2), np.nan)}, "NaN"), ({"n_subset": 1}, "n_subset"), ({"chunk_size": 0}, "chunk_size"),
])
def test_bad_settings(kwargs, match):
    with pytest.raises(InputError, match=match):
        SparseTrajectoryGP(**kwargs)


def test_bad_data():
    X, Y, _, _ = random_problem(12)
    gp = SparseTrajectoryGP(n_inducing=5)
    bad = X.copy()
    bad[3, 1, 0] = np.nan
    cases = [((bad, Y), "NaN"), ((X[:, 0], Y), "N, T, d"), ((X, Y[:-1]), "rows"), ((X[:1], Y[:1]), "at least 2")]
    for args, match in cases:
        with pytest.raises(InputError, match=match):
            gp.fit(*args, optimize=False)
    with pytest.raises(InputError, match="inducing"):
        gp.fit(X, Y, optimize=False, inducing=X[:, :2])
    with pytest.raises(InputError, match="theta"):
        SparseTrajectoryGP(theta=np.ones((4, 2))).fit(X, Y, optimize=False)
    with pytest.raises(NotFittedError, match="fit first"):
        gp.predict(X)
    gp.fit(X, Y, optimize=False)
    with pytest.raises(InputError, match="trained on"):
        gp.predict(X[:, :2])
    with pytest.raises(InputError, match="entries"):
        gp.set_log_hyperparameters(np.zeros(3))
    assert issubclass(InputError, HumanPredError)


def test_duplicate_inducing_windows_jitter_then_error():
    X, Y, h, _ = random_problem(15)
    Z = np.concatenate([X[:5], X[:5]])  # Kmm exactly singular
    with pytest.warns(RuntimeWarning, match="inducing windows"):
        gp = SparseTrajectoryGP(**h).fit(X, Y, optimize=False, inducing=Z)
    assert gp.jitter_ > 0 and np.isfinite(gp.log_marginal_likelihood())
    with pytest.raises(NumericalError, match="n_inducing"):
        SparseTrajectoryGP(max_jitter=1e-12, **h).fit(X, Y, optimize=False, inducing=Z)


# ---------------------------------------------------------------- save / load
def test_save_load_round_trip(tmp_path):
    X, Y, _, rng = random_problem(13)
    gp = SparseTrajectoryGP(n_inducing=8, max_iter=10, n_subset=30).fit(X, Y)
    path = gp.save(tmp_path / "sparse.npz")
    back = SparseTrajectoryGP.load(path)
    Xs = rng.normal(size=(5, 3, 2))
    for a, b in zip(back.predict_with_gradients(Xs), gp.predict_with_gradients(Xs), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-14)  # inducing windows stored uncentred: round-off
    assert back.fit_info_["final_value"] == gp.fit_info_["final_value"] and back.n_subset == 30
    np.testing.assert_allclose(back.inducing_, gp.inducing_, rtol=1e-14, atol=1e-15)
    assert back.alpha1_ == gp.alpha1_ and back.beta_ == gp.beta_
    np.testing.assert_array_equal(back.theta_, gp.theta_)
    SparseTrajectoryGP.load(SparseTrajectoryGP(theta=np.ones((3, 2))).save(tmp_path / "unfitted.npz"))


def test_load_errors(tmp_path):
    X, Y, h, _ = random_problem(14)
    with pytest.raises(ModelFileError, match="no such file"):
        SparseTrajectoryGP.load(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not an npz")
    with pytest.raises(ModelFileError, match="not a readable"):
        SparseTrajectoryGP.load(tmp_path / "junk.npz")
    exact = TrajectoryGP(**h).fit(X, Y, optimize=False).save(tmp_path / "exact.npz")
    with pytest.raises(ModelFileError, match="expected 'humanpred.sparse_trajectory_gp'"):
        SparseTrajectoryGP.load(exact)
    header, arrays = SparseTrajectoryGP(n_inducing=4, **h).fit(X, Y, optimize=False).state_dict()
    newer = dict(header, format_version=99)
    atomic_savez(tmp_path / "newer.npz", {"header": np.array(json.dumps(newer)), **arrays})
    with pytest.raises(ModelFileError, match="newer"):
        SparseTrajectoryGP.load(tmp_path / "newer.npz")
    del arrays["inducing"]
    atomic_savez(tmp_path / "partial.npz", {"header": np.array(json.dumps(header)), **arrays})
    with pytest.raises(ModelFileError, match="partial.npz.*incomplete"):
        SparseTrajectoryGP.load(tmp_path / "partial.npz")
    arrays["inducing"] = np.full((4, 3, 2), np.nan)
    atomic_savez(tmp_path / "nan.npz", {"header": np.array(json.dumps(header)), **arrays})
    with pytest.raises(ModelFileError, match="NaN"):
        SparseTrajectoryGP.load(tmp_path / "nan.npz")


# ---------------------------------------------------------------- one estimator contract for both GPs
@pytest.mark.parametrize("optimize", [True, False])
def test_both_gps_report_one_fit_info_layout(optimize):
    X, Y, _, _ = random_problem(17, N=40)
    exact = TrajectoryGP(max_iter=3).fit(X, Y, optimize=optimize)
    sparse = SparseTrajectoryGP(n_inducing=10, max_iter=3).fit(X, Y, optimize=optimize)
    assert tuple(exact.fit_info_) == tuple(sparse.fit_info_) == FIT_INFO_KEYS
    assert (exact.fit_info_["objective"], sparse.fit_info_["objective"]) == ("log_marginal_likelihood",
                                                                           "evidence_lower_bound")
    for gp in (exact, sparse):
        info = gp.fit_info_
        assert info["optimized"] is optimize and info["n_train"] == 40 and info["value"] == gp.log_marginal_likelihood()
        assert (info["final_value"] is None) is (not optimize) and info["time_s"] >= info["time_posterior_s"] >= 0
        assert gp.n_features_in_ == 6 and gp.window_shape_ == (3, 2) and gp.n_outputs_ == 2
        assert (gp.alpha1, gp.alpha2, gp.theta, gp.beta) == (None, None, None, None)  # the settings stay as given
        json.dumps(info)


def test_sparse_refit_gives_the_same_model():
    X, Y, _, _ = random_problem(18, N=60)
    gp = SparseTrajectoryGP(n_inducing=8, max_iter=10, optimize_inducing=True).fit(X, Y)
    first, Z, info = gp.log_hyperparameters.copy(), gp.inducing_.copy(), dict(gp.fit_info_)
    gp.fit(X, Y)
    np.testing.assert_array_equal(gp.log_hyperparameters, first)
    np.testing.assert_array_equal(gp.inducing_, Z)
    assert gp.fit_info_["initial_value"] == info["initial_value"] and gp.fit_info_["value"] == info["value"]


@pytest.mark.parametrize("cls", [TrajectoryGP, SparseTrajectoryGP])
def test_a_file_of_another_format_version_must_be_refitted(tmp_path, cls):
    X, Y, h, _ = random_problem(19)
    header, arrays = cls(**h).fit(X, Y, optimize=False).state_dict()
    assert header["format_version"] == cls.FORMAT_VERSION
    atomic_savez(tmp_path / "v1.npz", {"header": np.array(json.dumps(dict(header, format_version=1))), **arrays})
    with pytest.raises(ModelFileError, match="v1.npz.*version 1.*refit"):
        cls.load(tmp_path / "v1.npz")
