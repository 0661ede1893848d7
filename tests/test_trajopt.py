import numpy as np
import pytest
from fdcheck import assert_jacobian

from humanpred import predictors
from humanpred.data.synthetic.reaches import synthetic_reaches
from humanpred.dynamics.gp import GPDynamics
from humanpred.errors import InputError, NotFittedError
from humanpred.representation import default_model, goal_of
from humanpred.trajopt import (
    SQP,
    GPMean,
    GPVariance,
    Jerk,
    SphereObstacles,
    TrajOptProblem,
    WristGoal,
    blend_to_goal,
    frame_coords,
    solve,
    state_goal,
)
from humanpred.trajopt.slsqp import SLSQPEvaluator


def _smooth(n=6, length=80, d=3, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, length)[:, None]
    return [np.sin(t * rng.uniform(0.5, 1.5, d) + rng.uniform(0, 6, d)) for _ in range(n)]


def _dyn(rep, trajs, T=4):
    d = trajs[0].shape[1]
    gp = {"alpha1": 1.3, "alpha2": 0.7, "theta": np.full((T, d), 1.0 / (T * d)), "beta": 1e3}
    return GPDynamics(history=T, window_encoding=rep, max_windows=60, optimize=False, gp_options=gp).fit(trajs)


@pytest.fixture(scope="module")
def reaches():
    return synthetic_reaches(6, seed=0, representation="joint_angles")


@pytest.fixture(scope="module", params=["absolute", "relative"])
def ja_dyn(request, reaches):
    return _dyn(request.param, reaches.trajectories[:5])


def test_the_gp_mean_and_variance_are_cost_terms_of_the_problem():
    dyn = _dyn("relative", _smooth())
    past = _smooth(1, 30, seed=5)[0][:6]
    pb = TrajOptProblem(dyn, past, 7, gamma=0.7, regularization=0.0)
    X = pb.initial_states() + 0.02 * np.random.default_rng(1).normal(size=(7, 3))
    S = np.vstack([pb.window, X])
    mean, variance = pb.dynamics_terms
    assert isinstance(mean, GPMean) and isinstance(variance, GPVariance) and variance.gamma == 0.7
    (vm, gm), (vv, gv) = (t.value_and_grad(S, pb.T, pb.scale) for t in pb.dynamics_terms)
    assert pb.cost_terms(X) == pytest.approx({"mean": vm, "variance": vv})
    np.testing.assert_allclose((gm + gv)[pb.T :], pb.cost_and_grad(X)[1], rtol=1e-12, atol=1e-14)
    assert_jacobian(lambda s: np.array(variance.value_and_grad(s, pb.T, pb.scale)[0]), S, gv, rtol=1e-5, atol=1e-7)
    blocks = pb.gauss_newton(X)[2]
    J = blocks[0].jacobian  # float64; the term's own curvature takes the mean Jacobian in float32 where it may
    np.testing.assert_allclose(mean.curvature(S, pb.T, pb.scale).jacobian, J, rtol=0, atol=1e-4 * np.abs(J).max())
    assert variance.curvature(S, pb.T, pb.scale).blocks.shape == (7, 3, pb.T, pb.T)


@pytest.mark.parametrize("rep", ["absolute", "relative"])
def test_state_space_gradients_match_finite_differences(rep):
    dyn = _dyn(rep, _smooth())
    past = _smooth(1, 30, seed=5)[0][:6]
    obst = SphereObstacles([[0.2, 0.1, 0.0]], [0.3], frames=("wrist",), coords=frame_coords("wrist"))
    pb = TrajOptProblem(dyn, past, 7, gamma=0.7, goal=state_goal("wrist", 3, [0.1, 0.2, 0.3]),
                        terms=(Jerk(0.3), obst))
    X = pb.initial_states() + 0.02 * np.random.default_rng(1).normal(size=(7, 3))
    _, g = pb.cost_and_grad(X)
    assert_jacobian(lambda x: np.array(pb.cost(x)), X, g, rtol=1e-5, atol=1e-7)
    ev = SLSQPEvaluator(pb)
    z = ev.variables(X)
    np.testing.assert_allclose(ev.states(z), X, atol=1e-12)
    assert_jacobian(lambda x: np.array(ev.fun(x)), z, ev.grad(z), rtol=1e-5, atol=1e-7, eps=1e-4)
    assert_jacobian(lambda x: pb.goal.residual(x), X, pb.goal.jacobian(X), rtol=1e-5, atol=1e-8)
    assert_jacobian(obst.residual, X, obst.jacobian(X), rtol=1e-5, atol=1e-8)
    eq = pb.equalities()
    assert_jacobian(lambda x: ev.constraint(eq, x, False), z, ev.constraint(eq, z, True), rtol=1e-5, atol=1e-8)


def test_joint_angle_gradients_match_finite_differences(ja_dyn, reaches):
    model = default_model()
    past = reaches.trajectories[5][30:34]
    goal = WristGoal(model.frame_position("wrist", past[-1]) + [0.05, 0.0, 0.05], model)
    obst = SphereObstacles([[0.3, -0.2, 0.2]], [0.1], model=model)
    pb = TrajOptProblem(ja_dyn, past, 5, gamma=0.5, goal=goal, terms=(Jerk(0.1), obst))
    assert not pb.free[model.length_indices].any()
    X = pb.initial_states() + 0.01 * np.random.default_rng(2).normal(size=(5, 17)) * pb.free
    _, g = pb.cost_and_grad(X)
    f = pb.free  # the fixed coordinates (segment lengths, the constant pelvis) are not variables

    def on_free(fun):
        def wrapped(xf):
            Y = X.copy()
            Y[:, f] = xf
            return fun(Y)
        return wrapped

    assert_jacobian(on_free(lambda x: np.array(pb.cost(x))), X[:, f], g[:, f], rtol=1e-5, atol=1e-7)
    assert_jacobian(goal.residual, X, goal.jacobian(X), rtol=1e-5, atol=1e-8)
    assert_jacobian(obst.residual, X, obst.jacobian(X), rtol=1e-5, atol=1e-8)
    ev = SLSQPEvaluator(pb)
    z = ev.variables(X)
    assert_jacobian(lambda x: np.array(ev.fun(x)), z, ev.grad(z), rtol=1e-5, atol=1e-7, eps=1e-4)
    lim = ev.scipy_constraints(True, limit_joints=[13])[-1]
    assert_jacobian(lim["fun"], z, lim["jac"](z), rtol=1e-5, atol=1e-8)


def test_reach_meets_goal_and_beats_a_feasible_initialisation(reaches):
    dyn = _dyn("relative", reaches.trajectories[:5], T=6)
    traj = reaches.trajectories[5]
    past, future = traj[30:36], traj[36:48]
    target = goal_of("joint_angles", future[-1])
    pb = TrajOptProblem(dyn, past, 12, gamma=0.1, goal=WristGoal(target))
    res = solve(pb, SQP(max_iter=300))
    assert res.success, res.message
    assert np.linalg.norm(default_model().frame_position("wrist", res.states[-1]) - target) < 1e-6
    assert res.constraint_violation["equality"] < 1e-6
    # the rollout misses the goal; compare with the rollout bent onto the goal (feasible)
    baseline = blend_to_goal(pb, pb.initial_states())
    assert pb.violation(baseline)[0] < 1e-9
    assert res.cost < pb.cost(baseline)
    lengths = default_model().length_indices
    np.testing.assert_array_equal(res.states[:, lengths], np.repeat(past[-1:, lengths], 12, axis=0))
    assert np.all(res.states >= default_model().lower - 1e-9) and np.all(res.states <= default_model().upper + 1e-9)
    assert set(res.cost_terms) == {"mean", "variance", "regularization"}
    assert res.gp_time_s <= res.time_s and res.n_iter > 0


@pytest.mark.parametrize("rep", ["absolute", "relative"])
def test_unconstrained_gamma_zero_gives_the_mean_rollout(rep):
    dyn = _dyn(rep, _smooth())
    past = _smooth(1, 30, seed=5)[0][:6]
    pb = TrajOptProblem(dyn, past, 6, gamma=0.0)
    rollout = dyn.rollout(past, 6)[0]
    x0 = rollout + 0.05 * np.random.default_rng(3).normal(size=rollout.shape)
    res = solve(pb, SQP(max_iter=500), x0=x0)
    assert res.initial_cost > 1e-3
    np.testing.assert_allclose(res.states, rollout, atol=1e-5)
    assert res.cost < 1e-9


def test_bad_input_and_unreachable_goal(reaches):
    dyn = _dyn("relative", reaches.trajectories[:5])
    past = reaches.trajectories[5][:4]
    model = default_model()
    # pelvis and trunk held: the arm alone cannot reach 1.5 m past the shoulder
    trunk = [model.joint_index(n) for n in model.joint_names if n.startswith(("pelvis", "torso"))]
    far = model.frame_position("shoulder", past[-1]) + [1.5, 0.0, 0.0]
    res = solve(TrajOptProblem(dyn, past, 5, goal=WristGoal(far, model), fixed=trunk))
    assert not res.success and "unreachable" in res.message and "shoulder" in res.message
    # the pelvis is constant in these training reaches, so it is held and the shoulder test applies ...
    assert "shoulder" in TrajOptProblem(dyn, past, 5, goal=WristGoal(far, model)).unreachable()
    # ... with a pelvis that moves in the data (the person steps) only a goal beyond its limits is unreachable
    stepping = [t.copy() for t in reaches.trajectories[:5]]
    for t in stepping:
        t[:, model.joint_index("pelvis_tx")] += np.linspace(0.0, 0.3, len(t))
    sdyn = _dyn("relative", stepping)
    assert TrajOptProblem(sdyn, past, 5, goal=WristGoal(far, model)).unreachable() is None
    beyond = model.frame_position("pelvis", past[-1]) + [10.0, 0.0, 0.0]
    res = solve(TrajOptProblem(sdyn, past, 5, goal=WristGoal(beyond, model)))
    assert not res.success and "beyond where the pelvis may go" in res.message
    with pytest.raises(InputError, match="NaN"):
        WristGoal([np.nan, 0, 0], model)
    with pytest.raises(InputError, match="horizon"):
        TrajOptProblem(dyn, past, 0)
    with pytest.raises(InputError, match="past has shape"):
        TrajOptProblem(dyn, past[:, :5], 5)
    with pytest.raises(NotFittedError):
        TrajOptProblem(GPDynamics(history=4), past, 5)

    class NextStateOnly:  # a Dynamics without derivatives, as the LSTM
        history, dim_, is_fitted = 4, past.shape[1], True

        def predict_next(self, windows):
            return windows[:, -1], None

    with pytest.raises(InputError, match="needs a DifferentiableDynamics.*NextStateOnly lacks.*out_scale_"):
        TrajOptProblem(NextStateOnly(), past, 5)
    # arm representation: the goal is checked against the last state's segment lengths
    arm = np.tile(np.r_[0, 0, 0, 0, 0, -0.3, 0, 0, -0.55], (4, 1)).astype(float)
    adyn = _dyn("relative", [a + 0.01 * t for t in _smooth(4, 40, 9) for a in [arm[:1]]])
    bad = solve(TrajOptProblem(adyn, arm, 5, goal=state_goal("arm", 9, [2.0, 0, 0])))
    assert not bad.success and "unreachable" in bad.message
    # ... from where the rollout carries the shoulder too: a goal just beyond the reach of the last observed
    # shoulder, towards which the body moves, is not refused
    past = arm + 0.01 * np.arange(4)[:, None]
    pb = TrajOptProblem(adyn, past, 5, goal=state_goal("arm", 9, [0.0, 0.0, 0.0]))
    sh0, sh_end = past[-1, :3], pb.rollout[-1, :3]
    ahead = (sh_end - sh0) / np.linalg.norm(sh_end - sh0)
    reach = 0.3 + 0.25 + pb.reach_margin
    target = sh0 + (reach + 0.5 * np.linalg.norm(sh_end - sh0)) * ahead
    pb = TrajOptProblem(adyn, past, 5, goal=state_goal("arm", 9, target))
    assert pb.goal.unreachable(pb.ref, pb.reach_margin, pb.free) is not None  # from the last observed state
    assert pb.unreachable() is None


def test_obstacle_is_kept_out_and_jerk_is_reduced():
    dyn = _dyn("relative", _smooth())
    past = _smooth(1, 30, seed=5)[0][:6]
    pb0 = TrajOptProblem(dyn, past, 10, gamma=0.1)
    free = solve(pb0)
    # a sphere on the free path of the wrist (the 3-D state)
    c, r = free.states[5], 0.05
    obst = SphereObstacles([c], [r], frames=("wrist",), coords=frame_coords("wrist"))
    res = solve(TrajOptProblem(dyn, past, 10, gamma=0.1, terms=(obst,)))
    assert res.success, res.message
    assert obst.distances(free.states).min() < 0
    assert obst.distances(res.states).min() > -1e-6
    # jerk: pull the end somewhere else, with and without the smoothness term
    goal = state_goal("wrist", 3, free.states[-1] + 0.2)
    plain = solve(TrajOptProblem(dyn, past, 10, gamma=0.1, goal=goal))
    smooth = solve(TrajOptProblem(dyn, past, 10, gamma=0.1, goal=goal, terms=(Jerk(10.0),)))
    assert plain.success and smooth.success
    S = lambda X: np.vstack([past[-4:], X])  # noqa: E731
    assert Jerk.total(S(smooth.states), 4) < 0.9 * Jerk.total(S(plain.states), 4)
    assert "jerk" in smooth.cost_terms


def test_predictors_gp_trajopt_and_ja_trajopt(reaches):
    trajs = _smooth(4, 60, d=3)
    p = predictors.get("gp_trajopt", representation="wrist", history=4, max_windows=60, optimize=False,
                       gp_options={"alpha1": 1.3, "alpha2": 0.7, "beta": 1e3, "theta": np.full((4, 3), 0.1)})
    assert p.uses_goal and "gp_trajopt" in predictors.available() and "ja_trajopt" in predictors.available()
    p.fit(trajs)
    goal = trajs[0][20] + 0.01
    res = p.predict_result(trajs[0][:8], 12, goal)
    out = res.states
    assert out.shape == (12, 3) and res.solver.success
    np.testing.assert_allclose(out[-1], goal, atol=1e-6)
    q = predictors.from_dynamics("gp_trajopt", p.dynamics, representation="wrist", gamma=0.0)
    assert q.dynamics is p.dynamics and q.gamma == 0.0
    assert q.predict_batch(np.stack([trajs[0][:8]] * 2), 12, np.stack([goal] * 2)).shape == (2, 12, 3)
    with pytest.raises(InputError, match="ja_trajopt"):
        predictors.get("gp_trajopt", representation="joint_angles")
    with pytest.raises(InputError):
        predictors.get("ja_trajopt", representation="wrist")
    ja = predictors.from_dynamics("ja_trajopt", _dyn("relative", reaches.trajectories[:5]),
                                  representation="joint_angles")
    traj = reaches.trajectories[5]
    target = goal_of("joint_angles", traj[45])
    res = ja.predict_result(traj[30:36], 10, target)
    out = res.states
    assert out.shape == (10, 17) and res.solver.success, res.solver.message
    np.testing.assert_allclose(default_model().frame_position("wrist", out[-1]), target, atol=1e-6)
