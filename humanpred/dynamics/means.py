"""Prior mean functions of the GP dynamics: what the prediction reverts to far from the training data.

The GP of eq. (2) has a zero mean: far from its data, m(x*) -> 0, i.e. (after the output normalisation) the
average training output, whatever the person does now. With a prior mean m0 the GP models the residual
s_{t+1} - m0(window) and reverts to m0 instead (GPDynamics(mean=...)):

- ``"zero"``: the paper's GP (no prior; outputs centred by their training mean).
- ``"constant_velocity"``: m0 = s_t + (s_t - s_{t-1}) = 2 s_t - s_{t-1} (the vel_pred baseline for one step).
- ``"linear"``: a ridge-regularised linear autoregressive model on all training windows, fitted in closed
  form, its regularisation chosen by exact leave-one-out cross-validation (from one SVD):
  s_{t+1} = 2 s_t - s_{t-1} + sum_{u < T-1} C_u (s_u - s_t), the ridge shrinking C towards 0, i.e. the model
  towards constant velocity (not towards "no motion"), and no intercept, so that it adds no average drift of
  the training motions. Translation invariant, like the relative encoding. (Both choices by
  benchmarks/generalisation.py, on left-out HDM05 classes.)

Each is affine in the window: m0(w) = sum_{u,j} A[i, u, j] w[u, j] + b[i], so its gradient w.r.t. the window
is the constant A (d, T, d), which trajectory optimisation adds to the GP's.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from humanpred.errors import InputError, UnknownNameError

PRIOR_MEANS = ("zero", "constant_velocity", "linear")
#: Ridge penalties tried by leave-one-out CV, relative to the mean eigenvalue of the standardised Gram matrix.
RIDGE_GRID = np.logspace(-8, 2, 21)


class AffineMean:
    """m0(w) = einsum("iuj,buj->bi", A, w) + b over windows w (B, T, d) in state units.

    Attributes:
        name: the prior's name (one of :data:`PRIOR_MEANS`).
        A: (d, T, d) weights; b: (d,) offset; info: how it was fitted (JSON-serialisable).
    """

    def __init__(self, name: str, A: np.ndarray, b: np.ndarray, info: dict[str, Any] | None = None) -> None:
        self.name, self.A, self.b = name, np.asarray(A, float), np.asarray(b, float)
        self.info = dict(info or {})

    def __call__(self, windows: np.ndarray) -> np.ndarray:
        """windows (B, T, d) -> prior next states (B, d)."""
        B = windows.shape[0]
        return windows.reshape(B, -1) @ self.A.reshape(self.A.shape[0], -1).T + self.b

    def gradient(self, B: int) -> np.ndarray:
        """d m0_i / d w[u, j] for B windows: (B, d, T, d) (the same constant A for each)."""
        return np.broadcast_to(self.A, (B, *self.A.shape))


def resolve_prior_mean(mean: str, representation: str, history: int) -> str:
    """The one "auto" rule for the prior mean: ``"linear"`` for the mocap position representations ``wrist``
    and ``arm`` when history >= 3, else ``"zero"`` (the paper; the 1-D ``state`` data and ``joint_angles``,
    which the benchmark below does not cover: there the linear prior's much smaller residual scale makes
    eq. (5)'s mean term so stiff that SLSQP misses the goal, e.g. the README's ja_trajopt walkthrough).

    Chosen by benchmarks/generalisation.py (HDM05, leave one class out, wrist, D = 30;
    results/generalisation.json): the linear prior has the lowest gp_multistep error averaged over
    the left-out classes and the best calibrated intervals. Any other value is checked and returned as it is.
    """
    if mean == "auto":
        return "linear" if representation in ("wrist", "arm") and history >= 3 else "zero"
    return _check_name(mean)


def _check_name(name: str) -> str:
    if name not in PRIOR_MEANS:
        raise UnknownNameError("prior mean", str(name), PRIOR_MEANS)
    return name


def constant_velocity(T: int, d: int) -> AffineMean:
    """m0 = 2 s_t - s_{t-1} (needs T >= 2)."""
    if T < 2:
        raise InputError("mean='constant_velocity' needs history >= 2 (a velocity needs two states)")
    A = np.zeros((d, T, d))
    A[:, -1, :] = 2.0 * np.eye(d)
    A[:, -2, :] = -np.eye(d)
    return AffineMean("constant_velocity", A, np.zeros(d))


def _ridge_svd(F: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, ...]:
    """Thin SVD of the RMS-scaled features: (fs, U, s, Vt, U^T Y, mean eigenvalue) shared by every penalty."""
    fs = np.maximum(np.sqrt(np.mean(F**2, axis=0)), 1e-12)
    U, s, Vt = np.linalg.svd(F / fs, full_matrices=False)
    s2 = s**2
    return fs, U, s, Vt, U.T @ Y, float(s2.mean()) if s2.size else 1.0


def _ridge_weights(svd: tuple[np.ndarray, ...], g: float) -> np.ndarray:
    """W (p, k) of penalty lambda = g * mean eigenvalue, in the original feature units."""
    fs, _, s, Vt, UtY, scale = svd
    return (Vt.T @ ((s / (s**2 + g * scale))[:, None] * UtY)) / fs[:, None]


def ridge_loo(F: np.ndarray, Y: np.ndarray, grid: np.ndarray = RIDGE_GRID) -> tuple[np.ndarray, dict]:
    """Ridge regression Y ~ F W (no intercept) with the penalty chosen by exact leave-one-out CV.

    F (N, p) features, Y (N, k) targets. Features are scaled by their root mean square; lambda = g * mean
    eigenvalue of Fs^T Fs for g in ``grid``; the LOO residual of ridge is e_i / (1 - H_ii) with H the hat
    matrix, so all penalties cost one thin SVD. A one-element grid fixes the penalty. Returns W (p, k),
    info (chosen penalty, LOO mean squared error).
    """
    svd = _ridge_svd(F, Y)
    _, U, s, _, UtY, scale = svd
    s2, U2 = s**2, U**2
    loo = []
    for g in grid:
        f = s2 / (s2 + g * scale)
        resid = Y - U @ (f[:, None] * UtY)
        h = U2 @ f
        loo.append(float(np.mean((resid / (1.0 - h)[:, None]) ** 2)))
    best = int(np.argmin(loo))
    info = {"ridge_lambda_relative": float(grid[best]), "loo_mse": loo[best], "loo_mse_grid": loo,
            "n_windows": int(F.shape[0])}
    return _ridge_weights(svd, float(grid[best])), info


def _ar_features(windows: np.ndarray, nxt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    N, T, d = windows.shape
    if T < 3:
        raise InputError("mean='linear' needs history >= 3 (a velocity and at least one more state)")
    last, prev = windows[:, -1, :], windows[:, -2, :]
    return (windows[:, :-1, :] - last[:, None, :]).reshape(N, (T - 1) * d), nxt - (2.0 * last - prev)


def _ar_mean(W: np.ndarray, T: int, d: int, info: dict[str, Any]) -> AffineMean:
    # s_{t+1} = 2 s_t - s_{t-1} + sum_u C_u (s_u - s_t): A[:, u] = C_u (u < T-1), minus I at u = T-2, and
    # A[:, T-1] = 2 I - sum_u C_u (the rows of A sum to I: translation invariance)
    C = W.T.reshape(d, T - 1, d)
    A = np.zeros((d, T, d))
    A[:, :-1, :] = C
    A[:, -2, :] -= np.eye(d)
    A[:, -1, :] = 2.0 * np.eye(d) - C.sum(axis=1)
    return AffineMean("linear", A, np.zeros(d), info)


def linear_autoregressive(windows: np.ndarray, nxt: np.ndarray, penalty: float | None = None) -> AffineMean:
    """The ridge AR prior fitted on training windows (N, T, d) and next states (N, d) (see the module).

    penalty: the relative ridge penalty g (lambda = g * mean eigenvalue); None chooses it by leave-one-out CV
    over :data:`RIDGE_GRID`."""
    F, Y = _ar_features(windows, nxt)
    W, info = ridge_loo(F, Y, RIDGE_GRID if penalty is None else np.array([float(penalty)]))
    if penalty is not None:
        info["penalty_given"] = True
    return _ar_mean(W, windows.shape[1], windows.shape[2], info)


def linear_autoregressive_path(windows: np.ndarray, nxt: np.ndarray, grid: np.ndarray = RIDGE_GRID
                               ) -> list[AffineMean]:
    """The ridge AR prior for every relative penalty of ``grid`` (one SVD): a list of AffineMean."""
    F, Y = _ar_features(windows, nxt)
    svd = _ridge_svd(F, Y)
    N, T, d = windows.shape
    return [_ar_mean(_ridge_weights(svd, float(g)), T, d, {"ridge_lambda_relative": float(g), "n_windows": N})
            for g in grid]


def fit_prior_mean(name: str, windows: np.ndarray, nxt: np.ndarray, penalty: float | None = None
                   ) -> AffineMean | None:
    """The prior mean ``name`` fitted on windows (N, T, d) -> next states (N, d); None for "zero".
    ``penalty`` fixes the linear prior's relative ridge penalty (None: leave-one-out CV)."""
    _check_name(name)
    if name == "zero":
        return None
    if name == "constant_velocity":
        return constant_velocity(windows.shape[1], windows.shape[2])
    return linear_autoregressive(windows, nxt, penalty)
