"""Minimising a GP objective (the negative eq. (6) or the negative sparse bound, per value) over a box of
log-hyperparameters with scipy's L-BFGS-B (bounds) or CG (no bounds: the objective is evaluated at the point
clipped into the box, with zero gradient in clipped coordinates), keeping the best point evaluated.

Both GPs' fits reach it through :func:`humanpred.gp.optimize.maximize`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import minimize

from humanpred.errors import NumericalError

METHODS = {"cg": "CG", "lbfgsb": "L-BFGS-B"}


@dataclass
class BoxResult:
    """What a run of :func:`minimize_in_box` found: the best point and scipy's report."""

    x: np.ndarray  # best point evaluated, inside the box
    fun: float  # objective there
    fun_initial: float  # objective at the (clipped) start
    success: bool
    message: str
    method: str  # scipy's name
    n_iter: int
    n_eval: int


def at_bounds(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> list[str]:
    """Names of the entries of a GP log vector [log a1, log a2, log Theta (F), log beta] that lie on a bound,
    e.g. ["beta:upper", "theta:lower x3"]."""
    out = []
    for name, sl in (("alpha1", slice(0, 1)), ("alpha2", slice(1, 2)), ("theta", slice(2, -1)),
                     ("beta", slice(-1, None))):
        for side, edge in (("lower", lo), ("upper", hi)):
            n = int(np.sum(np.abs(p[sl] - edge[sl]) < 1e-9))
            if n:
                out.append(f"{name}:{side}" + (f" x{n}" if name == "theta" else ""))
    return out


def minimize_in_box(
    fun: Callable[[np.ndarray], tuple[float, np.ndarray]], start: np.ndarray, lo: np.ndarray, hi: np.ndarray,
    optimizer: str = "lbfgsb", max_iter: int = 200, desc: str = "", verbose: bool = False,
) -> BoxResult:
    """Minimise fun(x) -> (value, gradient) over lo <= x <= hi (entries may be -inf / inf).

    fun is only called inside the box; a NumericalError there counts as +inf (the line search backs off).
    optimizer is a key of METHODS (callers validate their settings). Raises NumericalError if the objective
    is not finite at the start."""
    method = METHODS[optimizer]
    state = {"n_eval": 0, "best": (np.inf, np.clip(start, lo, hi))}

    def objective(p: np.ndarray) -> tuple[float, np.ndarray]:
        state["n_eval"] += 1
        q = np.clip(p, lo, hi)
        try:
            f, g = fun(q)
        except NumericalError:
            return np.inf, np.zeros_like(p)
        if f < state["best"][0]:
            state["best"] = (f, q.copy())
        return f, g * ((p >= lo) & (p <= hi))

    x0 = np.clip(start, lo, hi)
    f0, _ = objective(x0)
    if not np.isfinite(f0):
        raise NumericalError("the objective is not finite at the starting hyperparameters; pass a smaller beta "
                             "(more noise), other start values or a larger max_jitter")
    bar = None
    if verbose:
        from tqdm.auto import tqdm

        bar = tqdm(total=max_iter, desc=f"{desc} {optimizer}".strip(), unit="it")

    def callback(*_args: Any) -> None:
        if bar is not None:
            bar.update(1)
            bar.set_postfix(objective=state["best"][0])

    kw: dict[str, Any] = {"bounds": list(zip(lo, hi, strict=True))} if method == "L-BFGS-B" else {}
    try:
        res = minimize(objective, x0, jac=True, method=method, callback=callback, options={"maxiter": max_iter},
                       **kw)
    finally:
        if bar is not None:
            bar.close()
    best_f, best_x = state["best"]
    return BoxResult(best_x, float(best_f), float(f0), bool(res.success), str(res.message), method, int(res.nit),
                     int(state["n_eval"]))
