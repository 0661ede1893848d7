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

Stopping test: ``||grad_Y L||_inf <= kkt_rtol * max(1, ||grad_Y V(X0)||_inf)`` (least-squares
multipliers, :func:`humanpred.trajopt.optimality.kkt_residual`) and constraint violation <= constraint_tol;
with ``SQP.task_tol``, also once the prediction has settled (:mod:`humanpred.trajopt.stopping`). A re-plan
starts from an earlier solve's states and memory shifted in time (:mod:`humanpred.trajopt.warm`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from humanpred.trajopt.band import SymBand, add_coordinate_blocks, sum_gram_blocks
from humanpred.trajopt.optimality import kkt_residual, make_result, scaled_gradient, scaled_jacobian
from humanpred.trajopt.options import SQP
from humanpred.trajopt.problem import TrajOptProblem
from humanpred.trajopt.qp import LowRank, QPSolution, solve_banded_qp, solve_osqp
from humanpred.trajopt.result import PhaseClock, SQPMemory, TrajOptResult
from humanpred.trajopt.stopping import StopTracker
from humanpred.trajopt.terms.base import CoordinateBlocks, CurvatureBlocks
from humanpred.trajopt.terms.goals import GoalConstraint, StateGoal

__all__ = ["solve_sqp", "assemble_hessian", "short_horizon_defaults", "with_horizon_defaults", "secant_correction"]

ARMIJO = 1e-4  # sufficient-decrease fraction of the l1 merit's predicted change (Nocedal & Wright, 18.3)
#: a step predicting less decrease than this (relative to max(1, merit)) is accepted if the merit grows by no
#: more: near the optimum the GP mean's rounding (an ill-conditioned kernel matrix) exceeds the decrease
NOISE = 1e-9
#: secant pairs come only from steps that start this close to the goal (m, state units), where the FK's
#: curvature and the joint limits no longer mislead them; chosen by benchmarks/trajopt_speed.py
#: (results/trajopt_speed.json, trajopt_speed_d120.json)
SECANT_VIOLATION = 1e-3
FD_STEP = 1e-6  # finite-difference step of the goal's Lagrangian curvature (state units)
#: the longest step (scaled units, inf-norm) after which the Gauss-Newton model is kept: near the optimum it
#: barely changes, and the exact gradient and the secant pairs carry the change; chosen by
#: benchmarks/trajopt_speed.py (results/trajopt_speed.json)
REUSE_STEP = 1e-1
#: weight of the variance term's PSD curvature model (:meth:`humanpred.dynamics.GPDynamics.variance_curvature`)
#: in the Hessian, from the first step the merit does not accept in full: without it full steps overshoot;
#: chosen by benchmarks/trajopt_speed.py (results/trajopt_speed.json, trajopt_speed_relative.json)
VARIANCE_CURVATURE = 0.1
#: the most predicted steps that get :data:`REUSE_STEP` and :data:`VARIANCE_CURVATURE` by default. What they depend
#: on is the number of steps, not the seconds: they help at D = 30 both at 120 Hz (0.25 s) and at 30 Hz (1 s), and
#: not at D = 120 (1 s at 120 Hz); chosen by benchmarks/trajopt_speed.py (results/trajopt_speed_d120.json) and
#: benchmarks/replan_latency.py --settings (results/replan_latency.json: the strict cold solves with and without)
SHORT_HORIZON_STEPS = 30


def short_horizon_defaults(horizon: int) -> tuple[float, float]:
    """The defaults (reuse_step, variance_curvature) for a horizon of ``horizon`` steps, whatever the model's frame
    rate: (:data:`REUSE_STEP`, :data:`VARIANCE_CURVATURE`) up to :data:`SHORT_HORIZON_STEPS` steps (0.25 s at
    120 Hz, 1 s at 30 Hz); (0, 0), a new plain Gauss-Newton model at every iterate, beyond."""
    if int(horizon) <= SHORT_HORIZON_STEPS:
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
    what it keeps: without them the SQP converges only linearly there."""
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


def _evaluate(problem: TrajOptProblem, Y: np.ndarray, clock: PhaseClock) -> _Point:
    """The iterate at Y: cost, gradient (the GP mean's vector-Jacobian product) and constraints; its
    Gauss-Newton model is built by :func:`_build_model` when a step starts there."""
    X = problem.from_scaled(Y)
    f, G, var = problem.cost_grad_variance(X, clock)
    eq, ineq = problem.equalities(), problem.inequalities()
    return _Point(Y, X, f, scaled_gradient(problem, G), var,
                  problem.residuals(X, eq, clock), scaled_jacobian(problem, problem.jacobians(X, eq, clock)),
                  problem.residuals(X, ineq, clock), scaled_jacobian(problem, problem.jacobians(X, ineq, clock)))


def _merit_value(problem: TrajOptProblem, Y: np.ndarray, mu: float, clock: PhaseClock) -> tuple[float, float]:
    X = problem.from_scaled(Y)
    f = problem.cost(X, clock)
    c = problem.residuals(X, problem.equalities(), clock)
    ci = problem.residuals(X, problem.inequalities(), clock)
    return f + mu * float(np.abs(c).sum() + np.maximum(-ci, 0.0).sum()), f


def gradient_noise(problem: TrajOptProblem, pt: _Point, clock: PhaseClock, delta: float = 1e-9) -> float:
    """The rounding noise of dV/dY at pt: the change of the gradient under two random perturbations of size
    ``delta`` (scaled units), whose true effect (~ H delta) is negligible; large for an ill-conditioned GP
    (e.g. alpha1 ~ 1e4, beta ~ 1e8 after the hyperparameter fit)."""
    rng = np.random.default_rng(0)
    return max(float(np.abs(_evaluate(problem, pt.Y + delta * rng.standard_normal(pt.Y.size), clock).g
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


@dataclass
class _State:
    """What the SQP carries from one iteration to the next."""

    pt: _Point
    lo_y: np.ndarray  # (n,) bounds on the scaled states Y
    hi_y: np.ndarray
    vcur: float = 0.0  # the variance curvature's weight in the model: joins at the first backtracked step
    mu: float = 0.0  # the l1 merit's penalty
    nu: float = 0.0  # Levenberg-Marquardt damping
    H0: SymBand | None = None  # the Gauss-Newton model (kept across short steps: REUSE_STEP)
    model_due: bool = False  # the iterate needs a new model (built when the next step is, not at the last iterate)
    warm: tuple[np.ndarray, np.ndarray] | None = None  # the last QP's active bounds
    pairs: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)  # secant pairs, oldest first
    n_fallback: int = 0
    n_models: int = 0


def with_horizon_defaults(options: SQP, horizon: int) -> SQP:
    """``options`` with ``reuse_step`` / ``variance_curvature`` left None set by :func:`short_horizon_defaults`."""
    reuse, vc = short_horizon_defaults(horizon)
    return replace(options, reuse_step=reuse if options.reuse_step is None else options.reuse_step,
                   variance_curvature=vc if options.variance_curvature is None else options.variance_curvature)


def solve_sqp(problem: TrajOptProblem, X0: np.ndarray, options: SQP, *, clock: PhaseClock, t_start: float,
              initial_cost: float, log: list[dict[str, float]] | None = None,
              memory: SQPMemory | None = None, warm_started: bool = False) -> TrajOptResult:
    """SQP from in-bounds states X0 (D, d) with ``options`` (:class:`~humanpred.trajopt.options.SQP`; None
    fields by :func:`with_horizon_defaults`); see :func:`humanpred.trajopt.solve.solve`. ``log``, if given,
    gets one dict per iteration (cost, violation, KKT residual, step, damping). ``memory`` (an earlier solve's,
    shifted to this problem's steps by :func:`humanpred.trajopt.warm.shift_memory`) seeds the secant pairs, the
    QP's active bounds, the merit penalty and the variance curvature; ``warm_started`` is reported in the result.

    Each iteration: the stopping tests (:class:`~humanpred.trajopt.stopping.StopTracker`), the model
    (:func:`_build_model`), a step (:func:`_find_step`: a step the merit rejects is shortened, backtracking to
    1/16, and then retried with Levenberg-Marquardt damping nu I added to the Hessian, nu x10 per retry and /4
    after each full step, which keeps the linearised goal from pulling the trajectory far along directions
    eq. (5) is flat in).
    """
    opts = with_horizon_defaults(options, problem.horizon)
    st = _initial_state(problem, X0, opts, clock, memory)
    stop = StopTracker(opts, opts.kkt_rtol * max(1.0, float(np.abs(st.pt.g).max(initial=0.0))), [])
    msg, ok, test, it = "", False, "", 0
    for it in range(opts.max_iter + 1):
        pt = st.pt
        kkt, lam_ls = kkt_residual(problem, pt.X, pt.g, pt.A, pt.C, pt.c_in)
        viol = max(float(np.abs(pt.c_eq).max(initial=0.0)), float(np.maximum(-pt.c_in, 0).max(initial=0.0)))
        if log is not None:
            log.append({"cost": pt.f, "violation": viol, "kkt": kkt, "nu": st.nu, "mu": st.mu, "noise": stop.noise,
                        "task_step": stop.task_step})
        done = stop.check(kkt, viol, it, lambda: gradient_noise(problem, st.pt, clock))
        if done is not None:
            ok, msg, test = done.success, done.message, done.test
            break
        low = _build_model(problem, st, lam_ls, opts, clock)
        new, sol, full = _find_step(problem, st, low, viol, opts, clock, log)
        if new is None:
            msg = (f"QP failed: {sol.message}" if not sol.ok else
                   f"line search failed at iteration {it + 1} (KKT residual {kkt:.2e}, violation {viol:.2e})")
            break
        stop.record_step(problem, pt.X, new.X, full)
        st.pt = new
    pt = st.pt
    kkt = kkt_residual(problem, pt.X, pt.g, pt.A, pt.C, pt.c_in)[0]
    tol = max(opts.constraint_tol, opts.task_tol) if test == "task" and opts.task_tol is not None else \
        opts.constraint_tol
    res = make_result(problem, pt.X, X0, initial_cost, ok, msg, it, clock, t_start, tol, "sqp", kkt,
                      stop.kkt_tol, n_fallback=st.n_fallback, stopped_by=test)
    res.gradient_noise, res.n_models = stop.noise, st.n_models
    res.task_tol, res.task_step, res.warm_started = opts.task_tol, stop.task_step, warm_started
    res.memory = SQPMemory(tuple(st.pairs), *(st.warm or (None, None)), st.mu, st.vcur, problem.n_free)
    return res


def _initial_state(problem: TrajOptProblem, X0: np.ndarray, opts: SQP, clock: PhaseClock,
                   memory: SQPMemory | None) -> _State:
    """The SQP's state at X0: the bounds on Y, the first iterate with its model, and what ``memory`` carries."""
    lo_y = np.tile((problem.lower[problem.free] - problem.ref[problem.free]) / problem.scale[problem.free],
                   problem.horizon)
    hi_y = np.tile((problem.upper[problem.free] - problem.ref[problem.free]) / problem.scale[problem.free],
                   problem.horizon)
    if memory is not None and memory.n_free != problem.n_free:
        memory = None
    vcur = memory.variance_curvature if memory is not None else 0.0
    st = _State(_evaluate(problem, problem.to_scaled(X0).ravel(), clock), lo_y, hi_y, vcur=vcur)
    if memory is not None:
        st.pairs = list(memory.pairs)[-opts.memory:] if opts.memory else []
        st.mu = memory.mu
        if memory.at_lo is not None and memory.at_hi is not None:
            st.warm = (memory.at_lo.copy(), memory.at_hi.copy())
    return st


def _build_model(problem: TrajOptProblem, st: _State, lam_ls: np.ndarray, opts: SQP, clock: PhaseClock
                 ) -> LowRank | None:
    """The banded Gauss-Newton model st.H0 at st.pt (unless the last one is kept: ``st.model_due`` False), from
    the curvature blocks there (:meth:`TrajOptProblem.curvature_blocks`: the GP mean's Jacobian, in a float32
    product where the GP's weights allow it), with the goal's Lagrangian curvature; returns the secant correction
    of the pairs (or None)."""
    blocks = None
    if st.model_due or st.H0 is None:  # the blocks outside the "qp" phase: their GP work is timed as "gp"
        st.model_due = False
        blocks = problem.curvature_blocks(st.pt.X, st.pt.var, clock, st.vcur)
    with clock.phase("qp"):
        if blocks is not None:
            H0 = assemble_hessian(problem, blocks)
            if opts.goal_curvature:
                Hc = _goal_curvature(problem, st.pt.X[-1], lam_ls)
                if Hc is not None:
                    H0.add_block(H0.n - problem.n_free, Hc)
            st.H0 = H0.add_diagonal(1e-12 * max(1.0, float(np.abs(H0.diagonal()).max())))
            st.n_models += 1
        return secant_correction(st.H0, st.pairs) if opts.memory > 0 else None


def _find_step(problem: TrajOptProblem, st: _State, low: LowRank | None, viol: float, opts: SQP,
               clock: PhaseClock, log: list[dict[str, float]] | None) -> tuple[_Point | None, QPSolution, bool]:
    """The next iterate (None if every retry failed), the last QP solution and whether the step was the full,
    undamped QP step. Up to 12 tries: a QP that fails halves theta (the fraction of the linearised constraint
    correction asked for) and raises the damping; a step the line search rejects raises the damping."""
    pt, H0 = st.pt, st.H0
    assert H0 is not None
    dlo, dhi = st.lo_y - pt.Y, st.hi_y - pt.Y
    theta = 1.0
    for _ in range(12):
        with clock.phase("qp"):
            H = H0.copy().add_diagonal(st.nu) if st.nu > 0 else H0
            sol, fell_back = _qp_step(problem, pt, H, dlo, dhi, opts.qp, st.warm, theta, low)
        st.n_fallback += fell_back
        if not sol.ok:  # too many bounds in the way, or the goal out of reach: a shorter step, less goal
            theta *= 0.5
            st.nu = max(10 * st.nu, 1e-1)
            continue
        st.mu = max(st.mu, 1.5 * float(np.abs(np.concatenate([sol.lam, sol.nu])).max(initial=0.0)) + 1e-8)
        new, trial, alpha = _line_search(problem, st, sol, H, low, theta, opts, clock)
        if new is not None:
            if log is not None:  # how the step was taken: its length, the bounds the QP held, retries
                log[-1].update(alpha=alpha, active=float((sol.at_lo | sol.at_hi).sum()), theta=theta)
            full = alpha == 1.0 and st.nu == 0.0 and theta == 1.0
            return _accept(problem, st, new, trial, sol, alpha, viol, opts, clock), sol, full
        st.nu = max(10 * st.nu, 1e-3)
    return None, sol, False


def _line_search(problem: TrajOptProblem, st: _State, sol: QPSolution, H: SymBand, low: LowRank | None,
                 theta: float, opts: SQP, clock: PhaseClock) -> tuple[_Point | None, _Point, float]:
    """(accepted point or None, the full step's trial point, step length) on the l1 merit
    ``V + mu (|c_eq|_1 + |max(0, -c_in)|_1)``: the full step, one second-order correction of a rejected full
    step (against the Maratos effect of the curved wrist goal), then backtracking to 1/16."""
    pt, dy, mu = st.pt, sol.dx, st.mu
    infeas = pt.infeasibility()
    phi0 = pt.f + mu * infeas
    dphi = float(pt.g @ dy) - mu * theta * infeas
    slack = NOISE * max(1.0, abs(phi0)) if -dphi <= NOISE * max(1.0, abs(phi0)) else 0.0
    trial = _evaluate(problem, np.clip(pt.Y + dy, st.lo_y, st.hi_y), clock)
    new: _Point | None = None
    if trial.f + mu * trial.infeasibility() <= phi0 + ARMIJO * dphi + slack:
        new = trial
    elif theta == 1.0 and opts.qp != "osqp" and not pt.C.shape[0] and trial.c_eq.size:  # second-order corr.
        dlo, dhi = st.lo_y - pt.Y, st.hi_y - pt.Y
        with clock.phase("qp"):
            soc = solve_banded_qp(H, H.u, np.zeros_like(pt.g), pt.A, -trial.c_eq, dlo - dy, dhi - dy,
                                  at_lo=sol.at_lo, at_hi=sol.at_hi, low_rank=low)
        if soc.ok:
            Ys = np.clip(pt.Y + dy + soc.dx, st.lo_y, st.hi_y)
            if _merit_value(problem, Ys, mu, clock)[0] <= phi0 + ARMIJO * dphi:
                new = _evaluate(problem, Ys, clock)
    alpha = 1.0
    while new is None and alpha > 1.0 / 16:
        alpha *= 0.5
        if _merit_value(problem, pt.Y + alpha * dy, mu, clock)[0] <= phi0 + ARMIJO * alpha * dphi:
            new = _evaluate(problem, pt.Y + alpha * dy, clock)
    return new, trial, alpha


def _accept(problem: TrajOptProblem, st: _State, new: _Point, trial: _Point, sol: QPSolution, alpha: float,
            viol: float, opts: SQP, clock: PhaseClock) -> _Point:
    """Book-keeping of an accepted step: warm start, secant pair, damping; returns ``new``, marked for a new
    Gauss-Newton model (``st.model_due``: built by :func:`_build_model` if the SQP goes on) unless the last one
    is kept."""
    pt, dy = st.pt, sol.dx
    st.warm = (sol.at_lo, sol.at_hi)
    if opts.memory > 0 and viol <= SECANT_VIOLATION:  # secant pair of grad L, at the QP's multipliers
        lam = sol.lam[: pt.A.shape[0]]
        yv = new.g - pt.g + (new.A - pt.A).T @ lam if lam.size else new.g - pt.g
        st.pairs = (st.pairs + [(new.Y - pt.Y, yv)])[-opts.memory :]
    st.nu = st.nu / 4 if alpha == 1.0 else st.nu
    st.nu = 0.0 if st.nu < 1e-8 else st.nu
    assert opts.variance_curvature is not None and opts.reuse_step is not None
    if new is not trial and st.vcur != opts.variance_curvature:
        # the model overestimated the decrease: from here on it has the variance curvature
        st.vcur = opts.variance_curvature
    # a short full step near the goal with the undamped model keeps the model: it barely changes
    st.model_due = not (new is trial and st.nu == 0.0 and viol <= SECANT_VIOLATION and
                        float(np.abs(dy).max(initial=0.0)) <= opts.reuse_step)
    return new
