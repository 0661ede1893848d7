"""Warm-started re-planning: the start of eq. (5) for a window that follows one already solved.

When the observed window moves on by ``shift`` model steps, the last solution's states s_{t+1..t+D} cover the new
problem's first D - shift predicted steps. The start keeps what the last solution did to the GP rollout rather
than its states: its residuals e_k = s_k - m(w_k) against the GP mean (eq. 4) of the windows before them, moved
``shift`` steps earlier, are added to the new problem's bounded mean rollout (eq. 4 from the new window,
:meth:`TrajOptProblem.rollout_with_residuals`), and the steps beyond the last solution's horizon are the plain
rollout. Moving the states instead puts the observed state where the last solution predicted it and the next
window in conflict: a few millimetres there cost more of eq. (5) than the GP rollout from nothing
(benchmarks/replan_latency.py). The new problem carries the new past, horizon and goal; the start is not moved
onto a changed goal (the SQP's linearised goal does that in its first step). Of the SQP's memory
(:class:`~humanpred.trajopt.result.SQPMemory`) the active bounds are shifted by the same number of steps (the
entries of the steps that left the horizon dropped, the new steps' inactive), and the merit penalty and the
variance curvature's weight are kept; the secant pairs are not (``keep_pairs=False``): the Lagrangian of a
moved window is another function, and its old pairs cost re-plans iterations (benchmarks/replan_latency.py).

    res = solve(problem, SQP(task_tol=1e-3))                       # a cold solve of one window
    nxt = TrajOptProblem(dynamics, past_4_frames_later, 30, goal=WristGoal(goal))
    res = solve(nxt, SQP(task_tol=1e-3), warm=warm_start(nxt, res, shift=1))
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from humanpred.errors import InputError
from humanpred.trajopt.problem import TrajOptProblem
from humanpred.trajopt.result import SQPMemory, TrajOptResult
from humanpred.trajopt.terms.dynamics import windows_of

__all__ = ["WarmStart", "warm_start", "shifted_states", "shift_memory", "last_residuals"]


@dataclass(frozen=True)
class WarmStart:
    """The start of a re-plan: ``states`` (D, d) for :func:`humanpred.trajopt.solve`'s problem, and the SQP
    memory shifted to its steps (None: the SQP starts with an empty memory, as cold)."""

    states: np.ndarray
    memory: SQPMemory | None = None


def _check_shift(shift: int) -> int:
    if isinstance(shift, bool) or int(shift) != shift or shift < 0:
        raise InputError(f"shift must be the model steps (an integer >= 0) the window moved, got {shift!r}")
    return int(shift)


def last_residuals(problem: TrajOptProblem, previous: np.ndarray, shift: int) -> np.ndarray:
    """The residuals e_k = s_k - m(w_k) (D' - shift, d) of the last solution's states previous[shift:] (D', d)
    against the GP mean of the windows before them, for the solve whose window was ``shift`` steps before
    ``problem``'s: the new window begins with that window's last T - shift states."""
    T = problem.T
    S = np.vstack([problem.window[: max(T - shift, 0)], previous[max(shift - T, 0) :]])  # its states from `shift` on
    kept = previous[shift:]
    if kept.shape[0] == 0:
        return np.zeros((0, problem.dim))
    mean = problem.dynamics.predict_next_mean(windows_of(S, T))  # the windows before kept[0], kept[1], ...
    return kept - mean


def shifted_states(problem: TrajOptProblem, previous: np.ndarray, shift: int) -> np.ndarray:
    """The start (D, d) of ``problem`` from the last solution ``previous`` (D', d) of the window ``shift`` model
    steps earlier: the bounded GP rollout from the new window with the last solution's residuals
    (:func:`last_residuals`) added, moved ``shift`` steps earlier (see the module docstring). ``shift=0`` with the
    same window gives ``previous`` back (within the bounds)."""
    prev = np.asarray(previous, dtype=np.float64)
    if prev.ndim != 2 or prev.shape[1] != problem.dim or not np.all(np.isfinite(prev)):
        raise InputError(f"the previous solution must be finite (D', {problem.dim}) states, got shape {prev.shape}")
    shift = _check_shift(shift)
    return problem.rollout_with_residuals(last_residuals(problem, prev, shift)[: problem.horizon])


def _shift_vector(v: np.ndarray, steps: int, n_free: int, horizon: int) -> np.ndarray:
    """A step-major (D' * nf,) vector moved ``steps`` steps earlier and cut or zero-padded to (horizon * nf,)."""
    kept = np.asarray(v)[steps * n_free : (steps + horizon) * n_free]
    return np.concatenate([kept, np.zeros(horizon * n_free - kept.size, dtype=kept.dtype)])


def shift_memory(memory: SQPMemory, shift: int, problem: TrajOptProblem) -> SQPMemory | None:
    """``memory`` moved ``shift`` steps earlier onto ``problem``'s horizon (see the module docstring); None when
    the free coordinates differ (another problem) or nothing overlaps."""
    shift = _check_shift(shift)
    nf, D = problem.n_free, problem.horizon
    if memory.n_free != nf:
        return None
    pairs = []
    for s, y in memory.pairs:
        s2, y2 = _shift_vector(s, shift, nf, D), _shift_vector(y, shift, nf, D)
        if np.any(s2 != 0.0):
            pairs.append((s2, y2))
    lo = hi = None
    if memory.at_lo is not None and memory.at_hi is not None:
        lo, hi = (_shift_vector(a, shift, nf, D).astype(bool) for a in (memory.at_lo, memory.at_hi))
    return SQPMemory(tuple(pairs), lo, hi, memory.mu, memory.variance_curvature, nf)


def warm_start(problem: TrajOptProblem, previous: TrajOptResult | np.ndarray, shift: int,
               keep_memory: bool = True, keep_pairs: bool = False) -> WarmStart:
    """The :class:`WarmStart` of ``problem`` from the solve of the window ``shift`` model steps earlier.

    Args:
        problem: the new window's problem (its past, horizon and goal).
        previous: that solve's TrajOptResult (states and, from the SQP, its memory), or its states (D', d).
        shift: model steps the window moved (0: the same window again, e.g. with another goal).
        keep_memory: shift and keep the SQP's memory (False: only the states).
        keep_pairs: keep its secant pairs too, shifted (see the module docstring).
    """
    states = previous.states if isinstance(previous, TrajOptResult) else previous
    memory = previous.memory if isinstance(previous, TrajOptResult) and keep_memory else None
    if memory is not None and not keep_pairs:
        memory = replace(memory, pairs=())
    return WarmStart(shifted_states(problem, states, shift),
                     None if memory is None else shift_memory(memory, shift, problem))
