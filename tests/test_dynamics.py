import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from fdcheck import assert_jacobian

from humanpred import predictors
from humanpred.data import synthetic_splines
from humanpred.dynamics.base import DifferentiableDynamics, Dynamics
from humanpred.dynamics.encoding import resolve_window_encoding
from humanpred.dynamics.gp import GPDynamics
from humanpred.errors import InputError, ModelFileError, NotFittedError, UnknownNameError


def _smooth_trajs(n=6, length=80, d=3, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, length)[:, None]
    return [np.sin(t * rng.uniform(0.5, 1.5, d) + rng.uniform(0, 6, d)) for _ in range(n)]


def _fixed(rep, T=4, d=3):
    gp = {"alpha1": 1.3, "alpha2": 0.7, "theta": np.full((T, d), 0.2), "beta": 1e3}
    return GPDynamics(history=T, window_encoding=rep, max_windows=60, optimize=False, gp_options=gp)


@pytest.mark.parametrize("rep", ["absolute", "relative"])
def test_window_gradients_match_finite_differences(rep):
    dyn = _fixed(rep).fit(_smooth_trajs())
    w = _smooth_trajs(1, 30, seed=5)[0][10:14] + 0.05
    mean, var, dmean, dvar = dyn.predict_next_with_gradients(w[None])
    m2, v2 = dyn.predict_next(w[None])
    np.testing.assert_allclose(mean, m2, rtol=1e-12)
    np.testing.assert_allclose(var, v2, rtol=1e-10, atol=1e-14)
    assert_jacobian(lambda x: dyn.predict_next(x[None])[0][0], w, dmean[0], rtol=1e-5, atol=1e-8)
    assert_jacobian(lambda x: dyn.predict_next(x[None])[1][0], w, dvar[0], rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize("rep", ["absolute", "relative"])
def test_rollout_is_equation_4(rep):
    dyn = _fixed(rep).fit(_smooth_trajs())
    past = _smooth_trajs(1, 20, seed=9)[0][:4]
    mean, var = dyn.rollout(past, 6)
    assert mean.shape == (6, 3) and var.shape == (6,)
    w = past.copy()
    for k in range(6):  # the window slides over its own predictions
        m, v = dyn.predict_next(w[None])
        np.testing.assert_allclose(mean[k], m[0], rtol=1e-12)
        np.testing.assert_allclose(var[k], v[0], rtol=1e-12)
        w = np.vstack([w[1:], m])
    batch, vb = dyn.rollout_batch(np.stack([past, past + 0.1]), 6)
    np.testing.assert_allclose(batch[0], mean, rtol=1e-12)


def test_relative_is_translation_invariant_and_absolute_is_not():
    trajs = _smooth_trajs()
    past = trajs[0][:4]
    rel = _fixed("relative").fit(trajs)
    a, _ = rel.rollout(past, 5)
    b, _ = rel.rollout(past + 3.0, 5)
    np.testing.assert_allclose(b - 3.0, a, atol=1e-10)
    ab = _fixed("absolute").fit(trajs)
    c, _ = ab.rollout(past, 5)
    d, _ = ab.rollout(past + 3.0, 5)
    assert np.abs(d - 3.0 - c).max() > 1e-3


def test_fit_learns_the_synthetic_data():
    trajs = synthetic_splines(30, seed=1)
    dyn = GPDynamics(history=10, max_windows=200, seed=0).fit(trajs[:25])
    assert dyn.gp_.fit_info_["final_value"] > dyn.gp_.fit_info_["initial_value"]
    test = synthetic_splines(5, seed=2)
    errs_gp, errs_vel = [], []
    for t in test:
        for s in range(0, 400, 37):
            past, fut = t[s : s + 10], t[s + 10 : s + 40]
            errs_gp.append(np.abs(dyn.rollout(past, 30)[0] - fut).mean())
            vel = past[-1] + np.arange(1, 31)[:, None] * (past[-1] - past[-2])
            errs_vel.append(np.abs(vel - fut).mean())
    assert np.mean(errs_gp) < 0.5 * np.mean(errs_vel)


def test_sample_is_seeded_and_spreads_with_the_variance():
    dyn = _fixed("relative").fit(_smooth_trajs())
    past = _smooth_trajs(1, 20, seed=9)[0][:4]
    s1 = dyn.sample(past, 8, n=50, seed=3)
    assert s1.shape == (50, 8, 3)
    np.testing.assert_array_equal(s1, dyn.sample(past, 8, n=50, seed=3))
    spread = s1.std(axis=0).mean(axis=1)
    assert spread[-1] > spread[0] > 0  # uncertainty accumulates along the rollout


def test_save_load_round_trip(tmp_path):
    dyn = GPDynamics(history=4, max_windows=80, gp_options={"max_iter": 20}).fit(_smooth_trajs())
    path = dyn.save(tmp_path / "m.npz", extra={"fps": 120.0})
    back = GPDynamics.load(path)
    past = _smooth_trajs(1, 20, seed=9)[0][:4]
    np.testing.assert_array_equal(back.rollout(past, 7)[0], dyn.rollout(past, 7)[0])
    assert back.extra_["fps"] == 120.0 and back.get_config() == dyn.get_config()
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(ModelFileError):
        GPDynamics.load(tmp_path / "bad.npz")


def test_bad_input():
    dyn = _fixed("relative")
    with pytest.raises(NotFittedError):
        dyn.rollout(np.zeros((4, 3)), 3)
    dyn.fit(_smooth_trajs())
    with pytest.raises(InputError):
        dyn.rollout(np.zeros((4, 2)), 3)
    with pytest.raises(InputError):
        dyn.rollout(np.zeros((2, 3)), 3)
    with pytest.raises(InputError):
        dyn.rollout(np.full((4, 3), np.nan), 3)
    with pytest.raises(InputError):
        dyn.rollout(np.zeros((4, 3)), 0)
    with pytest.raises(InputError):
        GPDynamics(history=4).fit([np.zeros((3, 2))])


def test_relative_last_step_weight_is_not_blown_up():
    """The last row of a relative window is always 0: its Theta must not start at 1/0 (the upper bound)."""
    dyn = GPDynamics(history=4, max_windows=60, gp_options={"max_iter": 5}).fit(_smooth_trajs())
    theta = dyn.gp_.theta_
    assert np.all(theta[-1] < 1e3 * np.median(theta[:-1]))


# ---------------------------------------------------------------- the Dynamics protocols, the file format
# a GPDynamics file of format version 1 (no prior mean, no calibration)
FIXTURE = Path(__file__).parent / "data" / "gp_dynamics_v1_pre_rename.npz"


def test_gp_dynamics_implements_the_protocols_before_and_after_fit():
    dyn = GPDynamics(history=4)
    assert isinstance(dyn, Dynamics) and isinstance(dyn, DifferentiableDynamics)
    assert dyn.dim_ is None and not dyn.is_fitted and dyn.extra_ == {}
    assert isinstance(_fixed("relative").fit(_smooth_trajs()), DifferentiableDynamics)


def test_every_protocol_member_is_a_documented_member_of_gp_dynamics():
    import inspect

    for proto in (Dynamics, DifferentiableDynamics):
        for name in (n for n in vars(proto) if not n.startswith("_")):
            member = getattr(proto, name)
            if callable(member) or isinstance(member, property):
                assert member.__doc__, f"{proto.__name__}.{name} has no docstring"
                own = getattr(GPDynamics, name)
                assert callable(own) or isinstance(own, property)
                if callable(member):  # the protocol's parameters, in order, are the model's first ones
                    want = list(inspect.signature(member).parameters)
                    assert list(inspect.signature(own).parameters)[: len(want)] == want, name
    assert {"predict_next_vjp", "predict_next_mean_jacobian", "variance_curvature", "goal_informed",
            "in_scale_", "extra_"} <= set(DifferentiableDynamics.__annotations__) | set(vars(DifferentiableDynamics))


def test_model_files_of_older_format_versions_are_refused(tmp_path):
    with pytest.raises(ModelFileError, match="format version 1; .*reads version 5 only: refit the model"):
        GPDynamics.load(FIXTURE)
    dyn = _fixed("relative").fit(_smooth_trajs())
    with np.load(dyn.save(tmp_path / "new.npz"), allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(str(arrays["header"][()]))
    assert header["config"]["window_encoding"] == "relative" and "representation" not in header["config"]
    for old in (2, 3, 4):
        old_header = np.array(json.dumps(dict(header, format_version=old)))
        np.savez(tmp_path / f"v{old}.npz", **dict(arrays, header=old_header))
        with pytest.raises(ModelFileError, match=f"v{old}.npz: a GPDynamics file of format version {old}; .*refit"):
            GPDynamics.load(tmp_path / f"v{old}.npz")


def test_the_old_keywords_are_gone():
    with pytest.raises(TypeError):
        GPDynamics(history=4, representation="relative")
    assert not hasattr(GPDynamics(history=4), "representation")
    with pytest.raises(InputError, match="gp_representation"):
        predictors.get("gp_multistep", representation="wrist", gp_representation="absolute")


def test_the_auto_rule_lives_in_one_place():
    assert resolve_window_encoding("auto", "state") == "absolute"
    assert resolve_window_encoding("auto", "wrist") == "relative"
    assert resolve_window_encoding("absolute", "wrist") == "absolute"
    with pytest.raises(UnknownNameError, match="absolute, relative"):
        resolve_window_encoding("delta", "wrist")
    assert predictors.get("gp_multistep", representation="arm").dynamics.window_encoding == "relative"
    assert predictors.get("gp_multistep", representation="state").dynamics.window_encoding == "absolute"


def test_mean_only_rollout_and_batched_variance_match_the_step_loop():
    dyn = _fixed("absolute").fit(_smooth_trajs())
    pasts = np.stack([_smooth_trajs(1, 20, seed=s)[0][:4] for s in (1, 2, 3)])
    mean, var = dyn.rollout_batch(pasts, 6)
    m2, v2 = dyn.rollout_batch(pasts, 6, return_var=False)
    assert v2 is None
    np.testing.assert_array_equal(m2, mean)
    w = pasts.copy()
    for k in range(6):
        m, v = dyn.predict_next(w)
        np.testing.assert_allclose(var[:, k], v, rtol=1e-9, atol=1e-15)
        w = np.concatenate([w[:, 1:], m[:, None]], axis=1)


# ---------------------------------------------------------------- prior means
def _prior(rep, mean, T=4):
    gp = {"alpha1": 0.8, "alpha2": 0.7, "theta": np.full((T, 3), 0.2), "beta": 1e3}
    return GPDynamics(history=T, window_encoding=rep, mean=mean, max_windows=60, optimize=False, gp_options=gp)


@pytest.mark.parametrize("rep", ["absolute", "relative"])
@pytest.mark.parametrize("mean", ["constant_velocity", "linear"])
def test_prior_mean_gradients_match_finite_differences(rep, mean):
    dyn = _prior(rep, mean).fit(_smooth_trajs())
    w = _smooth_trajs(1, 30, seed=5)[0][10:14] + 0.05
    m, v, dmean, dvar = dyn.predict_next_with_gradients(w[None])
    np.testing.assert_allclose(m, dyn.predict_next(w[None])[0], rtol=1e-12)
    assert_jacobian(lambda x: dyn.predict_next(x[None])[0][0], w, dmean[0], rtol=1e-5, atol=1e-8)
    assert_jacobian(lambda x: dyn.predict_next(x[None])[1][0], w, dvar[0], rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize("rep", ["absolute", "relative"])
def test_far_from_the_data_the_prediction_is_the_prior_not_the_average_motion(rep):
    trajs = _smooth_trajs()
    far = np.cumsum(np.full((4, 3), 0.9), axis=0) + 40.0  # fast and far: no training window is near
    cv = _prior(rep, "constant_velocity").fit(trajs)
    np.testing.assert_allclose(cv.predict_next(far[None])[0][0], 2 * far[-1] - far[-2], atol=1e-9)
    assert cv.predict_next(far[None])[1][0] == pytest.approx(0.8, rel=1e-9)  # the prior variance a1
    assert np.allclose(cv.out_mean_, 0.0)  # scaled, not centred
    zero = _prior(rep, "zero").fit(trajs)  # the paper's GP reverts to the mean training output instead
    expect = zero.out_mean_ + (far[-1] if rep == "relative" else 0.0)
    np.testing.assert_allclose(zero.predict_next(far[None])[0][0], expect, atol=1e-9)


def test_linear_prior_recovers_a_linear_system_and_its_loo_choice():
    rng = np.random.default_rng(0)
    B = np.array([[0.8, 0.1], [0.0, 0.7]])  # s_{t+1} = s_t + B (s_t - s_{t-1}): translation invariant
    A1, A2 = np.eye(2) + B, -B
    trajs = []
    for _ in range(5):
        x = [rng.normal(size=2), rng.normal(size=2)]
        for _ in range(200):
            x.append(A1 @ x[-1] + A2 @ x[-2] + 0.01 * rng.normal(size=2))
        trajs.append(np.array(x))
    dyn = GPDynamics(history=3, mean="linear", max_windows=50, optimize=False).fit(trajs)
    A = dyn.prior_.A  # (d, T, d), T = 3: the oldest state gets ~0 weight
    np.testing.assert_allclose(A.sum(axis=1), np.broadcast_to(np.eye(2), (2, 2)), atol=1e-12)  # invariance
    np.testing.assert_allclose(A[:, -2, :], A2, atol=0.1)
    np.testing.assert_allclose(A[:, 0, :], 0.0, atol=0.05)
    np.testing.assert_allclose(A[:, -1, :], A1, atol=0.1)
    W = np.stack([trajs[0][i:i + 3] for i in range(150)])  # one-step error at the noise level (0.01)
    err = dyn.prior_(W) - (W[:, -1] @ A1.T + W[:, -2] @ A2.T)
    assert np.sqrt(np.mean(err**2)) < 0.005
    assert dyn.prior_.info["n_windows"] == 5 * 199  # all windows, not max_windows
    # the closed-form LOO error equals refitting without each point
    from humanpred.dynamics.means import ridge_loo

    F, Y = rng.normal(size=(25, 3)), rng.normal(size=(25, 2))
    _, info = ridge_loo(F, Y, np.array([0.3]))
    fs = np.sqrt(np.mean(F**2, axis=0))  # the scaling from all points, as ridge_loo does
    Z = F / fs
    lam = 0.3 * np.mean(np.linalg.svd(Z, compute_uv=False) ** 2)
    errs = []
    for i in range(25):
        keep = np.arange(25) != i
        W = np.linalg.solve(Z[keep].T @ Z[keep] + lam * np.eye(3), Z[keep].T @ Y[keep])
        errs.append(np.mean((Y[i] - Z[i] @ W) ** 2))
    assert info["loo_mse"] == pytest.approx(np.mean(errs), rel=1e-10)


def test_prior_mean_save_load_round_trip_and_bad_names(tmp_path):
    dyn = GPDynamics(history=4, mean="linear", window_encoding="relative", max_windows=60,
                     gp_options={"max_iter": 5}).fit(_smooth_trajs())
    back = GPDynamics.load(dyn.save(tmp_path / "m.npz"))
    past = _smooth_trajs(1, 20, seed=9)[0][:4]
    np.testing.assert_array_equal(back.rollout(past, 5)[0], dyn.rollout(past, 5)[0])
    assert back.mean == "linear" and back.prior_.name == "linear"
    assert dyn.gp_.alpha1_ <= 10.0 * (1 + 1e-9)  # the capped amplitude (ALPHA1_MAX)
    with pytest.raises(UnknownNameError, match="constant_velocity"):
        GPDynamics(mean="ridge")
    with pytest.raises(UnknownNameError, match="exact, sparse"):
        GPDynamics(gp="inducing")


def test_sampled_rollouts_with_noise_spread_wider():
    dyn = _prior("relative", "constant_velocity").fit(_smooth_trajs())
    past = _smooth_trajs(1, 20, seed=9)[0][:4]
    latent = dyn.sample(past, 5, n=200, seed=1).std(axis=0)
    noisy = dyn.sample(past, 5, n=200, seed=1, noise=True).std(axis=0)
    assert np.all(noisy[0] > latent[0])


def test_sparse_gp_option():
    pytest.importorskip("humanpred.gp.sparse", reason="the sparse GP is written on another branch")
    dyn = GPDynamics(history=4, gp="sparse", n_inducing=20, mean="constant_velocity", optimize=False)
    dyn.fit(_smooth_trajs())
    assert type(dyn.gp_).__name__ == "SparseTrajectoryGP"
    past = _smooth_trajs(1, 20, seed=9)[0][:4]
    mean, var = dyn.rollout(past, 5)
    assert mean.shape == (5, 3) and var.shape == (5,) and np.all(np.isfinite(mean))
    w = past + 0.01
    _, _, dmean, _ = dyn.predict_next_with_gradients(w[None])
    assert_jacobian(lambda x: dyn.predict_next(x[None])[0][0], w, dmean[0], rtol=1e-5, atol=1e-8)


def test_the_prior_mean_auto_rule():
    from humanpred.dynamics.means import resolve_prior_mean

    assert resolve_prior_mean("auto", "state", 10) == "zero"  # the paper's 1-D data: the paper's GP
    assert resolve_prior_mean("auto", "wrist", 10) == "linear"
    assert resolve_prior_mean("auto", "arm", 2) == "zero"  # the linear prior needs history >= 3
    assert resolve_prior_mean("auto", "joint_angles", 10) == "zero"  # not benchmarked; stiff trajopt
    assert resolve_prior_mean("constant_velocity", "wrist", 10) == "constant_velocity"
    with pytest.raises(UnknownNameError):
        resolve_prior_mean("ridge", "wrist", 10)
    assert predictors.get("gp_multistep", representation="wrist").dynamics.mean == "linear"
    assert predictors.get("gp_multistep", representation="state").dynamics.mean == "zero"
    with pytest.raises(InputError, match="history >= 3"):
        GPDynamics(history=2, mean="linear").fit(_smooth_trajs())


# ---------------------------------------------------------------- the mean's VJP (eq. 5's gradient)
#: both GPs, both window encodings, both priors (the small GPs of :func:`_small_gp`)
_EVERY_SMALL_GP = pytest.mark.parametrize("gp,rep,mean", list(itertools.product(
    ["exact", "sparse"], ["absolute", "relative"], ["zero", "linear"])))


def _small_gp(gp: str, rep: str, mean: str) -> tuple[GPDynamics, np.ndarray]:
    """A GPDynamics with fixed hyperparameters (T = 4, d = 3) and 3 test windows (3, 4, 3)."""
    T = 4
    opts = {"alpha1": 0.8, "alpha2": 0.7, "theta": np.full((T, 3), 0.2), "beta": 1e3}
    extra = {"n_inducing": 25} if gp == "sparse" else {}
    dyn = GPDynamics(history=T, window_encoding=rep, mean=mean, gp=gp, max_windows=60, optimize=False,
                     gp_options=opts, **extra).fit(_smooth_trajs())
    return dyn, np.stack([_smooth_trajs(1, 30, seed=s)[0][10:14] + 0.05 for s in (5, 6, 7)])


@_EVERY_SMALL_GP
def test_vjp_is_the_jacobian_contracted_with_a_prediction_dependent_cotangent(gp, rep, mean):
    dyn, W = _small_gp(gp, rep, mean)
    m, v, dmean, dvar = dyn.predict_next_with_gradients(W)
    gp_part = dmean - (dyn.prior_.gradient(3) if dyn.prior_ is not None else 0.0)
    assert np.abs(gp_part).max() > 1e-5  # the GP's own gradient is exercised (small beside a linear prior)
    target = np.array([0.3, -0.2, 0.5])
    seen = {}

    def cotangent(mean_, var_):  # eq. (5)'s kind: a residual of the prediction, weighted by its variance
        seen["mean"], seen["var"] = mean_, var_
        return (mean_ - target) * (1.0 + var_[:, None])

    m2, v2, g, dv2 = dyn.predict_next_vjp(W, cotangent)
    np.testing.assert_allclose(seen["mean"], m, rtol=1e-12)
    np.testing.assert_allclose(seen["var"], v, rtol=1e-12)
    np.testing.assert_allclose(m2, m, rtol=1e-12)
    np.testing.assert_allclose(v2, v, rtol=1e-12)
    np.testing.assert_allclose(dv2, dvar, rtol=1e-12, atol=1e-15)
    rho = (m - target) * (1.0 + v[:, None])
    np.testing.assert_allclose(g, np.einsum("bi,biuj->buj", rho, dmean), rtol=1e-10, atol=1e-12)


@_EVERY_SMALL_GP
def test_mean_alone_is_predict_nexts_mean(gp, rep, mean):
    dyn, W = _small_gp(gp, rep, mean)
    m, _ = dyn.predict_next(W)
    assert np.abs(m - W[:, -1]).max() > 1e-6  # a prediction, not the last state
    np.testing.assert_allclose(dyn.predict_next_mean(W), m, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(dyn.predict_next_mean(W[0]), m[:1], rtol=1e-13, atol=1e-15)  # one (T, d) window


@_EVERY_SMALL_GP
def test_mean_jacobian_alone_matches_the_full_gradients(gp, rep, mean):
    dyn, W = _small_gp(gp, rep, mean)
    m, _, dmean, _ = dyn.predict_next_with_gradients(W)
    m64, d64 = dyn.predict_next_mean_jacobian(W, np.float64)
    np.testing.assert_allclose(m64, m, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(d64, dmean, rtol=1e-9, atol=1e-12)
    m32, d32 = dyn.predict_next_mean_jacobian(W, np.float32)  # float32's product: within its precision of the GP's part
    np.testing.assert_allclose(m32, m, rtol=1e-10, atol=1e-13)
    gp_part = np.abs(dmean - (dyn.prior_.gradient(3) if dyn.prior_ is not None else 0.0)).max()
    assert np.abs(d32 - dmean).max() <= 1e-5 * gp_part
