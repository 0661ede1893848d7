"""Hyperparameter search on the log marginal likelihood (eq. 6, or a bound on it): scipy CG (as in the paper)
or L-BFGS-B inside a box, keeping the best point evaluated: the layout and the bookkeeping of eq. (6) around
:func:`humanpred.gp.boxmin.minimize_in_box` (the box search that the sparse GP's bound uses too).

The vector layout is the GP's: [log a1, log a2, log Theta (F = T*d), log beta].
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from humanpred.errors import InputError
from humanpred.gp.boxmin import METHODS, at_bounds, minimize_in_box

LmlFunction = Callable[[np.ndarray], tuple[float, np.ndarray, float]]


def log_box(bounds: dict[str, tuple[float, float]], n_features: int) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) log bounds (F + 3,) from {"alpha1", "alpha2", "theta", "beta"} -> (low, high)."""
    lo, hi = (np.log([bounds["alpha1"][i], bounds["alpha2"][i]] + [bounds["theta"][i]] * n_features
                     + [bounds["beta"][i]]) for i in (0, 1))
    if np.any(lo > hi):
        raise InputError(f"bounds {bounds} have a low value above the high value")
    return lo, hi


__all__ = ["LmlFunction", "at_bounds", "log_box", "minimize_negative_lml"]


def minimize_negative_lml(
    lml_and_grad: LmlFunction, start: np.ndarray, bounds: dict[str, tuple[float, float]], *, n_features: int,
    n_values: int, optimizer: str, max_iter: int, verbose: bool = False, desc: str = "GP",
) -> tuple[np.ndarray, dict[str, Any]]:
    """Minimise -lml / n_values (so that scipy's gtol does not depend on the data size) from ``start``.

    ``lml_and_grad(vec)`` returns (lml, gradient w.r.t. the log vector, jitter used) and may raise
    NumericalError (treated as +inf). ``optimizer`` is scipy's name ("CG" or "L-BFGS-B") or a key of
    :data:`humanpred.gp.boxmin.METHODS`. CG has no bounds, so its objective evaluates the LML at the point
    clipped into the box (gradient zero in clipped coordinates); the best point evaluated is returned, so
    the hyperparameters never leave the box. Returns (best log vector, info dict with "start_vector").
    """
    t0 = time.perf_counter()
    lo, hi = log_box(bounds, n_features)
    start = np.clip(start, lo, hi)
    scale = 1.0 / n_values
    jittered = [0]

    def objective(q: np.ndarray) -> tuple[float, np.ndarray]:
        lml, grad, eps = lml_and_grad(q)
        jittered[0] += eps > 0
        return -lml * scale, -grad * scale

    key = {name: k for k, name in METHODS.items()}.get(optimizer, optimizer)
    res = minimize_in_box(objective, start, lo, hi, key, max_iter, desc, verbose)
    info = {
        "success": res.success, "message": res.message, "optimizer": res.method,
        "n_iter": res.n_iter, "n_eval": res.n_eval,
        "lml_initial": float(-res.fun_initial / scale), "lml_final": float(-res.fun / scale),
        "n_jittered_evals": int(jittered[0]), "at_bounds": at_bounds(res.x, lo, hi),
        "time_s": time.perf_counter() - t0, "start_vector": start,
    }
    return res.x, info
