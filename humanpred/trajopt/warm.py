"""Warm-started re-planning: the start of eq. (5) for a window that follows one already solved.

When the observed window moves on by ``shift`` model steps, the last solution's states s_{t+1..t+D} cover the new
problem's first D - shift predicted steps; the start is those states, and beyond them the GP's bounded mean
rollout (eq. 4) from the windows they end (:meth:`TrajOptProblem.continue_rollout`). The new problem carries
the new past, horizon and goal; the start is not moved onto a changed goal (the SQP's linearised goal does that
in its first step). Of the SQP's memory (:class:`~humanpred.trajopt.result.SQPMemory`) the secant pairs and the
active bounds are shifted by the same number of steps (the entries of the steps that left the horizon dropped,
the new steps' zero), and the merit penalty and the variance curvature's weight are kept: near an unchanged
goal the Lagrangian's curvature along the overlapping steps is nearly the same, and Powell's damping
(:func:`humanpred.trajopt.sqp.secant_correction`) keeps a pair that no longer fits from spoiling the model.

    res = solve(problem, SQP(task_tol=1e-3))                       # a cold solve of one window
    nxt = TrajOptProblem(dynamics, past_4_frames_later, 30, goal=WristGoal(goal))
    res = solve(nxt, SQP(task_tol=1e-3), warm=warm_start(nxt, res, shift=1))
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from humanpred.errors import InputError, UnknownNameError
from humanpred.trajopt.problem import TrajOptProblem
from humanpred.trajopt.result import SQPMemory, TrajOptResult

__all__ = ["WarmStart", "warm_start", "shifted_states", "shift_memory", "TAILS"]

#: how the steps beyond the last solution's horizon start: the GP rollout, or the last state held
TAILS = ("rollout", "hold")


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


def shifted_states(problem: TrajOptProblem, previous: np.ndarray, shift: int, tail: str = "rollout") -> np.ndarray:
    """The last solution ``previous`` (D', d) shifted by ``shift`` model steps onto ``problem``'s horizon: (D, d).

    The kept states previous[shift : shift + D] are moved by the gap between the new last observed state and
    what the last solution predicted for it (previous[shift - 1]), in full at the first kept state and fading
    linearly to none at the last, so that the start continues the observed past without a jump (a jump is a
    large first increment, far from anything the GP saw) and keeps the old end (at the goal). The steps beyond
    are the bounded GP rollout from the window the kept states end (``tail="rollout"``) or the last kept state
    held (``tail="hold"``).
    """
    prev = np.asarray(previous, dtype=np.float64)
    if prev.ndim != 2 or prev.shape[1] != problem.dim or not np.all(np.isfinite(prev)):
        raise InputError(f"the previous solution must be finite (D', {problem.dim}) states, got shape {prev.shape}")
    if tail not in TAILS:
        raise UnknownNameError("warm-start tail", tail, TAILS)
    shift = _check_shift(shift)
    head = prev[shift : shift + problem.horizon].copy()
    n = head.shape[0]
    if shift > 0 and n:
        fade = 1.0 - np.arange(1, n + 1) / n
        head += fade[:, None] * np.where(problem.free, problem.ref - prev[shift - 1], 0.0)[None]
    head = np.clip(head, problem.lower, problem.upper)
    if tail == "hold" and n:
        return np.vstack([head, np.repeat(head[-1:], problem.horizon - n, axis=0)])
    return problem.continue_rollout(head)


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
               keep_memory: bool = True, tail: str = "rollout") -> WarmStart:
    """The :class:`WarmStart` of ``problem`` from the solve of the window ``shift`` model steps earlier.

    Args:
        problem: the new window's problem (its past, horizon and goal).
        previous: that solve's TrajOptResult (states and, from the SQP, its memory), or its states (D', d).
        shift: model steps the window moved (0: the same window again, e.g. with another goal).
        keep_memory: shift and keep the SQP's memory (False: only the states).
        tail: the steps beyond the last solution's (:func:`shifted_states`).
    """
    states = previous.states if isinstance(previous, TrajOptResult) else previous
    memory = previous.memory if isinstance(previous, TrajOptResult) and keep_memory else None
    return WarmStart(shifted_states(problem, states, shift, tail),
                     None if memory is None else shift_memory(memory, shift, problem))
