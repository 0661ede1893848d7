"""The structured SQP solver of eq. (5) against SLSQP, its banded QP against OSQP, and its curvature blocks
against finite differences."""

import dataclasses
import time

import numpy as np
import pytest
from fdcheck import assert_jacobian, numerical_jacobian

from humanpred import predictors
from humanpred.data.synthetic.reaches import synthetic_reaches
from humanpred.data.synthetic.splines import synthetic_splines
from humanpred.dynamics.gp import GPDynamics
from humanpred.errors import InputError, UnknownNameError
from humanpred.representation import default_model, goal_of
from humanpred.trajopt import SLSQP, SQP, Jerk, TrajOptProblem, WristGoal, solve, state_goal
from humanpred.trajopt.band import SymBand, band_blocks
from humanpred.trajopt.qp import solve_banded_qp, solve_osqp
from humanpred.trajopt.result import PhaseClock
from humanpred.trajopt.sqp import _goal_curvature, assemble_hessian, secant_correction, solve_sqp
from humanpred.trajopt.terms.dynamics import windows_of


def _dyn(rep, trajs, T=4, **gp):
    d = trajs[0].shape[1]
    opts = {"alpha1": 1.3, "alpha2": 0.7, "theta": np.full((T, d), 1.0 / (T * d)), "beta": 1e3, **gp}
    return GPDynamics(history=T, window_encoding=rep, max_windows=80, optimize=False, gp_options=opts).fit(trajs)


@pytest.fixture(scope="module")
def reaches():
    return synthetic_reaches(6, seed=0, representation="joint_angles")


def _spline_problem(rep):
    trajs = synthetic_splines(8, seed=0)
    dyn = _dyn(rep, trajs[:6])
    traj = trajs[7]
    past = traj[40:44]
    return TrajOptProblem(dyn, past, 15, gamma=0.1, goal=state_goal("state", 1, traj[58]), terms=(Jerk(0.05),))


def _reach_problem(reaches, rep, D=12):
    dyn = _dyn(rep, reaches.trajectories[:5], T=6)
    traj = reaches.trajectories[5]
    past, future = traj[30:36], traj[36 : 36 + D]
    return TrajOptProblem(dyn, past, D, gamma=0.1, goal=WristGoal(goal_of("joint_angles", future[-1])))


def _assert_same_optimum(pb):
    ref = solve(pb, SLSQP(max_iter=2000, tol=1e-15))
    assert ref.success, ref.message
    sqp = solve(pb, SQP(kkt_rtol=1e-10))
    assert sqp.success and sqp.message == "converged", sqp.message
    assert sqp.solver == "sqp" and sqp.kkt_residual <= sqp.kkt_tolerance
    assert sqp.constraint_violation["max"] < 1e-9
    assert abs(sqp.cost - ref.cost) <= 1e-6 * abs(ref.cost)
    np.testing.assert_allclose(sqp.states, ref.states, atol=1e-5)
    assert sqp.n_iter < ref.n_iter
    return ref, sqp


@pytest.mark.parametrize("rep", ["absolute", "relative"])
def test_sqp_matches_converged_slsqp_on_the_1d_data(rep):
    ref, sqp = _assert_same_optimum(_spline_problem(rep))
    assert set(sqp.cost_terms) == set(ref.cost_terms) == {"mean", "variance", "jerk", "regularization"}
    assert sqp.times["total"] == sqp.time_s and sqp.gp_time_s + sqp.qp_time_s <= sqp.time_s


@pytest.mark.parametrize("rep", ["absolute", "relative"])
def test_sqp_matches_converged_slsqp_on_synthetic_reaches(reaches, rep):
    pb = _reach_problem(reaches, rep)
    ref, sqp = _assert_same_optimum(pb)
    target = pb.goal.target
    assert np.linalg.norm(default_model().frame_position("wrist", sqp.states[-1]) - target) < 1e-9
    assert np.all(sqp.states >= pb.lower - 1e-12) and np.all(sqp.states <= pb.upper + 1e-12)
    # the problem is immutable: solving again from the same start gives the same result
    again = solve(pb, SQP(kkt_rtol=1e-10))
    np.testing.assert_array_equal(again.states, sqp.states)
    with pytest.raises(dataclasses.FrozenInstanceError):
        pb.horizon = 3
    with pytest.raises(ValueError):
        pb.rollout[0, 0] = 1.0


def test_every_qp_by_osqp_gives_the_same_optimum(reaches):
    pb = _reach_problem(reaches, "relative", D=8)
    banded = solve(pb, SQP(kkt_rtol=1e-9))
    osqp = solve(pb, SQP(kkt_rtol=1e-9, qp="osqp"))
    assert banded.success and osqp.success, (banded.message, osqp.message)
    np.testing.assert_allclose(osqp.states, banded.states, atol=1e-5)
    assert abs(osqp.cost - banded.cost) <= 1e-6 * banded.cost


def test_a_failing_solve_says_so(reaches):
    pb = _reach_problem(reaches, "relative")
    res = solve(pb, SQP(max_iter=1))
    assert not res.success and "did not converge in 1 iterations" in res.message
    assert res.kkt_residual > res.kkt_tolerance
    far = WristGoal(default_model().frame_position("pelvis", pb.ref) + [10.0, 0, 0])
    bad = solve(dataclasses.replace(pb, goal=far), solver="sqp")
    assert not bad.success and "unreachable" in bad.message
    with pytest.raises(UnknownNameError, match="sqp"):
        solve(pb, solver="newton")


def test_solver_options_are_checked_values(reaches):
    pb = _reach_problem(reaches, "relative", D=6)
    np.testing.assert_array_equal(solve(pb).states, solve(pb, SQP()).states)  # the default
    np.testing.assert_array_equal(solve(pb, "slsqp").states, solve(pb, SLSQP()).states)  # a name: its defaults
    assert solve(pb, SQP(memory=0, max_iter=3)).n_iter <= 3
    with pytest.raises(InputError, match="SQP max_iter must be an integer >= 1"):
        SQP(max_iter=0)
    with pytest.raises(UnknownNameError, match="banded"):
        SQP(qp="dense")
    with pytest.raises(InputError, match="SQP reuse_step"):
        SQP(reuse_step=-1.0)
    with pytest.raises(InputError, match="SLSQP tol must be"):
        SLSQP(tol=float("nan"))
    with pytest.raises(InputError, match="solver must be 'sqp', 'slsqp', SQP"):
        solve(pb, 3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        SQP().memory = 3
    with pytest.raises(InputError, match="gamma"):
        predictors.get("ja_trajopt", gamma=-1.0)
    with pytest.raises(UnknownNameError, match="metric"):
        predictors.get("ja_trajopt", metric="euclidean")


def _random_band_qp(rng, n=60, u=7, m=3):
    B = np.zeros((n, n))
    for o in range(u + 1):
        B += np.diag(rng.normal(size=n - o), -o)
    H = B @ B.T + 0.1 * np.eye(n)
    H[np.abs(np.subtract.outer(np.arange(n), np.arange(n))) > 2 * u] = 0.0  # keep it banded (and SPD)
    g = rng.normal(size=n) * 3
    A = np.zeros((m, n))
    A[:, -9:] = rng.normal(size=(m, 9))
    b = rng.normal(size=m) * 0.1
    lo, hi = -np.full(n, 0.3), np.full(n, 0.3)
    return H + 1e-3 * np.eye(n), 2 * u, g, A, b, lo, hi


def test_banded_qp_matches_osqp_with_many_active_bounds():
    rng = np.random.default_rng(0)
    for _ in range(3):
        H, u, g, A, b, lo, hi = _random_band_qp(rng)
        if np.linalg.eigvalsh(H).min() <= 0:
            continue
        a = solve_banded_qp(H, u, g, A, b, lo, hi)
        o = solve_osqp(H, g, A, b, lo, hi, eps=1e-10)
        assert a.ok and o.ok, (a.message, o.message)
        n_active = int(a.at_lo.sum() + a.at_hi.sum())
        assert n_active >= 5  # the test exercises the active set
        np.testing.assert_allclose(a.dx, o.dx, atol=1e-6)
        np.testing.assert_allclose(A @ a.dx, b, atol=1e-10)
        # KKT of the banded solution: stationarity with bound multipliers of the right sign
        mu = H @ a.dx + g + A.T @ a.lam
        assert np.all(mu[a.at_lo] >= -1e-8) and np.all(mu[a.at_hi] <= 1e-8)
        assert np.abs(mu[~(a.at_lo | a.at_hi)]).max() < 1e-8


def test_banded_qp_with_a_low_rank_term_matches_the_dense_qp():
    # the SQP's quasi-Newton correction U C U^T (not banded) enters by the Woodbury identity: the same
    # solution as OSQP on the dense H + U C U^T, with active bounds
    rng = np.random.default_rng(1)
    H, u, g, A, b, lo, hi = _random_band_qp(rng)
    s, y = rng.normal(size=(2, g.size))
    y = H @ s + 0.5 * y  # y^T s > 0 mostly; damping covers the rest
    low = secant_correction(H, [(rng.normal(size=g.size), H @ rng.normal(size=g.size)), (s, y)])
    assert low is not None and low.U.shape[1] == 4
    B = H + low.dense()
    assert np.linalg.eigvalsh(B).min() > 0  # BFGS with Powell's damping keeps it positive definite
    a = solve_banded_qp(H, u, g, A, b, lo, hi, low_rank=low)
    o = solve_osqp(B, g, A, b, lo, hi, eps=1e-10)
    assert a.ok and o.ok, (a.message, o.message)
    assert int(a.at_lo.sum() + a.at_hi.sum()) >= 5
    np.testing.assert_allclose(a.dx, o.dx, atol=1e-6)
    mu = B @ a.dx + g + A.T @ a.lam
    assert np.all(mu[a.at_lo] >= -1e-8) and np.all(mu[a.at_hi] <= 1e-8)
    assert np.abs(mu[~(a.at_lo | a.at_hi)]).max() < 1e-8


@pytest.mark.parametrize("with_low_rank", [False, True])
def test_fixed_variables_as_schur_rows_equal_the_fixed_band_and_factorise_once(with_low_rank):
    # the equality subproblem with fixed variables taken as rows of the Schur complement (one factorisation of H)
    # equals the one with their rows and columns of H replaced by the identity's (a factorisation per working set)
    from humanpred.trajopt import qp as qp_module
    from humanpred.trajopt.band import SymBand

    rng = np.random.default_rng(3)
    H, u, g, A, b, lo, hi = _random_band_qp(rng)
    low = secant_correction(H, [(rng.normal(size=g.size), H @ rng.normal(size=g.size))]) if with_low_rank else None
    band = SymBand.from_dense(H, u)
    for k in (0, 1, 4, 12):
        W = np.zeros(g.size, bool)
        W[rng.choice(g.size, k, replace=False)] = True
        vW = np.where(W, rng.uniform(-0.3, 0.3, g.size), 0.0)
        x, lam = qp_module._eqp(band, g, A, b, W, vW, low)
        x_ref, lam_ref = qp_module._eqp_fixed(SymBand.from_dense(H, u), g, A, b, W, vW, low)
        np.testing.assert_allclose(x, x_ref, atol=1e-9)
        np.testing.assert_allclose(lam, lam_ref, atol=1e-9)
        np.testing.assert_allclose(A @ x, b, atol=1e-10)
        np.testing.assert_array_equal(x[W], vW[W])
    assert list(band._factors) == [None]  # every working set used the one factorisation of H


def test_feasible_start_meets_the_rows_inside_the_box_on_the_columns_they_touch():
    from humanpred.trajopt.qp import _feasible_start

    rng = np.random.default_rng(4)
    n, m = 40, 3
    A = np.zeros((m, n))
    A[:, -6:] = rng.normal(size=(m, 6))
    lo, hi = -np.full(n, 0.3), np.full(n, 0.3)
    corners = [np.concatenate([np.zeros(n - 6), 0.3 * np.sign(rng.normal(size=6))]) for _ in range(20)]
    far = next(A @ z for z in corners if np.abs(np.linalg.pinv(A) @ (A @ z)).max() > 0.3)  # reachable
    for b, inside in ((0.01 * rng.normal(size=m), True), (far, False)):  # the short point inside the box, outside
        short = np.linalg.pinv(A) @ b
        assert bool(np.all(np.abs(short) < 0.3)) is inside
        x = _feasible_start(A, b, lo, hi, 1e-10)
        assert x is not None
        np.testing.assert_allclose(A @ x, b, atol=1e-9)
        assert np.all(x >= lo) and np.all(x <= hi) and not x[:-6].any()
        if inside:
            np.testing.assert_allclose(x, short, atol=1e-9)  # the minimum-norm point
    assert _feasible_start(A, 50.0 * np.ones(m), lo, hi, 1e-10) is None  # out of reach within the bounds


def test_banded_qp_beyond_the_range_space_limit_solves_the_same_qp(monkeypatch):
    from humanpred.trajopt import qp as qp_module

    rng = np.random.default_rng(0)
    H, u, g, A, b, lo, hi = _random_band_qp(rng)
    a = solve_banded_qp(H, u, g, A, b, lo, hi)
    monkeypatch.setattr(qp_module, "RANGE_SPACE_MAX", 0)  # every working set by the fixed band
    f = solve_banded_qp(H, u, g, A, b, lo, hi)
    assert a.ok and f.ok and int(a.at_lo.sum() + a.at_hi.sum()) >= 5
    np.testing.assert_allclose(a.dx, f.dx, atol=1e-9)
    np.testing.assert_array_equal(a.at_lo, f.at_lo)
    np.testing.assert_array_equal(a.at_hi, f.at_hi)


def test_secant_correction_meets_the_newest_secant_condition():
    rng = np.random.default_rng(2)
    H = np.diag(rng.uniform(1.0, 3.0, 12))
    pairs = [(rng.normal(size=12), rng.normal(size=12)) for _ in range(2)]
    pairs = [(sv, H @ sv * 0.3 + 0.05 * yv) for sv, yv in pairs]  # the model overestimates the curvature
    low = secant_correction(H, pairs)
    s, y = pairs[-1]
    np.testing.assert_allclose((H + low.dense()) @ s, y, rtol=1e-10, atol=1e-12)
    # a pair of negative curvature is damped (Powell), not taken: B stays positive definite
    bad = secant_correction(H, [(s, -H @ s)])
    assert np.linalg.eigvalsh(H + bad.dense()).min() > 0
    assert secant_correction(H, []) is None


def test_secant_pairs_change_the_path_not_the_optimum(reaches):
    pb = _reach_problem(reaches, "relative")
    X0 = pb.initial_states()
    res = {}
    for memory in (0, 2):
        opts = SQP(max_iter=100, constraint_tol=1e-9, kkt_rtol=1e-9, memory=memory)
        res[memory] = solve_sqp(pb, X0, opts, clock=PhaseClock(), t_start=time.perf_counter(), initial_cost=pb.cost(X0))
        assert res[memory].success, res[memory].message
    assert abs(res[0].cost - res[2].cost) <= 1e-8 * abs(res[0].cost)
    np.testing.assert_allclose(res[0].states, res[2].states, atol=1e-6)


def test_curvature_blocks_match_finite_differences(reaches):
    # the blocks' residual Jacobians: 2 J^T r of the mean residuals is the mean term's gradient
    pb = _reach_problem(reaches, "relative", D=6)
    pb0 = dataclasses.replace(pb, gamma=0.0, regularization=0.0)
    X = pb.initial_states() + 0.01 * np.random.default_rng(4).normal(size=pb.rollout.shape) * pb.free
    val, G, blocks = pb0.gauss_newton(X, PhaseClock())
    S = pb0._sequence(X)
    W = windows_of(S, pb0.T)
    mean, _ = pb0.dynamics.predict_next(W)
    R = (X - mean) / pb0.scale  # residual k over S[k : k + T + 1]
    gS = np.zeros_like(S)
    J = blocks[0].jacobian
    for k, s in enumerate(blocks[0].start):
        gS[s : s + J.shape[2]] += 2.0 * np.einsum("r,rwd->wd", R[k], J[k])
    np.testing.assert_allclose(gS[pb0.T :], G, rtol=1e-8, atol=1e-12)
    # each block's Jacobian against finite differences of its residual
    k = 3

    def resid(window):
        Sk = S.copy()
        Sk[k : k + pb0.T + 1] = window
        m, _ = pb0.dynamics.predict_next(Sk[None, k : k + pb0.T])
        return (Sk[k + pb0.T] - m[0]) / pb0.scale

    assert_jacobian(resid, S[k : k + pb0.T + 1], J[k], rtol=1e-5, atol=1e-7)


def _dense_gram_sum(parts: list[tuple[np.ndarray, np.ndarray]], n_seq: int, nf: int) -> np.ndarray:
    """The reference for the banded assembly: sum_k J_k^T J_k as a dense (n_seq nf, n_seq nf) array over the whole
    sequence, window by window; parts as in :func:`humanpred.trajopt.band.sum_gram_blocks`."""
    dense = np.zeros((n_seq * nf,) * 2)
    for J, starts in parts:
        for Jk, s in zip(J, starts, strict=True):
            Jf = Jk.reshape(Jk.shape[0], -1)
            dense[s * nf : s * nf + Jf.shape[1], s * nf : s * nf + Jf.shape[1]] += Jf.T @ Jf
    return dense


def test_assembled_hessian_is_the_dense_sum_of_the_blocks(reaches):
    from humanpred.trajopt.band import sum_gram_blocks

    pb = _reach_problem(reaches, "relative", D=7)
    X = pb.initial_states() + 0.01 * np.random.default_rng(5).normal(size=pb.rollout.shape) * pb.free
    _, _, blocks = pb.gauss_newton(X, PhaseClock())
    free, nf, T = np.flatnonzero(pb.free), pb.n_free, pb.T
    dense = _dense_gram_sum([(np.sqrt(2.0) * blk.jacobian[..., free] * pb.scale[free], blk.start)
                             for blk in blocks], T + pb.horizon, nf)  # 2 J^T J in Y; the past dropped below
    H = assemble_hessian(pb, blocks).dense()
    np.testing.assert_allclose(H, dense[T * nf :, T * nf :], rtol=1e-12, atol=1e-12 * np.abs(dense).max())
    parts = [(blk.jacobian[..., free], blk.start) for blk in blocks]
    shuffled = [(J[::-1], s[::-1]) for J, s in parts]  # starts need not be consecutive
    np.testing.assert_allclose(sum_gram_blocks(shuffled, T, pb.horizon, nf).ab,
                               sum_gram_blocks(parts, T, pb.horizon, nf).ab, rtol=1e-12, atol=1e-12)


def test_sum_gram_blocks_equals_the_dense_sum_for_mixed_widths_and_starts():
    # two parts of different widths, windows starting in the observed past, unordered starts with gaps
    from humanpred.trajopt.band import sum_gram_blocks

    rng = np.random.default_rng(3)
    n_past, n_states, nf = 4, 6, 2
    parts = [(rng.normal(size=(5, 3, 4, nf)), np.array([5, 0, 2, 6, 3])),
             (rng.normal(size=(3, 2, 2, nf)), np.array([8, 1, 4]))]
    dense = _dense_gram_sum(parts, n_past + n_states, nf)
    H = sum_gram_blocks(parts, n_past, n_states, nf)
    assert H.u == 4 * nf - 1
    np.testing.assert_allclose(H.dense(), dense[n_past * nf :, n_past * nf :], rtol=1e-13, atol=1e-13)


def test_jerk_and_regularization_curvature_is_their_exact_hessian():
    pb = _spline_problem("relative")
    pb = dataclasses.replace(pb, gamma=0.0)
    X = pb.initial_states()
    _, _, blocks = pb.gauss_newton(X, PhaseClock())
    H = assemble_hessian(pb, blocks[1:]).dense()  # jerk and regularization: quadratic, GN is exact
    pb_q = dataclasses.replace(pb, goal=None)

    def grad_y(y):
        Xy = pb_q.from_scaled(y)
        S = np.vstack([pb_q.window, Xy])
        g = Jerk(0.05).value_and_grad(S, pb_q.T, pb_q.scale)[1][pb_q.T :] + pb_q._regularization(Xy)[1]
        return (g[:, pb_q.free] * pb_q.scale[pb_q.free]).ravel()

    y = pb_q.to_scaled(X).ravel()
    np.testing.assert_allclose(numerical_jacobian(grad_y, y, eps=1e-4), H, atol=1e-6)


def test_goal_curvature_is_psd_and_zero_for_state_goals(reaches):
    pb = _reach_problem(reaches, "relative")
    x = pb.rollout[-1]
    Hc = _goal_curvature(pb, x, np.array([0.3, -0.2, 0.5]))
    assert Hc.shape == (pb.n_free, pb.n_free)
    assert np.linalg.eigvalsh(Hc).min() >= -1e-10
    assert _goal_curvature(_spline_problem("relative"), np.zeros(1), np.ones(1)) is None


def test_predictors_choose_the_solver(reaches):
    dyn = _dyn("relative", reaches.trajectories[:5], T=6)
    traj = reaches.trajectories[5]
    target = goal_of("joint_angles", traj[47])
    out = {}
    for solver in ("sqp", "slsqp"):
        p = predictors.from_dynamics("ja_trajopt", dyn, representation="joint_angles", solver=solver)
        res = p.predict_result(traj[30:36], 12, target)
        out[solver] = res.states
        assert res.solver.success and res.solver.solver == solver, res.solver.message
    np.testing.assert_allclose(out["sqp"], out["slsqp"], atol=1e-3)
    assert predictors.get("ja_trajopt").solver == SQP()
    assert predictors.get("ja_trajopt", solver="slsqp").solver == SLSQP()
    assert predictors.get("ja_trajopt", solver=SQP(memory=0)).solver.memory == 0
    with pytest.raises(UnknownNameError):
        predictors.get("gp_trajopt", representation="wrist", solver="ipopt")


def test_symmetric_band_storage_matches_the_dense_matrix():
    rng = np.random.default_rng(5)
    n, u = 23, 5
    H = rng.normal(size=(n, n))
    H = H + H.T
    H[np.abs(np.subtract.outer(np.arange(n), np.arange(n))) > u] = 0.0
    S = SymBand.from_dense(H, u)
    assert S.u == u and S.n == n
    np.testing.assert_array_equal(S.dense(), H)
    x = rng.normal(size=n)
    np.testing.assert_allclose(S @ x, H @ x, rtol=1e-13, atol=1e-13)
    M = rng.normal(size=(4, 4))
    M = M + M.T
    H2 = H.copy()
    H2[17:21, 17:21] += M
    np.testing.assert_allclose(S.copy().add_block(17, M).dense(), H2, atol=1e-15)
    np.testing.assert_array_equal(S.dense(), H)  # copy() left S alone
    W = np.zeros(n, bool)
    W[[0, 9, 22]] = True
    F = H.copy()
    F[W], F[:, W] = 0.0, 0.0
    F[W, W] = 1.0
    np.testing.assert_array_equal(S.fixed(W).dense(), F)
    B = band_blocks(np.stack([M, 2 * M]))
    assert B.shape == (2, 4, 4) and B[1, 1, 2] == 2 * M[3, 2] and B[0, 2, 2] == 0.0


# ---------------------------------------------------------------- cheaper iterations: kept models, variance curvature
def test_coordinate_blocks_enter_the_band_as_the_dense_hessian():
    rng = np.random.default_rng(7)
    n_past, D, d, w = 3, 6, 4, 3
    free = np.array([True, False, True, True])
    scale = np.array([0.5, 2.0, 1.5, 0.8])
    start = np.arange(D + n_past - w + 1)  # some groups start in the observed past
    A = rng.normal(size=(len(start), d, w, w))
    blocks = np.einsum("gjab,gjcb->gjac", A, A)  # PSD per coordinate
    S = n_past + D
    full = np.zeros((S, d, S, d))  # the Hessian over the whole sequence, state units
    for g, s0 in enumerate(start):
        for j in range(d):
            full[s0 : s0 + w, j, s0 : s0 + w, j] += blocks[g, j]
    f = np.flatnonzero(free)
    ref = full[n_past:][:, f][:, :, n_past:][:, :, :, f] * np.multiply.outer(scale[f], scale[f])[None, :, None, :]
    ref = ref.reshape(D * f.size, D * f.size)
    H = SymBand.zeros(D * f.size, w * f.size - 1)
    H.add_diagonal(0.0)
    from humanpred.trajopt.band import add_coordinate_blocks

    add_coordinate_blocks(H, start, blocks, n_past, free, scale)
    np.testing.assert_allclose(H.dense(), ref, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("rep", ["absolute", "relative"])
def test_variance_curvature_is_the_kernels_own_term_through_the_encoding(reaches, rep):
    dyn = _dyn(rep, reaches.trajectories[:5], T=6)
    W = np.stack([reaches.trajectories[5][30:36], reaches.trajectories[4][20:26]])
    _, var = dyn.predict_next(W)
    Hc = dyn.variance_curvature(var)  # (B, d, T, T)
    T, d = 6, W.shape[2]
    enc = lambda x: dyn._encode(x.reshape(1, T, d)).reshape(-1)  # noqa: E731 (normalised input, linear)
    E = numerical_jacobian(enc, W[0].reshape(-1))  # (T d, T d)
    for b in range(len(W)):
        h = 2.0 * dyn.gp_.ard_weights() * (dyn.gp_.alpha1_ - var[b])  # diagonal in the normalised input
        ref = (E.T * h) @ E  # in the window, state units
        got = np.zeros((T * d, T * d))
        for j in range(d):
            got[np.ix_(np.arange(T) * d + j, np.arange(T) * d + j)] = Hc[b, j]
        np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-9 * np.abs(ref).max())
        assert np.linalg.eigvalsh(got).min() > -1e-9 * np.abs(got).max()


def test_the_cheap_paths_change_the_iterations_not_the_optimum(reaches):
    # gamma = 10: the variance term matters, the first full step overshoots and the variance curvature joins
    pb = dataclasses.replace(_reach_problem(reaches, "relative", D=20), gamma=10.0)
    X0 = pb.initial_states()
    run = {}
    for name, kw in {"plain": {"reuse_step": 0.0, "variance_curvature": 0.0},
                     "default": {}, "aggressive": {"reuse_step": 10.0, "variance_curvature": 1.0}}.items():
        opts = SQP(max_iter=100, constraint_tol=1e-9, kkt_rtol=1e-9, **kw)
        run[name] = solve_sqp(pb, X0, opts, clock=PhaseClock(), t_start=time.perf_counter(), initial_cost=pb.cost(X0))
        assert run[name].success and run[name].message.startswith("converged"), (name, run[name].message)
    for name in ("default", "aggressive"):
        assert abs(run[name].cost - run["plain"].cost) <= 1e-8 * abs(run["plain"].cost)
        np.testing.assert_allclose(run[name].states, run["plain"].states, atol=1e-6)
    assert run["plain"].n_models == run["plain"].n_iter  # a model at every iterate
    assert run["default"].n_models < run["default"].n_iter  # models kept across short steps
    assert run["default"].n_iter < run["plain"].n_iter


def test_variance_curvature_makes_a_variance_dominated_solve_converge(reaches):
    pb = dataclasses.replace(_reach_problem(reaches, "relative"), gamma=100.0)
    X0 = pb.initial_states()
    kw = dict(max_iter=100, constraint_tol=1e-9, kkt_rtol=1e-9)
    plain = solve_sqp(pb, X0, SQP(variance_curvature=0.0, **kw), clock=PhaseClock(), t_start=time.perf_counter(),
                      initial_cost=pb.cost(X0))
    with_it = solve_sqp(pb, X0, SQP(**kw), clock=PhaseClock(), t_start=time.perf_counter(), initial_cost=pb.cost(X0))
    assert not plain.success and "did not converge in 100 iterations" in plain.message  # backtracks to 1/4 on
    assert with_it.success and with_it.message.startswith("converged") and with_it.n_iter < 60
    assert with_it.cost <= plain.cost


def test_gradient_without_the_jacobian_equals_the_gauss_newton_one(reaches):
    pb = _reach_problem(reaches, "absolute", D=8)
    X = pb.initial_states() + 0.01 * np.random.default_rng(3).normal(size=pb.rollout.shape) * pb.free
    f1, G1 = pb.cost_and_grad(X)  # the GP mean's vector-Jacobian product
    f2, G2, _ = pb.gauss_newton(X)  # its full Jacobian
    assert f1 == pytest.approx(f2, rel=1e-13)
    np.testing.assert_allclose(G1, G2, rtol=1e-10, atol=1e-12 * np.abs(G2).max())
    assert_jacobian(pb.cost, X, G1, rtol=1e-5, atol=1e-7)


def test_band_factor_is_kept_until_the_matrix_changes():
    rng = np.random.default_rng(2)
    H, u, *_ = _random_band_qp(rng)
    S = SymBand.from_dense(H, u)
    W = np.zeros(H.shape[0], bool)
    W[[3, 10]] = True
    a, b = S.cholesky(), S.cholesky(W)
    assert S.cholesky() is a and S.cholesky(W) is b and S.cholesky(np.zeros_like(W)) is a
    S.add_diagonal(1.0)
    c = S.cholesky()
    assert c is not a and not np.allclose(c, a)
    from scipy.linalg import cholesky_banded

    np.testing.assert_allclose(c, cholesky_banded(S.ab, lower=True))
    S.add_block(0, np.eye(3))
    assert S.cholesky() is not c


def test_the_cheap_paths_are_the_default_up_to_30_steps():
    from humanpred.trajopt.sqp import REUSE_STEP, VARIANCE_CURVATURE, short_horizon_defaults

    assert short_horizon_defaults(30) == (REUSE_STEP, VARIANCE_CURVATURE) and REUSE_STEP > 0 < VARIANCE_CURVATURE
    assert short_horizon_defaults(31) == short_horizon_defaults(120) == (0.0, 0.0)
