"""Input checks shared by the GPs (TrajectoryGP, SparseTrajectoryGP): training data, inducing and query windows.

The array rules (real, finite float64 of the stated dimensions) are :mod:`humanpred._validation`'s.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from humanpred._validation import as_float_array
from humanpred.errors import InputError


def check_training_data(X: Any, Y: Any) -> tuple[np.ndarray, np.ndarray]:
    """The training windows X (N, T, d) and outputs Y (N, k) (or (N,), treated as (N, 1)) of a GP's ``fit``,
    checked (N >= 2, one output row per window); InputError says what to pass."""
    X = as_float_array("X", X, 3, "(N, T, d): N windows of T states of dimension d")
    Y = as_float_array("Y", Y, (1, 2), "(N, k): one row of outputs per window")
    Y = Y[:, None] if Y.ndim == 1 else Y
    N = X.shape[0]
    if Y.shape[0] != N:
        raise InputError(f"Y has {Y.shape[0]} rows but X has {N} windows; pass one output row per window")
    if N < 2 or Y.shape[1] < 1:
        raise InputError(f"need at least 2 windows and 1 output column, got X {X.shape}, Y {Y.shape}")
    return X, Y


def check_query_windows(X: Any, shape: tuple[int, int], name: str = "X") -> np.ndarray:
    """Windows X (M, T, d) to predict at, of the window shape (T, d) the GP was trained on."""
    X = as_float_array(name, X, 3, "(M, T, d): M windows of T states (one window: X[None])")
    if X.shape[1:] != tuple(shape):
        raise InputError(f"{name} windows are {X.shape[1:]}, the GP was trained on {tuple(shape)}; "
                         "pass windows of that shape")
    return X


def check_inducing(inducing: Any, shape: tuple[int, int]) -> np.ndarray:
    """Inducing windows (M, T, d), M >= 1, of the training windows' shape (T, d)."""
    T, d = shape
    Z = as_float_array("inducing", inducing, 3, f"(M, {T}, {d}): M inducing windows like X's")
    if Z.shape[1:] != (T, d) or len(Z) < 1:
        raise InputError(f"inducing has shape {Z.shape}; expected (M, {T}, {d}) with M >= 1")
    return Z
