import numpy as np
import pytest

from humanpred import predictors
from humanpred.data import synthetic_splines
from humanpred.errors import InputError, NotFittedError, UnknownNameError
from humanpred.trajopt import SQP


def test_registry_lists_the_methods():
    for name in ("zero_vel", "vel_pred", "lin_pred", "gp_multistep", "ja_multistep", "lstm"):
        assert name in predictors.available()
    with pytest.raises(UnknownNameError, match="valid names: .*gp_multistep"):
        predictors.get("gp_multistpe")


def test_analytic_baselines():
    past = np.array([[0.0, 1.0], [0.1, 1.0], [0.3, 0.9]])
    zv = predictors.get("zero_vel", history=2).fit([np.zeros((5, 2))]).predict(past, 3)
    np.testing.assert_array_equal(zv, np.repeat(past[-1:], 3, axis=0))
    vp = predictors.get("vel_pred", history=2).predict(past, 3)
    np.testing.assert_allclose(vp, [[0.5, 0.8], [0.7, 0.7], [0.9, 0.6]])
    lp = predictors.get("lin_pred", history=2).predict(past, 4, goal=np.array([1.1, 0.5]))
    np.testing.assert_allclose(lp[-1], [1.1, 0.5])
    np.testing.assert_allclose(np.diff(lp, axis=0), np.full((3, 2), [0.2, -0.1]))


def test_lin_pred_on_arm_moves_only_the_wrist():
    past = np.tile(np.arange(9.0), (3, 1))
    goal = np.array([10.0, 11.0, 12.0])
    out = predictors.get("lin_pred", representation="arm", history=2).predict(past, 5, goal)
    np.testing.assert_allclose(out[-1, 6:], goal)
    np.testing.assert_array_equal(out[:, :6], np.repeat(past[-1:, :6], 5, axis=0))
    with pytest.raises(InputError, match="needs 3"):
        predictors.get("lin_pred", representation="arm", history=2).predict(past, 5, np.ones(9))


def test_goal_is_required_and_checked():
    p = predictors.get("lin_pred", history=2)
    with pytest.raises(InputError, match="needs a goal"):
        p.predict(np.zeros((3, 1)), 4)
    with pytest.raises(InputError, match="NaN"):
        p.predict(np.zeros((3, 1)), 4, goal=np.array([np.nan]))


def test_gp_multistep_fit_predict_and_batch():
    trajs = synthetic_splines(12, seed=0)
    gp = predictors.get("gp_multistep", history=10, max_windows=150)
    with pytest.raises(NotFittedError):
        gp.predict(trajs[0][:10], 5)
    gp.fit(trajs)
    one = gp.predict(trajs[0][:10], 5)
    batch = gp.predict_batch(np.stack([trajs[0][:10], trajs[1][:10]]), 5)
    assert one.shape == (5, 1) and batch.shape == (2, 5, 1)
    # the batch goes through BLAS in another order; the near-noise-free GP (large alpha1 / beta) amplifies
    # the last-bit differences of the kernel to ~1e-6, while a wrong window would differ by > 1e-2
    np.testing.assert_allclose(batch[0], one, rtol=1e-5)
    with pytest.raises(InputError, match="expected"):
        gp.predict(np.zeros((10, 2)), 5)
    with pytest.raises(InputError):
        predictors.get("ja_multistep", representation="wrist")


def test_lin_pred_in_joint_angles_follows_the_straight_wrist_line():
    from humanpred.representation import default_model

    model = default_model()
    q0 = model.neutral()
    past = np.repeat(q0[None], 10, axis=0)
    start = model.frame_position("wrist", q0)
    for goal in (start + [0.35, 0.05, 0.45],  # within the arm's reach
                 start + [1.2, 0.2, 0.6]):  # only reachable with trunk and pelvis (a step forward)
        out = predictors.get("lin_pred", representation="joint_angles").predict(past, 12, goal)
        wrist = model.frame_positions(out, ("wrist",))[:, 0]
        line = start + (np.arange(1, 13) / 12)[:, None] * (goal - start)
        np.testing.assert_allclose(wrist, line, atol=1e-5)
        lengths = [model.joint_index(n) for n in ("upper_arm_length_r", "forearm_length_r")]
        np.testing.assert_array_equal(out[:, lengths], np.repeat(past[-1:, lengths], 12, axis=0))  # lengths fixed


def test_get_checks_options_against_the_class_and_what_it_forwards_to():
    with pytest.raises(InputError, match=r"'vel_pred' takes no option 'max_windows'; valid options: history, "
                                         r"representation$"):
        predictors.get("vel_pred", max_windows=10)
    # gp_trajopt: its own options, gp_multistep's, and GPDynamics' (its **options reach GPDynamics)
    valid = predictors.get_class("gp_trajopt").option_names()
    assert {"gamma", "obstacles", "solver", "window_encoding", "max_windows", "normalize", "gp_options"} <= valid
    with pytest.raises(InputError, match="takes no option 'gama'.*gamma") as err:
        predictors.get("gp_trajopt", gama=1.0)
    assert "max_windows" in str(err.value) and "normalize" in str(err.value)
    assert predictors.get("gp_trajopt", normalize=False).dynamics.normalize is False  # a forwarded option works
    assert "hidden_size" in predictors.get_class("lstm").option_names()  # LSTMDynamics' options
    with pytest.raises(InputError, match="no option 'hidden'.*hidden_size"):
        predictors.get("lstm", hidden=3)
    assert predictors.get_class("ja_multistep").option_names() >= {"max_windows", "seed", "history"}


def test_behaviour_is_told_by_class_attributes():
    table = {name: (c.uses_goal, c.needs_fit, c.uses_gp, c.solves_per_window)
             for name in predictors.available() for c in [predictors.get_class(name)]}
    assert table["zero_vel"] == table["vel_pred"] == (False, False, False, False)
    assert table["lin_pred"] == (True, False, False, False)
    assert table["gp_multistep"] == table["ja_multistep"] == (False, True, True, False)
    assert table["gp_trajopt"] == table["ja_trajopt"] == (True, True, True, True)
    assert table["lstm"] == (False, True, False, False)


def test_predict_result_gives_states_variance_and_timings():
    trajs = synthetic_splines(12, seed=0)
    gp = predictors.get("gp_multistep", history=10, max_windows=120).fit(trajs)
    res = gp.predict_result(trajs[0][:10], 6)
    mean, var = gp.dynamics.rollout(trajs[0][:10], 6)
    np.testing.assert_array_equal(res.states, mean)
    np.testing.assert_array_equal(res.variance, var)
    np.testing.assert_array_equal(gp.predict(trajs[0][:10], 6), res.states)
    assert res.solver is None and res.timings["predict_s"] > 0 and res.variance.shape == (6,)
    base = predictors.get("vel_pred", history=2).predict_result(np.array([[0.0], [1.0]]), 2)
    np.testing.assert_array_equal(base.states, [[2.0], [3.0]])
    assert base.variance is None and base.solver is None


def test_trajopt_refuses_a_dynamics_without_derivatives():
    class NextStateOnly:  # a Dynamics without derivatives, as the LSTM
        history, dim_, is_fitted = 4, 3, True

        def predict_next(self, windows):
            return windows[:, -1], None

    p = predictors.from_dynamics("gp_trajopt", NextStateOnly(), representation="wrist")
    with pytest.raises(InputError, match="needs a DifferentiableDynamics.*lacks.*predict_next_with_gradients"):
        p.predict(np.zeros((4, 3)), 5, np.zeros(3))


def test_trajopt_predict_result_holds_the_solver_result():
    trajs = synthetic_splines(10, seed=1)
    opt = predictors.get("gp_trajopt", history=10, max_windows=60, solver=SQP(max_iter=20)).fit(trajs)
    goal = trajs[0][24]
    res = opt.predict_result(trajs[0][:10], 15, goal)
    np.testing.assert_array_equal(res.states, res.solver.states)
    assert res.solver.success and abs(res.states[-1, 0] - goal[0]) < 1e-5
    assert res.timings["solve_s"] == res.solver.time_s and res.timings["predict_s"] >= res.timings["solve_s"]
