"""Hyperparameter search on the log marginal likelihood (eq. 6, or the sparse GP's bound on it): scipy CG (as in the
paper) or L-BFGS-B inside a box, keeping the best point evaluated (:func:`humanpred.gp.boxmin.minimize_in_box`),
and the one layout of ``fit_info_`` that both GPs' fits report.

The vector layout is the GP's: [log a1, log a2, log Theta (F = T*d), log beta], optionally followed by more
(unbounded) coordinates, e.g. the sparse GP's inducing windows.

``fit_info_`` keys (:data:`FIT_INFO_KEYS`), the same for TrajectoryGP and SparseTrajectoryGP:

- ``objective``: what the fit maximises, "log_marginal_likelihood" (eq. 6) or "evidence_lower_bound" (Titsias 2009);
  ``value``: it at the fitted hyperparameters on all ``n_train`` training windows.
- ``optimized``: whether the hyperparameters were searched (``fit(optimize=True)``); ``optimizer``: scipy's
  method name, or None; ``success``, ``message``: scipy's report (True / "not optimised" without a search);
  ``n_iter``, ``n_eval``: iterations and objective evaluations.
- ``initial_value``, ``final_value``: the objective at the start and at the result on the ``n_optimized_on``
  windows the search used (None without a search); ``n_jittered_evals``: evaluations whose Cholesky needed
  jitter; ``at_bounds``: the hyperparameters that ended on a bound, e.g. ["beta:upper", "theta:lower x3"].
- ``start``: the starting hyperparameters {alpha1, alpha2, theta, beta} (without a search: the values used).
- ``time_prepare_s`` (centring; the sparse GP's choice of inducing windows), ``time_optimize_s``,
  ``time_posterior_s`` (the final factorisation), ``time_s`` (all of fit), in seconds.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from humanpred.errors import InputError
from humanpred.gp.boxmin import METHODS, at_bounds, minimize_in_box

#: objective(vec) -> (value, gradient w.r.t. vec, jitter used); may raise NumericalError (treated as +inf)
ObjectiveFunction = Callable[[np.ndarray], tuple[float, np.ndarray, float]]

FIT_INFO_KEYS = ("objective", "value", "optimized", "optimizer", "success", "message", "n_iter", "n_eval",
                 "initial_value", "final_value", "n_train", "n_optimized_on", "n_jittered_evals", "at_bounds",
                 "start", "time_prepare_s", "time_optimize_s", "time_posterior_s", "time_s")

__all__ = ["FIT_INFO_KEYS", "ObjectiveFunction", "at_bounds", "fit_report", "log_box", "maximize", "no_search"]


def log_box(bounds: dict[str, tuple[float, float]], n_features: int) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) log bounds (F + 3,) from {"alpha1", "alpha2", "theta", "beta"} -> (low, high)."""
    lo, hi = (np.log([bounds["alpha1"][i], bounds["alpha2"][i]] + [bounds["theta"][i]] * n_features
                     + [bounds["beta"][i]]) for i in (0, 1))
    if np.any(lo > hi):
        raise InputError(f"bounds {bounds} have a low value above the high value")
    return lo, hi


def maximize(
    objective: ObjectiveFunction, start: np.ndarray, lo: np.ndarray, hi: np.ndarray, *, n_hyper: int,
    n_values: int, optimizer: str, max_iter: int, verbose: bool = False, desc: str = "GP",
) -> tuple[np.ndarray, dict[str, Any]]:
    """Maximise ``objective`` over lo <= x <= hi from ``start`` by minimising -objective / n_values (so that
    scipy's gtol does not depend on the data size).

    ``optimizer`` is a key of :data:`humanpred.gp.boxmin.METHODS` or scipy's name ("CG", "L-BFGS-B"). CG has no
    bounds, so the objective is evaluated at the point clipped into the box (gradient zero in clipped
    coordinates); the best point evaluated is returned, so the hyperparameters never leave the box. The first
    ``n_hyper`` coordinates are the hyperparameters (``at_bounds`` reports on them). Returns (best x, the search's
    part of ``fit_info_``, its "start" the clipped start vector).
    """
    t0 = time.perf_counter()
    start = np.clip(start, lo, hi)
    scale = 1.0 / n_values
    jittered = [0]

    def negative(q: np.ndarray) -> tuple[float, np.ndarray]:
        value, grad, eps = objective(q)
        jittered[0] += eps > 0
        return -value * scale, -grad * scale

    key = {name: k for k, name in METHODS.items()}.get(optimizer, optimizer)
    res = minimize_in_box(negative, start, lo, hi, key, max_iter, desc, verbose)
    info = {
        "optimized": True, "optimizer": res.method, "success": res.success, "message": res.message,
        "n_iter": res.n_iter, "n_eval": res.n_eval, "initial_value": float(-res.fun_initial / scale),
        "final_value": float(-res.fun / scale), "n_jittered_evals": int(jittered[0]),
        "at_bounds": at_bounds(res.x[:n_hyper], lo[:n_hyper], hi[:n_hyper]),
        "time_optimize_s": time.perf_counter() - t0, "start": start,
    }
    return res.x, info


def no_search() -> dict[str, Any]:
    """The search's part of ``fit_info_`` for ``fit(optimize=False)``."""
    return {"optimized": False, "optimizer": None, "success": True, "message": "not optimised: the hyperparameters "
            "were used as given", "n_iter": 0, "n_eval": 0, "initial_value": None, "final_value": None,
            "n_optimized_on": 0, "n_jittered_evals": 0, "at_bounds": [], "time_optimize_s": 0.0}


def fit_report(objective: str, value: float, search: dict[str, Any], start: dict[str, Any], n_train: int,
               times: dict[str, float]) -> dict[str, Any]:
    """``fit_info_`` in the layout of :data:`FIT_INFO_KEYS` (JSON-serialisable) from the search's part
    (:func:`maximize` without its "start" vector, or :func:`no_search`), the start values and the four times."""
    info = {"n_optimized_on": int(n_train), **search, "objective": objective, "value": float(value),
            "n_train": int(n_train), "start": start, **times}
    return {k: info[k] for k in FIT_INFO_KEYS}
