"""Hyperparameter search on the log marginal likelihood (eq. 6, or a bound on it): scipy CG (as in the paper)
or L-BFGS-B inside a box, keeping the best point evaluated.

The vector layout is the GP's: [log a1, log a2, log Theta (F = T*d), log beta].
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.optimize import minimize

from humanpred.errors import InputError, NumericalError

LmlFunction = Callable[[np.ndarray], tuple[float, np.ndarray, float]]


def log_box(bounds: dict[str, tuple[float, float]], n_features: int) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) log bounds (F + 3,) from {"alpha1", "alpha2", "theta", "beta"} -> (low, high)."""
    lo, hi = (np.log([bounds["alpha1"][i], bounds["alpha2"][i]] + [bounds["theta"][i]] * n_features
                     + [bounds["beta"][i]]) for i in (0, 1))
    if np.any(lo > hi):
        raise InputError(f"bounds {bounds} have a low value above the high value")
    return lo, hi


def at_bounds(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> list[str]:
    """Names of the hyperparameters that ended on a bound, e.g. ["beta:upper", "theta:lower x3"]."""
    out = []
    for name, sl in (("alpha1", slice(0, 1)), ("alpha2", slice(1, 2)), ("theta", slice(2, -1)),
                     ("beta", slice(-1, None))):
        for side, edge in (("lower", lo), ("upper", hi)):
            n = int(np.sum(np.abs(p[sl] - edge[sl]) < 1e-9))
            if n:
                out.append(f"{name}:{side}" + (f" x{n}" if name == "theta" else ""))
    return out


def minimize_negative_lml(
    lml_and_grad: LmlFunction, start: np.ndarray, bounds: dict[str, tuple[float, float]], *, n_features: int,
    n_values: int, optimizer: str, max_iter: int, verbose: bool = False, desc: str = "GP",
) -> tuple[np.ndarray, dict[str, Any]]:
    """Minimise -lml / n_values (so that scipy's gtol does not depend on the data size) from ``start``.

    ``lml_and_grad(vec)`` returns (lml, gradient w.r.t. the log vector, jitter used) and may raise
    NumericalError (treated as +inf). CG has no bounds, so its objective evaluates the LML at the point
    clipped into the box (gradient zero in clipped coordinates); the best point evaluated is returned, so
    the hyperparameters never leave the box. Returns (best log vector, info dict with "start_vector").
    """
    t0 = time.perf_counter()
    lo, hi = log_box(bounds, n_features)
    start = np.clip(start, lo, hi)
    scale = 1.0 / n_values
    state = {"n_eval": 0, "best": (np.inf, start), "jittered": 0}

    def objective(p: np.ndarray) -> tuple[float, np.ndarray]:
        state["n_eval"] += 1
        q = np.clip(p, lo, hi)
        try:
            lml, grad, eps = lml_and_grad(q)
        except NumericalError:
            return np.inf, np.zeros_like(p)
        state["jittered"] += eps > 0
        f = -lml * scale
        if f < state["best"][0]:
            state["best"] = (f, q.copy())
        return f, -grad * scale * ((p >= lo) & (p <= hi))

    f0, _ = objective(start)
    if not np.isfinite(f0):
        raise NumericalError("the LML is not finite at the starting hyperparameters; pass a smaller beta "
                             "(more noise) or other start values")
    bar = None
    if verbose:
        from tqdm.auto import tqdm

        bar = tqdm(total=max_iter, desc=desc, unit="it")

    def callback(*_args: Any) -> None:
        if bar is not None:
            bar.update(1)
            bar.set_postfix(lml=-state["best"][0] / scale)

    kw: dict[str, Any] = {"bounds": list(zip(lo, hi, strict=True))} if optimizer == "L-BFGS-B" else {}
    try:
        res = minimize(objective, start, jac=True, method=optimizer, callback=callback,
                       options={"maxiter": max_iter}, **kw)
    finally:
        if bar is not None:
            bar.close()
    best_f, best_p = state["best"]
    info = {
        "success": bool(res.success), "message": str(res.message), "optimizer": optimizer,
        "n_iter": int(res.nit), "n_eval": int(state["n_eval"]),
        "lml_initial": float(-f0 / scale), "lml_final": float(-best_f / scale),
        "n_jittered_evals": int(state["jittered"]), "at_bounds": at_bounds(best_p, lo, hi),
        "time_s": time.perf_counter() - t0, "start_vector": start,
    }
    return best_p, info
