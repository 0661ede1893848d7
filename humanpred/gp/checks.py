"""Input checks shared by the GPs (TrajectoryGP, SparseTrajectoryGP): arrays, hyperparameters, training data."""

from __future__ import annotations

from typing import Any

import numpy as np

from humanpred.errors import InputError, NotFittedError

#: the documented value of a hyperparameter left unset (None) when a GP is used without optimisation
_DEFAULTS = {"alpha1": 1.0, "alpha2": 1.0, "beta": 1e4}


def _as_float(name: str, a: Any, ndim: int | tuple[int, ...], hint: str) -> np.ndarray:
    """a as a finite float64 array of the given ndim, else InputError naming the problem and the fix."""
    if isinstance(a, np.ndarray) and np.iscomplexobj(a):
        raise InputError(f"{name} is complex; pass real float64 values")
    try:
        arr = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        msg = f"{name} cannot be converted to float64 ({exc}); pass a numeric array {hint}"
        raise InputError(msg) from None
    ndims = (ndim,) if isinstance(ndim, int) else ndim
    if arr.ndim not in ndims:
        raise InputError(f"{name} has shape {arr.shape}; expected {hint}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contains NaN or inf; remove or interpolate those samples first")
    return arr


def _with_defaults(a1: float | None, a2: float | None, beta: float | None) -> tuple[float, float, float]:
    """(a1, a2, beta) with every None replaced by the documented value (1, 1, 1e4)."""
    return (_DEFAULTS["alpha1"] if a1 is None else a1, _DEFAULTS["alpha2"] if a2 is None else a2,
            _DEFAULTS["beta"] if beta is None else beta)


def _check_hyper(a1: float, a2: float, beta: float, theta: np.ndarray | None) -> None:
    for name, v in (("alpha1", a1), ("alpha2", a2), ("beta", beta)):
        if not (np.isfinite(v) and v > 0):
            raise InputError(f"{name} = {v!r} must be a finite number > 0")
    if theta is not None and (np.any(~np.isfinite(theta)) or np.any(theta < 0)):
        raise InputError("theta must be finite and non-negative (one weight per time step and dimension)")


def check_training_data(X: Any, Y: Any, theta: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """The training windows X (N, T, d) and outputs Y (N, k) (or (N,), treated as (N, 1)) of a GP's ``fit``,
    checked (N >= 2, one output row per window, theta (T, d) if set); InputError says what to pass."""
    X = _as_float("X", X, 3, "(N, T, d): N windows of T states of dimension d")
    Y = _as_float("Y", Y, (1, 2), "(N, k): one row of outputs per window")
    Y = Y[:, None] if Y.ndim == 1 else Y
    N, T, d = X.shape
    if Y.shape[0] != N:
        raise InputError(f"Y has {Y.shape[0]} rows but X has {N} windows; pass one output row per window")
    if N < 2 or Y.shape[1] < 1:
        raise InputError(f"need at least 2 windows and 1 output column, got X {X.shape}, Y {Y.shape}")
    if theta is not None and theta.shape != (T, d):
        raise InputError(f"theta has shape {theta.shape} but the windows are {(T, d)}; "
                         "pass theta of shape (T, d) or theta=None")
    return X, Y


def require_current_factor(gp: Any) -> None:
    """NotFittedError unless ``gp`` (TrajectoryGP or SparseTrajectoryGP) is fitted; its factorisation redone when
    the hyperparameters were changed by hand since (``gp._key()`` differs from the factorised one)."""
    if not gp.is_fitted:
        raise NotFittedError(f"this {type(gp).__name__} is not fitted yet: call fit first")
    if gp._factor_key != gp._key():
        gp._factorize(warn=True)
