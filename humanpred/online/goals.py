"""Which of K candidate goals is the person reaching for: Dragan & Srinivasa's goal posterior over eq. (5).

Posterior (Dragan & Srinivasa, "Generating legible motion", RSS 2013, eq. 4), for a trajectory observed from
the reach onset S to the current window Q:

    P(g | xi_S->Q)  proportional to  P(g) exp(-(C(xi_S->Q) + V_g(Q)) / tau) / exp(-V_g(S) / tau)

- V_g(X) is the optimal cost of the paper's eq. (5) (GP mean residuals + gamma * GP variance) over a horizon
  of ``horizon`` steps from the window X, with the goal constraint on the last predicted state
  (StateGoal for wrist/arm, the wrist by FK for joint angles: the terms of :mod:`humanpred.trajopt`).
- C(xi_S->Q) is eq. (5)'s cost of the observed part: the same for every goal, so it cancels in the
  normalisation; it is computed and reported all the same (:func:`observed_cost`).
- tau (dimensionless, the cost is in the GP's normalised units) is calibrated on training reaches by
  maximising the mean log posterior of the true goal (:func:`calibrate_tau`, benchmarks/goal_inference.py).

Two ways to get V_g (``method``):

- ``"linearized"`` (default): one Gauss-Newton step of eq. (5) from the gp_multistep rollout. The GP mean is
  linearised around the rollout (one batched GP call with gradients), the goal constraint too (for joint
  angles the FK Jacobian at the rollout's last state), and the equality-constrained quadratic programme is
  solved in closed form. The quadratic part is shared by all goals: one Cholesky factor, then a 3 x 3
  Schur complement per goal, so K goals cost hardly more than one. Exact for linear dynamics; joint limits
  are not enforced here. The trajectory of each goal comes with it.
- ``"trajopt"``: the full solve of :func:`humanpred.trajopt.solve` (its default solver) for each goal, warm-started from
  the previous refresh's solve for that goal by :func:`humanpred.trajopt.warm_start` (the solution shifted by the
  grid frames since, its tail from the GP rollout, the SQP's memory kept; far slower than ``"linearized"``:
  benchmarks/goal_inference.py compares them).

Baselines: :func:`nearest_goal` (the goal nearest the wrist) and :func:`velocity_ray_goal` (the goal nearest
the ray from the wrist along its velocity).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.linalg import cho_factor, cho_solve
from scipy.special import logsumexp

from humanpred._validation import as_float_array, check_finite_vector
from humanpred.dynamics.base import goal_informed
from humanpred.dynamics.presets import HORIZON
from humanpred.errors import InputError, UnknownNameError
from humanpred.representation import check_representation, default_model
from humanpred.trajopt import (
    DEFAULT_GAMMA,
    DEFAULT_REGULARIZATION,
    SQP,
    TrajOptProblem,
    TrajOptResult,
    WristGoal,
    solve,
    state_goal,
    warm_start,
)
from humanpred.trajopt.terms.dynamics import windows_of

METHODS = ("linearized", "trajopt")
#: Default temperature, calibrated on the training reaches of the synthetic-reaches data (joint angles,
#: horizon 30; benchmarks/goal_inference.py prints the calibrated value for each data set).
DEFAULT_TAU = 1.0
#: Default horizon of V_g in steps (0.25 s at 120 Hz, the paper's D).
DEFAULT_GOAL_HORIZON = HORIZON


def check_goals(goals: Any, what: str = "goals") -> np.ndarray:
    """Goals as a finite (K, 3) array (metres)."""
    g = as_float_array(what, goals, hint="(K, 3) positions in metres")
    if g.ndim == 1 and g.size == 3:
        g = g[None]
    if g.ndim != 2 or g.shape[1] != 3 or len(g) == 0:
        raise InputError(f"{what} have shape {g.shape}; expected (K, 3) positions, K >= 1")
    return g


def check_prior(prior: Any, k: int) -> np.ndarray:
    """A prior over k goals: None (uniform) or k non-negative weights, normalised."""
    if prior is None:
        return np.full(k, 1.0 / k)
    p = check_finite_vector("goal_prior", prior)
    if p.size != k or np.any(p < 0) or p.sum() <= 0:
        raise InputError(f"goal_prior must be {k} non-negative numbers with a positive sum, got {prior!r}")
    return p / p.sum()


def distractor_goals(goal: np.ndarray, n: int, rng: np.random.Generator, min_m: float = 0.2,
                     max_m: float = 0.4) -> np.ndarray:
    """The true goal (3,) plus n distractors min_m..max_m metres from it in uniformly random directions:
    (n + 1, 3), the true goal first (the benchmark's protocol)."""
    d = rng.normal(size=(int(n), 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.vstack([goal, np.asarray(goal)[None] + d * rng.uniform(min_m, max_m, (int(n), 1))])


def nearest_goal(wrist: np.ndarray, goals: np.ndarray) -> int:
    """Baseline: index of the goal nearest the wrist (3,)."""
    return int(np.argmin(np.linalg.norm(goals - np.asarray(wrist)[None], axis=1)))


def velocity_ray_goal(wrist: np.ndarray, velocity: np.ndarray, goals: np.ndarray) -> int:
    """Baseline: index of the goal nearest the ray wrist + s * velocity, s >= 0 (the nearest goal when the
    wrist is still)."""
    v = np.asarray(velocity, float)
    n = np.linalg.norm(v)
    if not np.isfinite(n) or n < 1e-9:
        return nearest_goal(wrist, goals)
    u = v / n
    rel = goals - np.asarray(wrist)[None]
    s = np.maximum(rel @ u, 0.0)
    return int(np.argmin(np.linalg.norm(rel - s[:, None] * u[None], axis=1)))


def posterior(v_q: np.ndarray, v_s: np.ndarray, prior: np.ndarray, tau: float, c_sq: float = 0.0) -> np.ndarray:
    """Dragan & Srinivasa's posterior (K,) from V_g(Q) (K,), V_g(S) (K,), the prior (K,) and tau."""
    if not tau > 0:
        raise InputError(f"tau must be > 0, got {tau}")
    with np.errstate(divide="ignore"):
        logp = np.log(prior) - (c_sq + np.asarray(v_q)) / tau + np.asarray(v_s) / tau
    logp = np.where(np.isfinite(logp), logp, -np.inf)
    if not np.isfinite(logp).any():
        return prior.copy()
    return np.exp(logp - logsumexp(logp))


def calibrate_tau(delta_costs: Sequence[np.ndarray], true_index: Sequence[int],
                  taus: np.ndarray | None = None) -> tuple[float, np.ndarray, np.ndarray]:
    """The tau that maximises the mean log posterior of the true goal (uniform prior).

    Args:
        delta_costs: per case, V_g(Q) - V_g(S) for its K goals (K,).
        true_index: per case, the index of the true goal.
        taus: the grid searched (default 10^-2 .. 10^3, 61 values).

    Returns:
        (best tau, taus, mean log posterior of the true goal per tau).
    """
    taus = np.logspace(-2, 3, 61) if taus is None else np.asarray(taus, float)
    if len(delta_costs) == 0:
        raise InputError("calibrate_tau needs at least one case")
    score = np.zeros(len(taus))
    for dv, i in zip(delta_costs, true_index, strict=True):
        lp = -np.asarray(dv, float)[None, :] / taus[:, None]  # (n_tau, K)
        score += lp[:, i] - logsumexp(lp, axis=1)
    score /= len(delta_costs)
    return float(taus[int(np.argmax(score))]), taus, score


def observed_cost(dynamics: Any, states: np.ndarray, gamma: float = DEFAULT_GAMMA) -> float:
    """C(xi_S->Q): eq. (5)'s cost of observed states (n, d), n > T, in normalised units."""
    T = int(dynamics.history)
    s = np.asarray(states, float)
    if len(s) <= T:
        return 0.0
    mean, var = dynamics.predict_next(windows_of(s, T))
    r = (s[T:] - mean) / np.asarray(dynamics.out_scale_)
    return float(np.sum(r * r) + gamma * var.sum())


class GoalCosts:
    """V_g(X) of eq. (5) for K goals from one window X (see the module docstring).

    Args:
        dynamics: a fitted DifferentiableDynamics (GPDynamics).
        representation: ``wrist``, ``arm`` or ``joint_angles`` (the goal is the wrist).
        horizon: steps of the eq. (5) problem towards each goal.
        gamma: variance weight of eq. (5).
        method: ``"linearized"`` or ``"trajopt"``.
        regularization: rho of :class:`~humanpred.trajopt.TrajOptProblem` (the pull of the scaled
            increments towards the rollout's, which keeps the problem well posed).
        model: HumanModel for joint angles (default the bundled one).
        max_iter: solver iterations per goal for ``"trajopt"``.
    """

    def __init__(self, dynamics: Any, representation: str, horizon: int = DEFAULT_GOAL_HORIZON,
                 gamma: float = DEFAULT_GAMMA, method: str = "linearized",
                 regularization: float = DEFAULT_REGULARIZATION, model: Any = None, max_iter: int = 50) -> None:
        self.representation = check_representation(representation)
        if representation == "state":
            raise InputError("goal inference needs a wrist, arm or joint_angles model (the goals are positions)")
        if method not in METHODS:
            raise UnknownNameError("goal-inference method", method, METHODS)
        if int(horizon) < 1:
            raise InputError(f"horizon must be >= 1 step, got {horizon}")
        # eq. (5) towards each goal follows the goal-informed model (a calibrated GP: its full residual)
        self.dynamics, self.horizon, self.gamma = goal_informed(dynamics), int(horizon), float(gamma)
        self.method, self.regularization, self.max_iter = method, float(regularization), int(max_iter)
        self.model = (model or default_model()) if representation == "joint_angles" else None
        self._warm: dict[int, TrajOptResult] = {}  # the last solve towards each goal

    def _goal_term(self, target: np.ndarray) -> Any:
        if self.representation == "joint_angles":
            return WristGoal(target, self.model)
        return state_goal(self.representation, int(self.dynamics.dim_), target)

    def reset(self) -> None:
        self._warm = {}

    def __call__(self, past: np.ndarray, goals: np.ndarray, shift: int = 0) -> dict[str, Any]:
        """V_g for each goal from the window ``past`` (T', d).

        Args:
            past: observed states, the last T used.
            goals: (K, 3) goal positions (reach frame, metres).
            shift: grid frames since the previous call (``"trajopt"`` shifts its warm starts by this).

        Returns:
            {"cost": (K,), "trajectories": (K, H, d), "success": (K,) bool, "time_s": float}
        """
        t0 = time.perf_counter()
        goals = check_goals(goals)
        out = self._linearized(past, goals) if self.method == "linearized" else self._trajopt(past, goals, shift)
        out["time_s"] = time.perf_counter() - t0
        return out

    # ---- one Gauss-Newton step in closed form ------------------------------------------------------
    def _linearized(self, past: np.ndarray, goals: np.ndarray) -> dict[str, Any]:
        dyn, H = self.dynamics, self.horizon
        prob = TrajOptProblem(dyn, past, H, gamma=self.gamma, goal=self._goal_term(goals[0]),
                              regularization=self.regularization)
        T, d = prob.T, prob.dim
        free = np.flatnonzero(prob.free)
        nf = free.size
        u = prob.scale
        X0 = prob.initial_states()  # the rollout (eq. 4), fixed coordinates held
        S = np.vstack([prob.window, X0])
        W = windows_of(S, T)  # (H, T, d)
        mean, var, dmean, dvar = dyn.predict_next_with_gradients(W)
        r0 = ((X0 - mean) / u).ravel()  # ~0: the rollout follows the mean
        # A: d r / d y, y = (X - X0)[:, free] / u[free] (scaled), rows (k, i), columns (j, f)
        A = np.zeros((H, d, H, nf))
        A[np.arange(H), :, np.arange(H), :] = (np.eye(d)[:, free] * u[free][None] / u[:, None])[None]
        g = np.zeros((H, nf))
        for t in range(T):  # window k holds S[k + t], i.e. X[j] with j = k + t - T when j >= 0
            k = np.arange(max(0, T - t), H)
            j = k + t - T
            A[k, :, j, :] -= dmean[k][:, :, t][:, :, free] * u[free][None, None] / u[None, :, None]
            np.add.at(g, j, self.gamma * dvar[k][:, t][:, free] * u[free][None])
        A = A.reshape(H * d, H * nf)
        Dm = np.eye(H) - np.eye(H, k=-1)  # z = increments of y (trajopt's regularised variables)
        Q = A.T @ A + self.regularization * np.kron(Dm.T @ Dm, np.eye(nf))
        c = 2.0 * A.T @ r0 + g.ravel()
        base = float(r0 @ r0 + self.gamma * var.sum())
        term = self._goal_term(goals[0])
        term.validate(d)
        E = (term.jacobian(X0)[:, :, free] * u[free][None, None]).reshape(3, H * nf)
        reached = term.residual(X0) + goals[0]  # where the rollout's wrist ends
        B = goals.T - reached[:, None]  # (3, K): E dy = b per goal
        cf = cho_factor(Q)
        Qi_c = cho_solve(cf, c)
        Qi_E = cho_solve(cf, E.T)  # (n, 3)
        Sc = E @ Qi_E
        mu = np.linalg.solve(Sc, -2.0 * B - (E @ Qi_c)[:, None])  # KKT multipliers (3, K)
        dY = -0.5 * (Qi_c[:, None] + Qi_E @ mu)  # (n, K)
        cost = base + np.einsum("nk,nk->k", dY, Q @ dY) + c @ dY
        trajs = np.repeat(X0[None], len(goals), axis=0)
        trajs[:, :, free] += dY.T.reshape(len(goals), H, nf) * u[free]
        return {"cost": cost, "trajectories": trajs, "success": np.ones(len(goals), bool)}

    # ---- the full eq. (5) solve per goal --------------------------------------------------------------
    def _trajopt(self, past: np.ndarray, goals: np.ndarray, shift: int) -> dict[str, Any]:
        K, H = len(goals), self.horizon
        cost, succ = np.empty(K), np.zeros(K, bool)
        trajs = np.empty((K, H, int(self.dynamics.dim_)))
        for i, goal in enumerate(goals):
            prob = TrajOptProblem(self.dynamics, past, H, gamma=self.gamma, goal=self._goal_term(goal),
                                  regularization=self.regularization)
            last = self._warm.get(i)
            warm = None if last is None else warm_start(prob, last, shift)
            res = solve(prob, SQP(max_iter=self.max_iter), warm=warm)
            cost[i], succ[i], trajs[i] = res.cost, res.success, res.states
            self._warm[i] = res
        return {"cost": cost, "trajectories": trajs, "success": succ}
