"""Eq. (5) by a structured SQP: Gauss-Newton in the scaled states, banded QPs, an l1-merit line search.

Decision variables: the scaled free states Y (D, nf), Y_k = (s_{t+k+1} - s_t) / u, so that

- the Gauss-Newton Hessian of the mean residuals ``||(s_{k+1} - m(w_k)) / u||^2`` is block-banded (window k
  touches the T + 1 states S[k : k + T + 1]: bandwidth (T + 1) nf), as are the jerk's and the regularization's;
  the variance term adds no curvature (zero is PSD; its Hessian is not in general);
- joint limits are simple bounds on Y.

The goal constraint is linearised through its Jacobian (the FK Jacobian for the wrist), and the Lagrangian
curvature of a nonlinear goal (sum_i lam_i d^2 c_i on the last state, by finite differences of its
Jacobian) is added after projection onto the PSD cone. Each QP (:mod:`humanpred.trajopt.qp`): banded
Cholesky, the goal rows by a Schur complement, the bounds by an active-set loop; OSQP when the loop does not
settle, when many bounds are active, or with inequality terms (obstacles). Globalisation: backtracking on
the l1 merit ``V + mu (|c_eq|_1 + |max(0, -c_in)|_1)``, with one second-order correction of a rejected full step
(against the Maratos effect of the curved wrist goal).

Curvature the Gauss-Newton model leaves out (the GP mean's second derivatives times the residuals, the
variance term's) is as large as what it keeps along eq. (5)'s nearly flat directions, where plain
Gauss-Newton converges only linearly. Near the goal (violation <= ``SECANT_VIOLATION``) the last ``memory``
accepted steps give secant pairs of the Lagrangian's gradient, and the model is their BFGS update: banded
plus a rank-2-per-pair term, which every QP takes by the Woodbury identity (:func:`secant_correction`).
Once a step needs backtracking, a PSD model of the variance term's curvature joins the banded part
(:data:`VARIANCE_CURVATURE`).

Cost per iteration: every iterate gets the cost, its gradient (the GP mean's vector-Jacobian product, not its
Jacobian) and the constraints; the Gauss-Newton model (the GP mean's Jacobian, in a float32 product where the
GP's weights allow it: :meth:`TrajOptProblem.curvature_blocks`; the band's assembly and its Cholesky factor) is
built at an accepted point unless the step there was short (:data:`REUSE_STEP`), when the last model and its
factorisation are kept.

Stopping test (issue 12): ``||grad_Y L||_inf <= kkt_rtol * max(1, ||grad_Y V(X0)||_inf)`` (least-squares
multipliers, :func:`humanpred.trajopt.optimality.kkt_residual`) and constraint violation <= constraint_tol.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from humanpred.trajopt.band import SymBand, add_coordinate_blocks, sum_gram_blocks
from humanpred.trajopt.optimality import kkt_residual, make_result, scaled_gradient, scaled_jacobian
from humanpred.trajopt.problem import TrajOptProblem
from humanpred.trajopt.qp import LowRank, QPSolution, solve_banded_qp, solve_osqp
from humanpred.trajopt.result import PhaseClock, TrajOptResult
from humanpred.trajopt.terms.base import CoordinateBlocks, CurvatureBlocks
from humanpred.trajopt.terms.goals import GoalConstraint, StateGoal

__all__ = ["solve_sqp", "assemble_hessian", "short_horizon_defaults"]

ARMIJO = 1e-4
#: near the optimum the GP mean is noisier than the decrease a step predicts (an ill-conditioned kernel
#: matrix: measured ~1e-10 in the cost of a D = 30 reach); a step predicting less than this (relative to
#: max(1, merit)) is accepted if the merit grows by no more than the same (the gradients stay accurate)
NOISE = 1e-9
#: secant pairs are taken only from steps that start this close to the goal (m, state units): further out the
#: FK's curvature and the joint limits entering the active set make them mislead (measured, HDM05 wrist goal,
#: 24 windows at D = 30 / 5 at D = 120, mean SQP iterations: no pairs 8.8 / 30.4, pairs from every step
#: 7.3 / -, from steps within 1e-2: 6.8 / 25.2, within 1e-3: 6.7 / 19.2)
SECANT_VIOLATION = 1e-3
FD_STEP = 1e-6  # finite-difference step of the goal's Lagrangian curvature (state units)
#: the longest step (scaled units, inf-norm) after which the SQP keeps the Gauss-Newton model: near the optimum
#: the model barely changes between iterates, and the exact gradient (the GP mean's vector-Jacobian product,
#: no Jacobian) and the secant pairs carry the change. The model's assembly and factorisation and the GP's
#: Jacobian were two thirds of an iteration (measured, HDM05 ja_trajopt D = 30, 20 windows, median time per
#: solve, one other job running: a new model every iterate 0.286 s, kept after steps <= 1e-2: 0.215 s,
#: <= 1e-1: 0.195 s; iterations unchanged to within one)
REUSE_STEP = 1e-1
#: the weight of the variance term's curvature model in the SQP's Hessian, a fraction of the kernel's own
#: curvature 2 w (a1 - var) (:meth:`humanpred.dynamics.GPDynamics.variance_curvature`; the exact Hessian's
#: other terms cancel it to ~0.3x on its diagonal). Without it the Gauss-Newton model underestimates the
#: curvature and full steps overshoot. It joins the model at the first step the merit does not accept in
#: full. Measured on 20 windows at D = 30, mean SQP iterations (median): HDM05 ja_trajopt absolute windows,
#: weight 0: 19.6 (15), always 0.1: 15.3 (13.5), from the first backtrack: 14.4 (12.5); relative windows
#: 27.5 (20) / 17.2 (17.5) / 18.1 (16.5); the synthetic reaches 5.5 / 8.5 / 5.5. Always on, 0.03 gave 19.4
#: (relative), 0.5 23.9 and 1 31.9 (absolute)
VARIANCE_CURVATURE = 0.1
#: the longest horizon (steps) for which :func:`short_horizon_defaults` keeps the Gauss-Newton model across short
#: steps and turns the variance curvature on. Both were measured to help at D = 30 and not at D = 120, on the 1 s
#: study's 30 windows (converged, median iterations): HDM05, a new model every iterate and no variance curvature
#: 80 %, 79; models kept after steps <= 1e-2: 77 %, 78.5; <= 1e-1: 73 %, 78.5 (no faster); with the variance
#: curvature from the first backtrack as well: 73 %, 78. The synthetic reaches: variance curvature off 60 %, 29;
#: on 57 %, 84
SHORT_HORIZON = 30


def short_horizon_defaults(horizon: int) -> tuple[float, float]:
    """The defaults (reuse_step, variance_curvature) for a horizon of ``horizon`` steps: (:data:`REUSE_STEP`,
    :data:`VARIANCE_CURVATURE`) up to :data:`SHORT_HORIZON` steps (0.25 s at 120 Hz), where they were measured to
    help; (0, 0), a new plain Gauss-Newton model at every iterate, beyond."""
    if int(horizon) <= SHORT_HORIZON:
        return REUSE_STEP, VARIANCE_CURVATURE
    return 0.0, 0.0


@dataclass
class _Point:
    """Everything the SQP needs at one iterate."""

    Y: np.ndarray  # (n,)
    X: np.ndarray  # (D, d)
    f: float
    g: np.ndarray  # (n,)
    var: np.ndarray  # (D,) the GP variances of the D windows
    blocks: list[CurvatureBlocks | CoordinateBlocks] | None  # None: no Gauss-Newton model here (REUSE_STEP)
    c_eq: np.ndarray
    A: np.ndarray  # (m, n)
    c_in: np.ndarray
    C: np.ndarray  # (p, n)

    def infeasibility(self) -> float:
        return float(np.abs(self.c_eq).sum() + np.maximum(-self.c_in, 0.0).sum())


def assemble_hessian(problem: TrajOptProblem, blocks: list[CurvatureBlocks | CoordinateBlocks]) -> SymBand:
    """sum 2 J^T J of the curvature blocks in the scaled free states Y, straight into band storage
    (:func:`humanpred.trajopt.band.sum_gram_blocks`; rows of the observed past are dropped), plus the
    coordinate-wise blocks (:func:`humanpred.trajopt.band.add_coordinate_blocks`)."""
    free = np.flatnonzero(problem.free)
    parts = [(np.take(blk.jacobian * (np.sqrt(2.0) * problem.scale), free, axis=3), blk.start)  # w.r.t. Y
             for blk in blocks if not isinstance(blk, CoordinateBlocks)]
    H = sum_gram_blocks(parts, problem.T, problem.horizon, problem.n_free)
    for blk in blocks:
        if isinstance(blk, CoordinateBlocks):
            add_coordinate_blocks(H, blk.start, blk.blocks, problem.T, problem.free, problem.scale)
    return H


def _goal_curvature(problem: TrajOptProblem, x: np.ndarray, lam: np.ndarray) -> np.ndarray | None:
    """PSD part of sum_i lam_i d^2 c_i / dY_last^2 (nf, nf) for a nonlinear goal, or None (linear goal)."""
    goal = problem.goal
    if not isinstance(goal, GoalConstraint) or isinstance(goal, StateGoal) or not lam.size:
        return None
    free = np.flatnonzero(problem.free)
    g0 = goal.last_jacobian(x).T @ lam[: goal.target.size]
    Hc = np.empty((free.size, free.size))
    for i, j in enumerate(free):
        xp = x.copy()
        xp[j] += FD_STEP
        Hc[:, i] = (goal.last_jacobian(xp).T @ lam[: goal.target.size] - g0)[free] / FD_STEP
    s = problem.scale[free]
    Hc = 0.5 * (Hc + Hc.T) * s[:, None] * s[None, :]
    w, V = np.linalg.eigh(Hc)
    return (V * np.maximum(w, 0.0)) @ V.T


def secant_correction(H: np.ndarray | SymBand, pairs: list[tuple[np.ndarray, np.ndarray]]) -> LowRank | None:
    """The BFGS updates of H by the secant pairs (s, y), oldest first, as one low-rank term U C U^T, so that
    B = H + U C U^T meets B s = y for the newest pair (Powell's damping keeps B positive definite when
    y^T s is small; Nocedal & Wright, Procedure 18.2). H: the Gauss-Newton model (n, n) at the current
    iterate, PD; the pairs correct the curvature it leaves out (the GP mean's second derivatives times the
    residuals, the variance term's), which along eq. (5)'s nearly flat directions is of the same size as
    what it keeps: without them the SQP converges only linearly there (measured: rate ~0.6 per iteration on
    the HDM05 wrist goal)."""
    cols: list[np.ndarray] = []
    coef: list[float] = []
    for sv, yv in pairs:
        Bs = H @ sv + (LowRank(np.column_stack(cols), np.asarray(coef)).matvec(sv) if cols else 0.0)
        sBs = float(sv @ Bs)
        ys = float(yv @ sv)
        if not (sBs > 0.0 and np.isfinite(sBs) and np.isfinite(ys)):
            continue
        if ys < 0.2 * sBs:  # damping: y <- theta y + (1 - theta) B s
            theta = 0.8 * sBs / (sBs - ys)
            yv = theta * yv + (1.0 - theta) * Bs
            ys = float(yv @ sv)
        cols += [Bs, yv]
        coef += [-1.0 / sBs, 1.0 / ys]
    return LowRank(np.column_stack(cols), np.asarray(coef)) if cols else None


def _evaluate(problem: TrajOptProblem, Y: np.ndarray, clock: PhaseClock, curvature: bool = True,
              variance_curvature: float = VARIANCE_CURVATURE) -> _Point:
    """The iterate at Y: cost, gradient (the GP mean's vector-Jacobian product) and constraints, and with
    ``curvature`` the Gauss-Newton blocks (:func:`_with_model`)."""
    X = problem.from_scaled(Y)
    f, G, var = problem.cost_grad_variance(X, clock)
    eq, ineq = problem.equalities(), problem.inequalities()
    pt = _Point(Y, X, f, scaled_gradient(problem, G), var, None,
                problem.residuals(X, eq, clock), scaled_jacobian(problem, problem.jacobians(X, eq, clock)),
                problem.residuals(X, ineq, clock), scaled_jacobian(problem, problem.jacobians(X, ineq, clock)))
    return _with_model(problem, pt, clock, variance_curvature) if curvature else pt


def _with_model(problem: TrajOptProblem, pt: _Point, clock: PhaseClock, variance_curvature: float) -> _Point:
    """pt with the Gauss-Newton blocks (:meth:`TrajOptProblem.curvature_blocks`: the GP mean's Jacobian, in a
    float32 product where the GP's weights allow it); its cost, gradient and constraints are kept."""
    return replace(pt, blocks=problem.curvature_blocks(pt.X, pt.var, clock, variance_curvature))


def _merit_value(problem: TrajOptProblem, Y: np.ndarray, mu: float, clock: PhaseClock) -> tuple[float, float]:
    X = problem.from_scaled(Y)
    f = problem.cost(X, clock)
    c = problem.residuals(X, problem.equalities(), clock)
    ci = problem.residuals(X, problem.inequalities(), clock)
    return f + mu * float(np.abs(c).sum() + np.maximum(-ci, 0.0).sum()), f


def gradient_noise(problem: TrajOptProblem, pt: _Point, clock: PhaseClock, delta: float = 1e-9) -> float:
    """The rounding noise of dV/dY at pt: the change of the gradient under two random perturbations of size
    ``delta`` (scaled units), whose true effect (~ H delta) is negligible. An ill-conditioned GP (e.g.
    alpha1 ~ 1e4, beta ~ 1e8 after the hyperparameter fit) measured ~4e-6 on a D = 30 reach."""
    rng = np.random.default_rng(0)
    return max(float(np.abs(_evaluate(problem, pt.Y + delta * rng.standard_normal(pt.Y.size), clock, False).g
                            - pt.g).max()) for _ in range(2))


def _qp_step(problem: TrajOptProblem, pt: _Point, H: SymBand, dlo: np.ndarray, dhi: np.ndarray,
             qp: str, warm: tuple[np.ndarray, np.ndarray] | None, theta: float = 1.0,
             low_rank: LowRank | None = None) -> tuple[QPSolution, bool]:
    """The QP step at pt, asking for ``theta`` of the linearised constraint correction: banded unless
    ``qp == "osqp"`` or there are inequality rows; OSQP as fallback (unless ``qp == "banded"``).
    Returns (solution, whether the fallback ran)."""
    sol: QPSolution | None = None
    if qp != "osqp" and not pt.C.shape[0]:
        at_lo, at_hi = warm if warm is not None else (None, None)
        sol = solve_banded_qp(H, H.u, pt.g, pt.A, -theta * pt.c_eq, dlo, dhi, at_lo=at_lo, at_hi=at_hi,
                              low_rank=low_rank)
        if sol.ok or qp == "banded" or "did not finish" in sol.message:  # damping next, not OSQP
            return sol, False
    c_in = np.minimum(pt.c_in, 0.0) * theta + np.maximum(pt.c_in, 0.0)
    Hd = H.dense() + low_rank.dense() if low_rank is not None else H.dense()
    return solve_osqp(Hd, pt.g, pt.A, -theta * pt.c_eq, dlo, dhi, pt.C, -c_in), sol is not None


def solve_sqp(problem: TrajOptProblem, X0: np.ndarray, *, max_iter: int, constraint_tol: float, kkt_rtol: float,
              clock: PhaseClock, t_start: float, initial_cost: float, goal_curvature: bool = True,
              qp: str = "auto", memory: int = 2, reuse_step: float = REUSE_STEP,
              variance_curvature: float = VARIANCE_CURVATURE,
              log: list[dict[str, float]] | None = None) -> TrajOptResult:
    """SQP from in-bounds states X0 (D, d); see :func:`humanpred.trajopt.solve.solve`.

    Args:
        qp: "auto" (banded, OSQP as fallback), "banded" (no fallback) or "osqp" (every QP by OSQP).
        memory: secant pairs of the last accepted steps that correct the Gauss-Newton model
            (:func:`secant_correction`); 0: plain Gauss-Newton.
        reuse_step: the next iterate keeps the Gauss-Newton model (and its banded factorisation) of this one
            when the full QP step was taken undamped within ``SECANT_VIOLATION`` of the goal and moved no
            scaled coordinate by more than this; 0: a new model at every iterate (see :data:`REUSE_STEP`).
        variance_curvature: the weight of the variance term's PSD curvature model (see
            :data:`VARIANCE_CURVATURE`); 0: none (plain Gauss-Newton).
        log: if given, one dict per iteration is appended (cost, violation, KKT residual, step, damping).

    A step the merit rejects is shortened (backtracking to 1/16) and then retried with Levenberg-Marquardt
    damping nu I added to the Hessian (nu x10 per retry; /4 after each full step), which keeps the
    linearised goal from pulling the trajectory far along directions eq. (5) is flat in.
    """
    D, nf = problem.horizon, problem.n_free
    lo_y = np.tile((problem.lower[problem.free] - problem.ref[problem.free]) / problem.scale[problem.free], D)
    hi_y = np.tile((problem.upper[problem.free] - problem.ref[problem.free]) / problem.scale[problem.free], D)
    vcur = 0.0  # the variance term's curvature model joins at the first step the merit does not accept in full
    pt = _evaluate(problem, problem.to_scaled(X0).ravel(), clock, True, vcur)
    kkt_tol = kkt_rtol * max(1.0, float(np.abs(pt.g).max(initial=0.0)))
    mu, nu, n_fallback, n_models = 0.0, 0.0, 0, 0
    H0: SymBand | None = None
    warm: tuple[np.ndarray, np.ndarray] | None = None
    pairs: list[tuple[np.ndarray, np.ndarray]] = []
    msg, ok, it, noise, history = "", False, 0, 0.0, []
    for it in range(max_iter + 1):
        kkt, lam_ls = kkt_residual(problem, pt.X, pt.g, pt.A, pt.C, pt.c_in)
        viol = max(float(np.abs(pt.c_eq).max(initial=0.0)), float(np.maximum(-pt.c_in, 0).max(initial=0.0)))
        if viol <= constraint_tol:
            history.append(kkt)
        # stagnation: over the feasible iterates, the KKT residual fell by less than half in three iterations
        stalled = len(history) > 3 and min(history[-3:]) > 0.5 * history[-4]
        if log is not None:
            log.append({"cost": pt.f, "violation": viol, "kkt": kkt, "nu": nu, "mu": mu, "noise": noise})
        if viol <= constraint_tol and kkt <= kkt_tol:
            ok, msg = True, "converged"
            break
        if viol <= constraint_tol and stalled and not noise:  # measure the floor the gradient can reach
            noise = gradient_noise(problem, pt, clock)
        if viol <= constraint_tol and kkt <= max(kkt_tol, 2.0 * noise):
            ok, msg = True, (f"converged to the noise floor of the dynamics' gradient: KKT residual {kkt:.2e} "
                             f"<= 2 x noise {noise:.2e} (strict test {kkt_tol:.1e} unmet)")
            break
        if it == max_iter:
            msg = (f"SQP did not converge in {max_iter} iterations (KKT residual {kkt:.2e} > {kkt_tol:.1e} or "
                   f"violation {viol:.2e} > {constraint_tol:g})")
            break
        with clock.phase("qp"):
            if pt.blocks is not None or H0 is None:  # else: the last iterate's model (and its factorisation)
                if pt.blocks is None:
                    pt = _with_model(problem, pt, clock, vcur)
                assert pt.blocks is not None
                H0 = assemble_hessian(problem, pt.blocks)
                if goal_curvature:
                    Hc = _goal_curvature(problem, pt.X[-1], lam_ls)
                    if Hc is not None:
                        H0.add_block(H0.n - nf, Hc)
                H0.add_diagonal(1e-12 * max(1.0, float(np.abs(H0.diagonal()).max())))
                n_models += 1
            low = secant_correction(H0, pairs) if memory > 0 else None
        dlo, dhi = lo_y - pt.Y, hi_y - pt.Y
        new: _Point | None = None
        theta = 1.0  # constraint relaxation: the QP asks for theta of the linearised goal correction
        for _ in range(12):  # relaxation and damping retries
            with clock.phase("qp"):
                H = H0.copy().add_diagonal(nu) if nu > 0 else H0
                sol, fell_back = _qp_step(problem, pt, H, dlo, dhi, qp, warm, theta, low)
            n_fallback += fell_back
            if not sol.ok:  # too many bounds in the way, or the goal out of reach: a shorter step, less goal
                theta *= 0.5
                nu = max(10 * nu, 1e-1)
                continue
            dy = sol.dx
            mu = max(mu, 1.5 * float(np.abs(np.concatenate([sol.lam, sol.nu])).max(initial=0.0)) + 1e-8)
            infeas = pt.infeasibility()
            phi0 = pt.f + mu * infeas
            dphi = float(pt.g @ dy) - mu * theta * infeas
            slack = NOISE * max(1.0, abs(phi0)) if -dphi <= NOISE * max(1.0, abs(phi0)) else 0.0
            trial = _evaluate(problem, np.clip(pt.Y + dy, lo_y, hi_y), clock, False)
            if trial.f + mu * trial.infeasibility() <= phi0 + ARMIJO * dphi + slack:
                new = trial
            elif theta == 1.0 and qp != "osqp" and not pt.C.shape[0] and trial.c_eq.size:  # second-order corr.
                with clock.phase("qp"):
                    soc = solve_banded_qp(H, H.u, np.zeros_like(pt.g), pt.A, -trial.c_eq, dlo - dy, dhi - dy,
                                          at_lo=sol.at_lo, at_hi=sol.at_hi, low_rank=low)
                if soc.ok:
                    Ys = np.clip(pt.Y + dy + soc.dx, lo_y, hi_y)
                    if _merit_value(problem, Ys, mu, clock)[0] <= phi0 + ARMIJO * dphi:
                        new = _evaluate(problem, Ys, clock, False)
            alpha = 1.0
            while new is None and alpha > 1.0 / 16:
                alpha *= 0.5
                if _merit_value(problem, pt.Y + alpha * dy, mu, clock)[0] <= phi0 + ARMIJO * alpha * dphi:
                    new = _evaluate(problem, pt.Y + alpha * dy, clock, False)
            if new is not None:
                if log is not None:  # how the step was taken: its length, the bounds the QP held, retries
                    log[-1].update(alpha=alpha, active=float((sol.at_lo | sol.at_hi).sum()), theta=theta)
                warm = (sol.at_lo, sol.at_hi)
                if memory > 0 and viol <= SECANT_VIOLATION:  # secant pair of grad L, at the QP's multipliers
                    lam = sol.lam[: pt.A.shape[0]]
                    yv = new.g - pt.g + (new.A - pt.A).T @ lam if lam.size else new.g - pt.g
                    pairs = (pairs + [(new.Y - pt.Y, yv)])[-memory:]
                nu = nu / 4 if alpha == 1.0 else nu
                nu = 0.0 if nu < 1e-8 else nu
                if new is not trial and vcur != variance_curvature:
                    # the model overestimated the decrease: from here on it has the variance curvature
                    vcur = variance_curvature
                    new = _with_model(problem, new, clock, vcur)
                elif not (new is trial and nu == 0.0 and viol <= SECANT_VIOLATION
                          and float(np.abs(dy).max(initial=0.0)) <= reuse_step):
                    # a new Gauss-Newton model, unless the full step was short and taken near the goal with
                    # the undamped model: then the model barely changes (and the secant pairs follow it)
                    new = _with_model(problem, new, clock, vcur)
                break
            nu = max(10 * nu, 1e-3)
        if new is None:
            msg = (f"QP failed: {sol.message}" if not sol.ok else
                   f"line search failed at iteration {it + 1} (KKT residual {kkt:.2e}, violation {viol:.2e})")
            break
        pt = new
    kkt = kkt_residual(problem, pt.X, pt.g, pt.A, pt.C, pt.c_in)[0]
    res = make_result(problem, pt.X, X0, initial_cost, ok, msg, it, clock, t_start, constraint_tol, "sqp", kkt,
                      kkt_tol, n_fallback=n_fallback)
    res.gradient_noise, res.n_models = noise, n_models
    return res
