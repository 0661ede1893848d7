"""Eq. (5) as an immutable problem: the cost of the GP rollout's refinement, its terms and constraints.

Cost over the decision states X = (s_{t+1}, ..., s_{t+D}):

    V(X) = sum_{k=0}^{D-1} ||(s_{t+k+1} - m(w_k)) / u||^2 + gamma * v(w_k)   (+ extra terms, + rho ||z - z0||^2)

where w_k is the window of the T states before s_{t+k+1} (observed past and decision states mixed), m and v
the GP dynamics' mean and latent variance (eq. 2, 3). **Metric**: with ``metric="normalized"`` (default) the
residual is divided per dimension by u = ``dynamics.out_scale_``, the SD of the GP's training outputs (of the
one-step change for the relative representation, of the state for the absolute one): the mean term is then
in the GP's normalised output units like the variance (also dimensionless, eq. 3), and joint angles and
metres mix without an arbitrary exchange rate. ``metric="state"`` uses u = 1 (plain state units).

The mean and the variance are :class:`~humanpred.trajopt.terms.dynamics.GPMean` and
:class:`~humanpred.trajopt.terms.dynamics.GPVariance`, cost terms like the jerk: the problem composes them with
the extra terms. Their gradient (the mean's vector-Jacobian product, through the representation and the
normalisation) is scattered onto the up to T states each window contains; all D windows go to the dynamics in
one batched call per evaluation. :meth:`TrajOptProblem.gauss_newton` gives the same gradient (from the full
Jacobian) with the Gauss-Newton curvature blocks of the mean residuals (each touches T + 1 consecutive
states), which the SQP solver assembles into a block-banded Hessian.

Decision coordinates: coordinates that are constant in the GP's training data (output SD below
``CONSTANT_SD``, e.g. the pelvis of the synthetic reaches) and, whenever a term uses the human model, the
segment-length joints are held at the last observed value. The solvers see the others scaled by u and
centred on the last observed state. Joint limits are bounds when a model is involved.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from humanpred._validation import check_finite
from humanpred.errors import InputError, NotFittedError
from humanpred.trajopt.checks import METRICS, check_differentiable, check_gamma, check_metric
from humanpred.trajopt.result import PhaseClock
from humanpred.trajopt.terms.base import (
    ConstraintTerm,
    CoordinateBlocks,
    CostTerm,
    CurvatureBlocks,
    EqualityConstraint,
    InequalityConstraint,
)
from humanpred.trajopt.terms.dynamics import (
    DynamicsTerm,
    GPMean,
    GPVariance,
    dynamics_curvature,
    dynamics_value_and_grad,
    windows_of,
)
from humanpred.trajopt.terms.goals import REACH_MARGIN_M, GoalConstraint

if TYPE_CHECKING:
    from humanpred.dynamics.base import DifferentiableDynamics
    from humanpred.kinematics.model import HumanModel

__all__ = ["TrajOptProblem", "DEFAULT_GAMMA", "METRICS", "DEFAULT_REGULARIZATION", "CONSTANT_SD"]

#: Default variance weight gamma of eq. (5): a weak preference for windows the GP knows, small beside the mean
#: term (normalised units), so that the errors hardly depend on it while larger weights cost solver iterations.
DEFAULT_GAMMA = 0.1
#: Weight of the weak pull of the scaled increments towards the rollout's (see TrajOptProblem).
DEFAULT_REGULARIZATION = 1e-3
#: A coordinate whose GP training outputs vary less than this (state units) is held fixed.
CONSTANT_SD = 1e-6

_NO_CLOCK = PhaseClock()  # for calls from outside a solve (timings discarded)


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class TrajOptProblem:
    """Eq. (5) as data; immutable once built (solvers keep their caches and clocks to themselves).

    Args:
        dynamics: a fitted :class:`~humanpred.dynamics.base.DifferentiableDynamics` (GPDynamics).
        past: (T', d) observed states, T' >= T (the last T are kept, as a read-only (T, d) array).
        horizon: D >= 1, the number of predicted states.
        gamma: weight of the variance term (>= 0).
        goal: a :class:`GoalConstraint` (:class:`StateGoal`, :class:`WristGoal`) or None (unconstrained).
        terms: extra :class:`CostTerm` / :class:`ConstraintTerm` objects, e.g. ``Jerk(weight)``,
            ``SphereObstacles(...)``.
        bounds: (lower (d,), upper (d,)) in state units, or None: the model's joint limits when a term uses
            the human model, otherwise unbounded. Kept as given; :attr:`lower` / :attr:`upper` hold the
            resolved ones (-inf / inf when unbounded).
        fixed: extra coordinates (indices) held at the last observed value.
        metric: ``"normalized"`` (default) or ``"state"``, see the module docstring.
        reach_margin: metres the shoulder may add to the arm length in the up-front reach check.
        regularization: rho of an extra cost rho * ||z - z_rollout||^2 on the scaled increments z (each
            step's change in units of the GP's output SD) towards the gp_multistep rollout's. Eq. (5) is
            nearly flat along directions the GP dynamics continue (e.g. any constant velocity for the
            absolute representation), which makes the quadratic subproblems singular and the steps
            explode; a small rho (default 1e-3: a one-SD change per step costs 1e-3) keeps them well posed.
            Its minimum is the rollout, so with gamma = 0 and no constraint the optimum is still the rollout.

    Derived attributes (read-only): ``T``, ``dim``, ``window`` (T, d), ``free`` (d,) bool, ``scale`` (d,),
    ``ref`` (d,) the last observed state, ``model``, ``lower``, ``upper``, ``rollout`` (D, d),
    ``dynamics_terms`` (:class:`GPMean`, :class:`GPVariance` of ``gamma``).
    """

    dynamics: DifferentiableDynamics
    past: np.ndarray
    horizon: int
    gamma: float = DEFAULT_GAMMA
    goal: GoalConstraint | None = None
    terms: Sequence[CostTerm | ConstraintTerm] = ()
    bounds: tuple[np.ndarray, np.ndarray] | None = None
    fixed: Sequence[int] = ()
    metric: str = "normalized"
    reach_margin: float = REACH_MARGIN_M
    regularization: float = DEFAULT_REGULARIZATION
    T: int = field(init=False)
    dim: int = field(init=False)
    window: np.ndarray = field(init=False, repr=False)
    free: np.ndarray = field(init=False, repr=False)
    scale: np.ndarray = field(init=False, repr=False)
    ref: np.ndarray = field(init=False, repr=False)
    model: HumanModel | None = field(init=False, repr=False)
    lower: np.ndarray = field(init=False, repr=False)
    upper: np.ndarray = field(init=False, repr=False)
    rollout: np.ndarray = field(init=False, repr=False)
    dynamics_terms: tuple[DynamicsTerm, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        put = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731  (frozen: derived fields, once)
        dyn = self.dynamics
        check_differentiable(dyn)
        if not dyn.is_fitted:
            raise NotFittedError("the dynamics are not fitted; call fit(trajectories) first")
        T, d = int(dyn.history), int(dyn.dim_)
        want = f"(T', {d}) with T' >= {T}"
        past = check_finite("past", self.past, shape=(None, d), hint=want)
        if past.shape[0] < T:
            raise InputError(f"past has shape {past.shape}; expected {want}")
        if int(self.horizon) != self.horizon or self.horizon < 1:
            raise InputError(f"horizon must be a positive integer, got {self.horizon!r}")
        put("gamma", check_gamma(self.gamma))
        check_metric(self.metric)
        if not (np.isfinite(self.regularization) and self.regularization >= 0):
            raise InputError(f"regularization must be finite and >= 0, got {self.regularization}")
        if self.goal is not None and not isinstance(self.goal, GoalConstraint):
            raise InputError(f"goal must be a StateGoal or WristGoal, got {self.goal!r}")
        for t in self.terms:
            if not isinstance(t, CostTerm | ConstraintTerm):
                raise InputError(f"unknown term {t!r}: expected a CostTerm or ConstraintTerm (Jerk, SphereObstacles)")
        put("T", T)
        put("dim", d)
        put("horizon", int(self.horizon))
        put("terms", tuple(self.terms))
        put("dynamics_terms", (GPMean(dyn), GPVariance(dyn, self.gamma)))
        put("window", _readonly(past[-T:]))
        for t in self.constraints():
            t.validate(d)
        put("scale", _readonly(dyn.out_scale_ if self.metric == "normalized" else np.ones(d)))
        # fixed coordinates: constant in the training data, the segment lengths with a model, given ones
        fixed = np.minimum(np.asarray(dyn.out_scale_), np.asarray(dyn.in_scale_)) < CONSTANT_SD
        if self.goal is not None:
            fixed[self.goal.constrained_coords(d)] = False
        model = next((t.model for t in (self.goal, *self.terms) if t is not None and t.model is not None), None)
        put("model", model)
        if model is not None:
            fixed[model.length_indices] = True
        fixed[np.asarray(list(self.fixed), dtype=int)] = True
        fixed.flags.writeable = False
        put("free", ~fixed)
        self.free.flags.writeable = False
        lo, hi = np.full(d, -np.inf), np.full(d, np.inf)
        if self.bounds is not None:
            lo, hi = (np.broadcast_to(np.asarray(b, float), (d,)).copy() for b in self.bounds)
            if np.any(lo > hi):
                raise InputError("bounds: lower > upper")
        elif model is not None:
            lo, hi = model.lower.copy(), model.upper.copy()
        put("lower", _readonly(lo))
        put("upper", _readonly(hi))
        put("ref", _readonly(self.window[-1]))
        put("rollout", _readonly(self._bounded_rollout()))

    def _bounded_rollout(self) -> np.ndarray:
        """The gp_multistep mean rollout (eq. 4) with every predicted state put into the bounds (fixed
        coordinates held) before it enters the next window: (D, d). Within the bounds it is the plain
        rollout; where the GP's extrapolation leaves the joint limits (it does at D = 120), clipping each
        state keeps the later windows consistent, so eq. (5) starts small instead of at 1e5."""
        return self.rollout_with_residuals(np.zeros((0, self.dim)))

    def rollout_with_residuals(self, residuals: np.ndarray) -> np.ndarray:
        """States (D, d) of the bounded rollout of :meth:`_bounded_rollout` with ``residuals`` (k <= D, d) added
        to the first k means: x_j = clip(m(w_j) + residuals[j]), the rest the plain bounded mean. The start of
        a re-plan (:func:`humanpred.trajopt.warm.shifted_states`): the last solution's residuals, shifted."""
        E = np.asarray(residuals, dtype=np.float64)[: self.horizon]
        S = np.vstack([self.window, np.zeros((self.horizon, self.dim))])
        fixed = ~self.free
        for k in range(self.horizon):
            mean = self.dynamics.predict_next_mean(S[None, k : k + self.T])
            x = np.clip(mean[0] + E[k] if k < E.shape[0] else mean[0], self.lower, self.upper)
            x[fixed] = self.ref[fixed]
            S[self.T + k] = x
        return S[self.T :]

    # ---- structure -------------------------------------------------------------------------------------
    @property
    def past_window(self) -> np.ndarray:
        return self.window

    @property
    def bounded(self) -> bool:
        return bool(np.any(np.isfinite(self.lower[self.free]) | np.isfinite(self.upper[self.free])))

    @property
    def n_free(self) -> int:
        return int(self.free.sum())

    def cost_terms_extra(self) -> list[CostTerm]:
        return [t for t in self.terms if isinstance(t, CostTerm)]

    def constraints(self) -> list[ConstraintTerm]:
        """The goal (if any) and the constraint terms."""
        return ([self.goal] if self.goal is not None else []) + [t for t in self.terms if isinstance(t, ConstraintTerm)]

    def equalities(self) -> list[ConstraintTerm]:
        return [t for t in self.constraints() if isinstance(t, EqualityConstraint)]

    def inequalities(self) -> list[ConstraintTerm]:
        return [t for t in self.constraints() if isinstance(t, InequalityConstraint)]

    # ---- scaled states (the SQP's variables): Y = (X[:, free] - ref) / u --------------------------------
    def to_scaled(self, X: np.ndarray) -> np.ndarray:
        """States (D, d) -> scaled free states Y (D, nf)."""
        f = self.free
        return (np.asarray(X, dtype=np.float64)[:, f] - self.ref[f]) / self.scale[f]

    def from_scaled(self, Y: np.ndarray) -> np.ndarray:
        """Scaled free states Y (D, nf) -> states (D, d) (fixed coordinates at the last observed value)."""
        X = np.repeat(self.ref[None], self.horizon, axis=0)
        X[:, self.free] += np.asarray(Y).reshape(self.horizon, -1) * self.scale[self.free]
        return X

    def initial_states(self) -> np.ndarray:
        """The gp_multistep mean rollout (eq. 4), fixed coordinates held, each state clipped into the bounds
        before it enters the next window (see :meth:`_bounded_rollout`): (D, d)."""
        return self.rollout.copy()

    # ---- cost, eq. (5) -----------------------------------------------------------------------------
    def _sequence(self, X: np.ndarray) -> np.ndarray:
        return np.vstack([self.window, X])  # (T + D, d): the windows w_k = S[k : k + T] predict S[T + k] = X[k]

    def _regularization(self, X: np.ndarray) -> tuple[float, np.ndarray]:
        """rho * ||z - z_rollout||^2 and its gradient w.r.t. X (D, d); z_k = Y_k - Y_{k-1}, Y_{-1} = 0."""
        dY = np.diff(np.vstack([np.zeros((1, self.n_free)), self.to_scaled(X) - self.to_scaled(self.rollout)]), axis=0)
        a = 2.0 * self.regularization * dY
        gY = a - np.vstack([a[1:], np.zeros((1, a.shape[1]))])
        G = np.zeros_like(X)
        G[:, self.free] = gY / self.scale[self.free]
        return float(self.regularization * np.sum(dY * dY)), G

    def cost_terms(self, X: np.ndarray, clock: PhaseClock = _NO_CLOCK) -> dict[str, float]:
        """{"mean", "variance", extra term names..., "regularization"} of states X (D, d); one GP call."""
        X = np.asarray(X, dtype=np.float64)
        S = self._sequence(X)
        with clock.phase("gp"):
            mean, var = self.dynamics.predict_next(windows_of(S, self.T))
        clock.n_fev += 1
        out = {t.name: t.value(X, mean, var, self.scale) for t in self.dynamics_terms}
        for t in self.cost_terms_extra():
            out[t.name] = out.get(t.name, 0.0) + t.value_and_grad(S, self.T, self.scale)[0]
        if self.regularization > 0:
            out["regularization"] = self._regularization(X)[0]
        return out

    def cost(self, X: np.ndarray, clock: PhaseClock = _NO_CLOCK) -> float:
        return float(sum(self.cost_terms(X, clock).values()))

    def cost_and_grad(self, X: np.ndarray, clock: PhaseClock = _NO_CLOCK) -> tuple[float, np.ndarray]:
        """V(X) and dV/dX (D, d) in state units (analytic, through every window a state appears in)."""
        val, G, _ = self.cost_grad_variance(X, clock)
        return val, G

    def cost_grad_variance(self, X: np.ndarray, clock: PhaseClock = _NO_CLOCK) -> tuple[float, np.ndarray, np.ndarray]:
        """:meth:`cost_and_grad` and the GP variances of the D windows (D,) it predicted with (normalised units),
        which :meth:`curvature_blocks` takes."""
        val, G, _, var = self._evaluate(np.asarray(X, dtype=np.float64), clock, curvature=False)
        return val, G, var

    def gauss_newton(self, X: np.ndarray, clock: PhaseClock = _NO_CLOCK, variance_curvature: float = 0.0
                     ) -> tuple[float, np.ndarray, list[CurvatureBlocks | CoordinateBlocks]]:
        """V(X), dV/dX (D, d) and PSD curvature blocks (of S rows): the mean residuals' Gauss-Newton blocks
        (each over T + 1 states), the regularization's (exact), and the extra cost terms'. The variance term
        adds ``variance_curvature`` times its dynamics' PSD curvature model
        (:meth:`humanpred.dynamics.GPDynamics.variance_curvature`; its exact curvature is not PSD in general).
        The GP mean's Jacobian is exact (float64) here."""
        val, G, blocks, _ = self._evaluate(np.asarray(X, dtype=np.float64), clock, True, variance_curvature)
        return val, G, blocks

    def curvature_blocks(self, X: np.ndarray, var: np.ndarray, clock: PhaseClock = _NO_CLOCK,
                         variance_curvature: float = 0.0) -> list[CurvatureBlocks | CoordinateBlocks]:
        """The curvature blocks of :meth:`gauss_newton` alone, for a solver that has the cost and gradient at X
        already (:meth:`cost_grad_variance`, whose variances ``var`` (D,) it takes). The GP mean's Jacobian comes
        from the dynamics' ``predict_next_mean_jacobian`` (a float32 product where the GP's weights keep its
        rounding <= 1e-4 relative: a model needs no more, and the gradient stays exact)."""
        S = self._sequence(np.asarray(X, dtype=np.float64))
        with clock.phase("gp"):
            dmean = self.dynamics.predict_next_mean_jacobian(windows_of(S, self.T))[1]
        clock.n_jev += 1
        return self._blocks(S, dmean, var, variance_curvature)

    def _evaluate(self, X: np.ndarray, clock: PhaseClock, curvature: bool, variance_curvature: float = 0.0
                  ) -> tuple[float, np.ndarray, list[CurvatureBlocks | CoordinateBlocks], np.ndarray]:
        S = self._sequence(X)
        T = self.T
        with clock.phase("gp"):
            val, gS, var, dmean = dynamics_value_and_grad(self.dynamics_terms, self.dynamics, S, T, self.scale,
                                                          jacobian=curvature)
        clock.n_jev += 1
        for term in self.cost_terms_extra():
            v, g = term.value_and_grad(S, T, self.scale)
            val += v
            gS += g
        G = gS[T:]
        if self.regularization > 0:
            v, g = self._regularization(X)
            val += v
            G = G + g
        blocks = self._blocks(S, dmean, var, variance_curvature) if dmean is not None else []
        return val, G, blocks, var

    def _blocks(self, S: np.ndarray, dmean: np.ndarray, var: np.ndarray, variance_curvature: float
                ) -> list[CurvatureBlocks | CoordinateBlocks]:
        """The curvature blocks of states S (T + D, d) from the GP mean's Jacobian dmean (D, d, T, d) and the
        variances var (D,) of its D windows (see :meth:`gauss_newton`)."""
        T, D, d = self.T, self.horizon, self.dim
        blocks = dynamics_curvature(self.dynamics_terms, dmean, var, T, self.scale, variance_curvature)
        for term in self.cost_terms_extra():
            c = term.curvature(S, T, self.scale)
            if c is not None:
                blocks.append(c)
        if self.regularization > 0:  # residual k = sqrt(rho) (Y_k - Y_{k-1} - z0_k) over S[T + k - 1 : T + k + 1]
            Jr = np.zeros((D, d, 2, d))
            u = np.where(self.free, np.sqrt(self.regularization) / self.scale, 0.0)
            Jr[:, np.arange(d), 1, np.arange(d)] = u
            Jr[:, np.arange(d), 0, np.arange(d)] = -u
            blocks.append(CurvatureBlocks(np.arange(T - 1, T - 1 + D), Jr))
        return blocks

    # ---- constraints -----------------------------------------------------------------------------------
    def residuals(self, X: np.ndarray, terms: Sequence[ConstraintTerm], clock: PhaseClock = _NO_CLOCK) -> np.ndarray:
        with clock.phase("kinematics"):
            clock.n_cev += 1
            return np.concatenate([t.residual(X) for t in terms]) if terms else np.zeros(0)

    def jacobians(self, X: np.ndarray, terms: Sequence[ConstraintTerm], clock: PhaseClock = _NO_CLOCK) -> np.ndarray:
        """(m, D, d) stacked Jacobians of ``terms``."""
        with clock.phase("kinematics"):
            clock.n_cev += 1
            if not terms:
                return np.zeros((0, self.horizon, self.dim))
            return np.concatenate([t.jacobian(X) for t in terms], axis=0)

    def violation(self, X: np.ndarray) -> tuple[float, float]:
        """(max ``|equality residual|``, max inequality violation incl. bounds), in the terms' units."""
        eq = [np.abs(t.residual(X)).max() for t in self.equalities()]
        ineq = [np.maximum(-t.residual(X), 0.0).max() for t in self.inequalities()]
        with np.errstate(invalid="ignore"):
            ineq.append(float(np.maximum(np.maximum(self.lower - X, X - self.upper), 0).max()))
        return float(max(eq, default=0.0)), float(max(ineq, default=0.0))

    def near_limits(self, X: np.ndarray, margin: float) -> list[int]:
        """Free coordinates of X (D, d) within ``margin`` (state units) of a bound, or beyond it."""
        near = (X - self.lower < margin) | (self.upper - X < margin)
        return [int(j) for j in np.flatnonzero(near.any(axis=0) & self.free)]

    def unreachable(self) -> str | None:
        """Why the goal cannot be met (the goal's up-front reach check), or None. The check is made from the
        last observed state and, where that refuses, from the last state of the GP rollout: the dynamics
        carry the body (the shoulder) towards the goal within the horizon."""
        if self.goal is None:
            return None
        reason = self.goal.unreachable(self.ref, self.reach_margin, self.free)
        if reason is not None and self.goal.unreachable(self.rollout[-1], self.reach_margin, self.free) is None:
            return None
        return reason
