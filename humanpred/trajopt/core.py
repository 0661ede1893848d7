"""Trajectory optimisation of the GP rollout (the paper's eq. 5), solved by SLSQP with analytic gradients.

Build the problem as data, then solve it::

    problem = TrajOptProblem(dynamics, past, horizon=30, gamma=0.1, goal=WristGoal(target))
    result = solve(problem)          # TrajOptResult: states (D, d), success, message, costs, violation, times

Cost, eq. (5), over the decision states X = (s_{t+1}, ..., s_{t+D}):

    V(X) = sum_{k=0}^{D-1} ||(s_{t+k+1} - m(w_k)) / u||^2 + gamma * v(w_k)

where w_k is the window of the T states before s_{t+k+1} (observed past and decision states mixed), m and v
the GP dynamics' mean and latent variance (eq. 2, 3). **Metric**: with ``metric="normalized"`` (default) the
residual is divided per dimension by u = ``dynamics.out_scale_``, the SD of the GP's training outputs (of the
one-step change for the relative representation, of the state for the absolute one): the mean term is then
in the GP's normalised output units like the variance (also dimensionless, eq. 3), and joint angles and
metres mix without an arbitrary exchange rate. ``metric="state"`` uses u = 1 (plain state units).

The gradient of every window (GPDynamics.predict_next_with_gradients, through the representation and the
normalisation) is scattered onto the up to T states the window contains; all D windows go to the GP in one
batched call per evaluation, and SLSQP's fun and jac share it (cached per x).

Decision variables: coordinates that are constant in the GP's training data (output SD below
``CONSTANT_SD``, e.g. the pelvis of the synthetic reaches) and, whenever a term uses the human model, the
segment-length joints are held at the last observed value. The rest is scaled by u and centred on the last
observed state, so SLSQP sees a well-conditioned problem. Joint limits are bounds when a model is involved.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

from humanpred.errors import InputError, NotFittedError, UnknownNameError
from humanpred.trajopt.terms import (
    REACH_MARGIN_M,
    Jerk,
    SphereObstacles,
    StateGoal,
    WristGoal,
    frame_coords,
    state_goal,
)

__all__ = [
    "TrajOptProblem", "TrajOptResult", "solve", "blend_to_goal", "StateGoal", "WristGoal", "Jerk",
    "SphereObstacles", "frame_coords", "state_goal", "DEFAULT_GAMMA", "METRICS",
]

#: Default variance weight gamma of eq. (5). Measured (issue 4, horizon 30, GP on 300 windows): the mean error
#: hardly depends on it - 1-D synthetic data 0.00945 / 0.00944 / 0.00943 / 0.00935 and synthetic wrist reaches
#: 0.00613 / 0.00613 / 0.00615 / 0.00641 m for gamma = 0 / 0.1 / 1 / 10 - because the latent variance (normalised
#: units, small near the training data) is small beside the mean term, while gamma = 10 needs up to 4x more
#: SLSQP iterations on the reaches. 0.1 keeps a weak preference for well-supported windows at no cost in accuracy.
DEFAULT_GAMMA = 0.1
METRICS = ("normalized", "state")
#: Weight of the weak pull of the scaled increments towards the rollout's (see TrajOptProblem).
DEFAULT_REGULARIZATION = 1e-3
#: A coordinate whose GP training outputs vary less than this (state units) is held fixed.
CONSTANT_SD = 1e-6


@dataclass
class TrajOptProblem:
    """Eq. (5) as data.

    Args:
        dynamics: a fitted :class:`humanpred.dynamics.GPDynamics`.
        past: (T', d) observed states, T' >= T (the last T are used).
        horizon: D >= 1, the number of predicted states.
        gamma: weight of the variance term (>= 0).
        goal: :class:`StateGoal`, :class:`WristGoal` or None (unconstrained).
        terms: extra terms, e.g. ``Jerk(weight)``, ``SphereObstacles(...)``.
        bounds: (lower (d,), upper (d,)) in state units, or None: the model's joint limits when a term uses
            the human model, otherwise unbounded.
        fixed: extra coordinates (indices) held at the last observed value.
        metric: ``"normalized"`` (default) or ``"state"``, see the module docstring.
        reach_margin: metres the shoulder may add to the arm length in the up-front reach check.
        regularization: rho of an extra cost rho * ||z - z_rollout||^2 on the scaled increments z (each
            step's change in units of the GP's output SD) towards the gp_multistep rollout's. Eq. (5) is
            nearly flat along directions the GP dynamics continue (e.g. any constant velocity for the
            absolute representation), which makes SLSQP's quadratic subproblems singular and its steps
            explode; a small rho (default 1e-3: a one-SD change per step costs 1e-3) keeps them well posed.
            Its minimum is the rollout, so with gamma = 0 and no constraint the optimum is still the rollout.
    """

    dynamics: Any
    past: np.ndarray
    horizon: int
    gamma: float = DEFAULT_GAMMA
    goal: StateGoal | WristGoal | None = None
    terms: Sequence[Jerk | SphereObstacles] = ()
    bounds: tuple[np.ndarray, np.ndarray] | None = None
    fixed: Sequence[int] = ()
    metric: str = "normalized"
    reach_margin: float = REACH_MARGIN_M
    regularization: float = DEFAULT_REGULARIZATION
    counters: dict[str, float] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        dyn = self.dynamics
        if not getattr(dyn, "is_fitted", False):
            raise NotFittedError("the dynamics are not fitted; call fit(trajectories) first")
        self.T, d = int(dyn.history), int(dyn.dim_)
        past = np.asarray(self.past, dtype=np.float64)
        if past.ndim != 2 or past.shape[1] != d or past.shape[0] < self.T:
            raise InputError(f"past has shape {past.shape}; expected (T', {d}) with T' >= {self.T}")
        if not np.all(np.isfinite(past)):
            raise InputError("past states contain NaN or inf")
        self.past = past[-self.T :]
        if int(self.horizon) != self.horizon or self.horizon < 1:
            raise InputError(f"horizon must be a positive integer, got {self.horizon!r}")
        self.horizon = int(self.horizon)
        if not (np.isfinite(self.gamma) and self.gamma >= 0):
            raise InputError(f"gamma must be finite and >= 0, got {self.gamma}")
        if self.metric not in METRICS:
            raise UnknownNameError("metric", self.metric, METRICS)
        self.dim = d
        self.terms = tuple(self.terms)
        for t in self.terms:
            if getattr(t, "kind", None) not in ("cost", "eq", "ineq"):
                raise InputError(f"unknown term {t!r}: expected Jerk or SphereObstacles")
        for t in self._constraints():
            t.bind(d)
        self.scale = np.asarray(dyn.out_scale_, float) if self.metric == "normalized" else np.ones(d)
        # fixed coordinates: constant in the training data, the segment lengths with a model, given ones
        fixed = np.minimum(np.asarray(dyn.out_scale_), np.asarray(dyn.in_scale_)) < CONSTANT_SD
        if isinstance(self.goal, StateGoal):
            fixed[self.goal._i] = False
        model = next((t.model for t in (self.goal, *self.terms) if getattr(t, "model", None) is not None), None)
        self.model = model
        if model is not None:
            fixed[model.length_indices] = True
        fixed[np.asarray(list(self.fixed), dtype=int)] = True
        self.free = ~fixed
        if self.bounds is None and model is not None:
            self.bounds = (model.lower.copy(), model.upper.copy())
        if self.bounds is not None:
            lo, hi = (np.broadcast_to(np.asarray(b, float), (d,)).copy() for b in self.bounds)
            if np.any(lo > hi):
                raise InputError("bounds: lower > upper")
            self.bounds = (lo, hi)
        self.ref = self.past[-1].copy()
        self.counters = {"gp_time_s": 0.0, "constraint_time_s": 0.0, "n_fev": 0, "n_jev": 0, "n_cev": 0}
        self._cache: tuple[bytes, Any] | None = None
        if not (np.isfinite(self.regularization) and self.regularization >= 0):
            raise InputError(f"regularization must be finite and >= 0, got {self.regularization}")
        self._z_ref: np.ndarray | None = None

    # ---- variables: scaled increments ------------------------------------------------------------
    @property
    def n_var(self) -> int:
        return self.horizon * int(self.free.sum())

    def states(self, z: np.ndarray) -> np.ndarray:
        """Decision vector z -> states X (D, d): X[k, free] = s_t + u * sum_{m <= k} z[m] (increments)."""
        X = np.repeat(self.ref[None], self.horizon, axis=0)
        Z = np.asarray(z, dtype=np.float64).reshape(self.horizon, -1)
        X[:, self.free] += np.cumsum(Z, axis=0) * self.scale[self.free]
        return X

    def variables(self, X: np.ndarray) -> np.ndarray:
        """States X (D, d) -> decision vector z (the fixed coordinates are dropped)."""
        Y = (np.asarray(X, dtype=np.float64)[:, self.free] - self.ref[self.free]) / self.scale[self.free]
        return np.diff(np.vstack([np.zeros((1, Y.shape[1])), Y]), axis=0).ravel()

    def _to_z(self, G: np.ndarray) -> np.ndarray:
        """A gradient w.r.t. X (..., D, d) -> w.r.t. z (..., n_var) (adjoint of :meth:`states`)."""
        G = G[..., self.free] * self.scale[self.free]
        G = np.flip(np.cumsum(np.flip(G, axis=-2), axis=-2), axis=-2)
        return G.reshape(G.shape[:-2] + (-1,))

    def _constraints(self) -> list[Any]:
        return ([self.goal] if self.goal is not None else []) + [t for t in self.terms if t.kind != "cost"]

    # ---- cost, eq. (5) -----------------------------------------------------------------------------
    def _windows(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        S = np.vstack([self.past, X])  # (T + D, d)
        idx = np.arange(self.horizon)[:, None] + np.arange(self.T)[None, :]
        return S, S[idx]  # windows (D, T, d): w_k = S[k : k + T] predicts S[T + k] = X[k]

    def cost_terms(self, X: np.ndarray) -> dict[str, float]:
        """{"mean", "variance", extra term names...} of states X (D, d); one batched GP call."""
        S, W = self._windows(np.asarray(X, dtype=np.float64))
        t0 = time.perf_counter()
        mean, var = self.dynamics.predict_next(W)
        self.counters["gp_time_s"] += time.perf_counter() - t0
        R = (X - mean) / self.scale
        out = {"mean": float(np.sum(R * R)), "variance": float(self.gamma * var.sum())}
        for t in self.terms:
            if t.kind == "cost":
                out[t.name] = out.get(t.name, 0.0) + t.value_and_grad(S, self.T, self.scale)[0]
        if self.regularization > 0:
            out["regularization"] = self._regularization(X)[0]
        return out

    def _regularization(self, X: np.ndarray) -> tuple[float, np.ndarray]:
        """rho * ||z - z_rollout||^2 and its gradient w.r.t. X (D, d)."""
        if self._z_ref is None:
            self._z_ref = self.variables(self.initial_states())
        dz = (self.variables(X) - self._z_ref).reshape(self.horizon, -1)
        a = 2.0 * self.regularization * dz
        gY = a - np.vstack([a[1:], np.zeros((1, a.shape[1]))])  # z_k = Y_k - Y_{k-1}
        G = np.zeros_like(X)
        G[:, self.free] = gY / self.scale[self.free]
        return float(self.regularization * np.sum(dz * dz)), G

    def cost(self, X: np.ndarray) -> float:
        return float(sum(self.cost_terms(X).values()))

    def cost_and_grad(self, X: np.ndarray) -> tuple[float, np.ndarray]:
        """V(X) and dV/dX (D, d) in state units (analytic, through every window a state appears in)."""
        X = np.asarray(X, dtype=np.float64)
        S, W = self._windows(X)
        t0 = time.perf_counter()
        mean, var, dmean, dvar = self.dynamics.predict_next_with_gradients(W)
        self.counters["gp_time_s"] += time.perf_counter() - t0
        R = (X - mean) / self.scale  # (D, d)
        val = float(np.sum(R * R) + self.gamma * var.sum())
        Rs = R / self.scale
        gS = np.zeros_like(S)
        gS[self.T :] = 2.0 * Rs  # d/ds_{t+k+1} of its own residual
        GW = -2.0 * np.einsum("ki,kitj->ktj", Rs, dmean) + self.gamma * dvar  # d/dw_k (D, T, d)
        for t in range(self.T):  # w_k[t] = S[k + t]
            gS[t : t + self.horizon] += GW[:, t]
        for term in self.terms:
            if term.kind == "cost":
                v, g = term.value_and_grad(S, self.T, self.scale)
                val += v
                gS += g
        G = gS[self.T :]
        if self.regularization > 0:
            v, g = self._regularization(X)
            val += v
            G = G + g
        return val, G

    # ---- what SLSQP calls (decision vector z) --------------------------------------------------------
    def grad(self, z: np.ndarray) -> np.ndarray:
        """dV/dz, analytic; cost and gradient are cached per z (:meth:`fun` at the same z reuses them)."""
        key = np.asarray(z, dtype=np.float64).tobytes()
        if self._cache is None or self._cache[0] != key:
            self.counters["n_jev"] += 1
            val, G = self.cost_and_grad(self.states(z))
            self._cache = (key, (val, self._to_z(G)))
        return self._cache[1][1].copy()  # SLSQP may write into the arrays it is given

    def fun(self, z: np.ndarray) -> float:
        """V(z): the cached value where the gradient was computed at z, else one cost-only GP call (what
        SLSQP's line search and its own finite differences call)."""
        key = np.asarray(z, dtype=np.float64).tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1][0]
        self.counters["n_fev"] += 1
        X = self.states(z)
        if not np.all(np.isfinite(X)):
            return float("inf")
        return self.cost(X)

    def fun_and_grad(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        g = self.grad(z)
        return self._cache[1][0], g  # type: ignore[index]

    def _cons(self, kind: str, z: np.ndarray, jac: bool) -> np.ndarray:
        t0 = time.perf_counter()
        X = self.states(z)
        self.counters["n_cev"] += 1
        parts = [(t.jac(X) if jac else t.fun(X)) for t in self._constraints() if t.kind == kind]
        self.counters["constraint_time_s"] += time.perf_counter() - t0
        if jac:
            return self._to_z(np.concatenate(parts, axis=0))
        return np.concatenate(parts)

    def scipy_constraints(self, analytic: bool = True, limit_joints: Sequence[int] = ()) -> list[dict[str, Any]]:
        """SLSQP constraint dicts: the equality and inequality terms, and the bounds of the coordinates
        ``limit_joints`` as linear inequalities (in increment variables a box on the states is not a box)."""
        out = []
        for kind in ("eq", "ineq"):
            if any(t.kind == kind for t in self._constraints()):
                c: dict[str, Any] = {"type": kind, "fun": lambda z, k=kind: self._cons(k, z, False)}
                if analytic:
                    c["jac"] = lambda z, k=kind: self._cons(k, z, True)
                out.append(c)
        joints = [j for j in limit_joints if self.free[j]]
        if self.bounds is not None and joints:
            D, d = self.horizon, self.dim
            sel = np.zeros((len(joints), D, D, d))  # row (j, k): d X[k, j] / d X
            for r, j in enumerate(joints):
                sel[r, np.arange(D), np.arange(D), j] = 1.0
            A = self._to_z(sel).reshape(len(joints) * D, -1)
            lo, hi = self.bounds[0][joints], self.bounds[1][joints]
            A2 = np.vstack([A, -A])

            def lim(z: np.ndarray) -> np.ndarray:
                Xj = self.states(z)[:, joints].T  # (len(joints), D)
                return np.concatenate([(Xj - lo[:, None]).ravel(), (hi[:, None] - Xj).ravel()])

            c = {"type": "ineq", "fun": lim}
            if analytic:
                c["jac"] = lambda z: A2.copy()
            out.append(c)
        return out

    def near_limits(self, X: np.ndarray, margin: float) -> list[int]:
        """Free coordinates of X (D, d) within ``margin`` (state units) of a bound, or beyond it."""
        if self.bounds is None:
            return []
        near = (X - self.bounds[0] < margin) | (self.bounds[1] - X < margin)
        return [int(j) for j in np.flatnonzero(near.any(axis=0) & self.free)]

    def violation(self, X: np.ndarray) -> tuple[float, float]:
        """(``max |equality residual|``, max inequality violation incl. bounds), in the terms' units."""
        eq = [np.abs(t.fun(X)).max() for t in self._constraints() if t.kind == "eq"]
        ineq = [np.maximum(-t.fun(X), 0.0).max() for t in self._constraints() if t.kind == "ineq"]
        if self.bounds is not None:
            ineq.append(float(np.maximum(np.maximum(self.bounds[0] - X, X - self.bounds[1]), 0).max()))
        return float(max(eq, default=0.0)), float(max(ineq, default=0.0))

    def initial_states(self) -> np.ndarray:
        """The gp_multistep mean rollout (eq. 4), fixed coordinates held, clipped into the bounds: (D, d)."""
        X, _ = self.dynamics.rollout(self.past, self.horizon)
        X[:, ~self.free] = self.ref[~self.free]
        if self.bounds is not None:
            X = np.clip(X, *self.bounds)
        return X

    def unreachable(self) -> str | None:
        if self.goal is None:
            return None
        return self.goal.unreachable(self.ref, self.reach_margin, self.free)


@dataclass
class TrajOptResult:
    """What :func:`solve` returns. ``success`` is False whenever the constraints are violated beyond the
    tolerance (``message`` says why); ``states`` is then the best the solver found (or the initialisation)."""

    states: np.ndarray
    success: bool
    message: str
    n_iter: int
    n_fev: int
    n_jev: int
    cost: float
    initial_cost: float
    cost_terms: dict[str, float]
    initial_states: np.ndarray
    constraint_violation: dict[str, float]
    time_s: float
    gp_time_s: float
    constraint_time_s: float
    solver_time_s: float
    scipy_message: str = ""


def _violation_dict(problem: TrajOptProblem, X: np.ndarray) -> dict[str, float]:
    eq, ineq = problem.violation(X)
    return {"equality": eq, "inequality": ineq, "max": max(eq, ineq)}


def solve(
    problem: TrajOptProblem,
    x0: np.ndarray | None = None,
    max_iter: int = 200,
    tol: float = 1e-6,
    constraint_tol: float = 1e-6,
    analytic: bool = True,
    limit_margin: float = 0.1,
) -> TrajOptResult:
    """Minimise eq. (5) subject to the problem's constraints with scipy's SLSQP.

    Args:
        problem: the :class:`TrajOptProblem`.
        x0: initial states (D, d); default the gp_multistep rollout (:meth:`TrajOptProblem.initial_states`).
        max_iter: SLSQP iterations.
        tol: SLSQP's ``ftol`` (cost is dimensionless with the default metric).
        constraint_tol: largest accepted constraint violation (metres, state units) for success.
        analytic: analytic gradients and constraint Jacobians; False lets SLSQP use finite differences
            (for the speed benchmark).
        limit_margin: coordinates of the initialisation closer than this (state units: rad, m) to a bound
            get their limits as constraints from the start; others join if the solution passes a bound.

    BLAS runs single-threaded inside the solve: SLSQP makes thousands of small matrix calls, and a second
    BLAS thread spinning on each made ``humanpred demo`` 6x slower here (247 s vs 40 s on 2 cores).
    """
    with threadpool_limits(limits=1, user_api="blas"):
        return _solve(problem, x0, max_iter, tol, constraint_tol, analytic, limit_margin)


def _solve(
    problem: TrajOptProblem,
    x0: np.ndarray | None,
    max_iter: int,
    tol: float,
    constraint_tol: float,
    analytic: bool,
    limit_margin: float,
) -> TrajOptResult:
    t_start = time.perf_counter()
    for k in problem.counters:
        problem.counters[k] = 0 if k.startswith("n_") else 0.0
    problem._cache = None
    X0 = problem.initial_states() if x0 is None else np.asarray(x0, dtype=np.float64).copy()
    if X0.shape != (problem.horizon, problem.dim) or not np.all(np.isfinite(X0)):
        raise InputError(f"x0 must be finite ({problem.horizon}, {problem.dim}), got {X0.shape}")
    X0[:, ~problem.free] = problem.ref[~problem.free]
    if problem.bounds is not None:
        X0 = np.clip(X0, *problem.bounds)
    initial_cost = problem.cost(X0)

    def finish(X: np.ndarray, ok: bool, msg: str, n_iter: int, scipy_msg: str = "") -> TrajOptResult:
        viol = _violation_dict(problem, X)
        if ok and viol["max"] > constraint_tol:
            ok, msg = False, f"constraint violated by {viol['max']:.3g} > tolerance {constraint_tol:g}"
        terms = problem.cost_terms(X)
        c = problem.counters
        total = time.perf_counter() - t_start
        return TrajOptResult(
            states=X, success=ok, message=msg, n_iter=n_iter, n_fev=int(c["n_fev"]), n_jev=int(c["n_jev"]),
            cost=float(sum(terms.values())), initial_cost=initial_cost, cost_terms=terms, initial_states=X0,
            constraint_violation=viol, time_s=total, gp_time_s=c["gp_time_s"],
            constraint_time_s=c["constraint_time_s"],
            solver_time_s=total - c["gp_time_s"] - c["constraint_time_s"], scipy_message=scipy_msg,
        )

    reason = problem.unreachable()
    if reason is not None:
        return finish(X0, False, reason, 0)
    # joint limits: linear inequalities for the coordinates that come near a bound; a coordinate that
    # ends up beyond its bound joins them and SLSQP runs again from where it stopped
    limit_joints = problem.near_limits(X0, limit_margin)
    z = problem.variables(X0)
    n_iter, res = 0, None
    for _ in range(3):
        fun, jac = (problem.fun, problem.grad) if analytic else (problem.fun, None)
        res = minimize(
            fun, z, jac=jac, method="SLSQP", constraints=problem.scipy_constraints(analytic, limit_joints),
            options={"maxiter": max(int(max_iter) - n_iter, 1), "ftol": tol},
        )
        n_iter += int(res.nit)
        if not np.all(np.isfinite(res.x)):
            break
        z = res.x
        beyond = [j for j in problem.near_limits(problem.states(z), -constraint_tol) if j not in limit_joints]
        if not beyond or n_iter >= max_iter:
            break
        limit_joints = sorted(set(limit_joints) | set(beyond))
    assert res is not None
    X = problem.states(z)
    ok = bool(res.success) and bool(np.all(np.isfinite(res.x)))
    msg = "converged" if ok else f"SLSQP did not converge: {res.message}"
    return finish(X, ok, msg, n_iter, str(res.message))


def blend_to_goal(problem: TrajOptProblem, X: np.ndarray, iterations: int = 50) -> np.ndarray:
    """A feasible trajectory near X: X plus a linear ramp (k + 1) / D of the correction that moves the last
    state onto the goal (state space: the goal coordinates; task space: damped least-squares IK on the free
    joints). A baseline for "the optimum costs less than a feasible initialisation"."""
    X = np.array(X, dtype=np.float64)
    goal = problem.goal
    if goal is None:
        return X
    last = X[-1].copy()
    if isinstance(goal, StateGoal):
        last[goal._i] = goal.target
    else:
        free = problem.free
        for _ in range(iterations):
            err = goal.target - goal.model.frame_position(goal.frame, last)
            if np.linalg.norm(err) < 1e-12:
                break
            J = goal.model.frame_jacobian(goal.frame, last)[:, free]
            last[free] += J.T @ np.linalg.solve(J @ J.T + 1e-10 * np.eye(3), err)
            if problem.bounds is not None:
                last = np.clip(last, *problem.bounds)
    ramp = (np.arange(1, problem.horizon + 1) / problem.horizon)[:, None]
    return X + ramp * (last - X[-1])
