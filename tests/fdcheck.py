"""One shared finite-difference helper for every analytic gradient and Jacobian in the tests."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def numerical_jacobian(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian of f at x: shape f(x).shape + x.shape."""
    x = np.asarray(x, dtype=np.float64)
    f0 = np.asarray(f(x), dtype=np.float64)
    J = np.zeros(f0.shape + x.shape)
    flat = x.reshape(-1)
    for i in range(flat.size):
        xp, xm = flat.copy(), flat.copy()
        xp[i] += eps
        xm[i] -= eps
        diff = (np.asarray(f(xp.reshape(x.shape))) - np.asarray(f(xm.reshape(x.shape)))) / (2 * eps)
        J.reshape(f0.shape + (flat.size,))[..., i] = diff
    return J


def assert_jacobian(
    f: Callable[[np.ndarray], np.ndarray],
    x: np.ndarray,
    analytic: np.ndarray,
    rtol: float = 1e-5,
    atol: float = 1e-8,
    eps: float = 1e-6,
) -> None:
    """Assert that ``analytic`` (shape f(x).shape + x.shape) matches central differences of f at x."""
    numeric = numerical_jacobian(f, x, eps)
    analytic = np.asarray(analytic, dtype=np.float64)
    assert analytic.shape == numeric.shape, f"shape {analytic.shape} != finite-difference {numeric.shape}"
    np.testing.assert_allclose(analytic, numeric, rtol=rtol, atol=atol)
