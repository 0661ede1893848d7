"""Held-out-group calibration of the GP dynamics: what the model should trust on motions it has not seen.

GPDynamics(calibrate=True) emulates, inside fit and on the training data only, the situation the model meets
when a person does something new: the training trajectories are split into folds by their group (e.g. the
motion class; without groups, by trajectory), and for each fold a model fitted on the other folds rolls out
D steps (eq. 4) on windows of the held-out fold. Three numbers are chosen from these held-out rollouts:

1. the linear prior's ridge penalty g (``mean="linear"`` only): the g of :data:`~humanpred.dynamics.means.
   RIDGE_GRID` whose prior-only D-step rollouts have the lowest held-out error. The window-level leave-one-out
   of the prior's own fit picks a small penalty, because neighbouring windows of one trajectory are almost
   the same; a held-out group tells how far the AR coefficients carry to other motions;
2. the residual weight s in [0, 1] (grid :data:`RESIDUAL_GRID`): the mean becomes m0 + r + s * GP residual
   (s = 1: the fitted GP, s = 0: the prior alone), the s with the lowest held-out D-step error of the mean
   rollout;
3. the variance scale c: sampled rollouts (eq. 4, latent variance plus noise 1/beta, times c) of the
   held-out windows; c is chosen so that the central 90 % Gaussian interval of the samples covers 90 % of
   the held-out true coordinates (two fixed-point passes of c <- c (q90(|z|) / 1.645)^2, z the truth's
   standardised distance from the samples' mean; sampled spread grows as sqrt(c)).

The errors are the mean Euclidean distance over the D steps in state units, divided per fold by the
constant-velocity extrapolation's (so that fast motions do not outweigh slow ones; the objective is the mean
over folds of the ratio to vel_pred). Fold models reuse the full fit's GP hyperparameters (and inducing
windows), so each costs one posterior solve, not a hyperparameter search.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from humanpred.data.windows import make_windows
from humanpred.errors import InputError, ModelFileError

#: Residual weights s tried (prediction = prior + s * GP residual).
RESIDUAL_GRID = np.linspace(0.0, 1.0, 11)
Z90 = 1.6448536269514722  # the standard normal's 95 % quantile: a central 90 % interval is mean +- Z90 std
N_SAMPLES = 30  # sampled rollouts per held-out window for the variance scale


def group_folds(n: int, groups: Sequence[Any] | None, n_folds: int, seed: int) -> list[np.ndarray]:
    """Held-out trajectory indices of each fold: whole groups (at most ``n_folds`` folds, groups dealt out in a
    seeded order), or, with fewer than 2 groups, a seeded split of the n trajectories into n_folds parts."""
    if n_folds < 2:
        raise InputError(f"calibration_folds must be >= 2, got {n_folds}")
    rng = np.random.default_rng(seed)
    if groups is not None:
        groups = list(groups)
        if len(groups) != n:
            raise InputError(f"groups has {len(groups)} entries for {n} trajectories; give one group per trajectory")
        names = sorted({str(g) for g in groups})
        if len(names) >= 2:
            order = rng.permutation(len(names))
            fold_of = {names[j]: i % n_folds for i, j in enumerate(order)}
            labels = np.array([fold_of[str(g)] for g in groups])
            return [np.flatnonzero(labels == k) for k in range(min(n_folds, len(names)))]
    if n < 2:
        raise InputError("calibration needs at least 2 training trajectories")
    parts = np.array_split(rng.permutation(n), min(n_folds, n))
    return [np.sort(p) for p in parts]


def velocity_rollout(pasts: np.ndarray, steps: int) -> np.ndarray:
    """Constant-velocity extrapolation of windows (B, T, d): s_t + k (s_t - s_{t-1}), (B, D, d)."""
    v = pasts[:, -1] - pasts[:, -2]
    return pasts[:, -1][:, None] + np.arange(1, steps + 1)[None, :, None] * v[:, None]


def mean_error(pred: np.ndarray, truth: np.ndarray) -> float:
    """Mean Euclidean distance over windows and steps of (B, D, d) arrays (state units)."""
    return float(np.linalg.norm(pred - truth, axis=-1).mean())


def affine_rollout(prior: Callable[[np.ndarray], np.ndarray], pasts: np.ndarray, steps: int) -> np.ndarray:
    """Roll a next-state map out for ``steps`` (eq. 4 with the prior mean alone): (B, T, d) -> (B, D, d)."""
    w, out = pasts.copy(), []
    for _ in range(steps):
        out.append(prior(w))
        w = np.concatenate([w[:, 1:], out[-1][:, None]], axis=1)
    return np.stack(out, axis=1)


class HeldOut:
    """One fold: training trajectories and held-out windows (past (B, T, d), future (B, D, d))."""

    def __init__(self, trajs: list[np.ndarray], held: np.ndarray, history: int, horizon: int, n_windows: int,
                 seed: int) -> None:
        held_set = set(held.tolist())
        self.train = [t for i, t in enumerate(trajs) if i not in held_set]
        test = [trajs[i] for i in held if len(trajs[i]) >= history + horizon]
        self.ok = bool(test) and len(self.train) > 0
        if self.ok:
            win = make_windows(test, history, horizon, n_windows=n_windows, seed=seed)
            self.past, self.future = win.past, win.future
            self.ok = len(self.past) > 0
        if self.ok:
            self.vel_error = max(mean_error(velocity_rollout(self.past, horizon), self.future), 1e-12)


def choose_ridge(folds: list[HeldOut], history: int, grid: np.ndarray) -> tuple[float, dict[str, Any]]:
    """The relative ridge penalty of the linear prior with the lowest mean held-out ratio to vel_pred."""
    from humanpred.dynamics.means import linear_autoregressive_path

    ratios = np.zeros((len(folds), len(grid)))
    for i, f in enumerate(folds):
        win = make_windows(f.train, history, 1, n_windows=None, seed=0)
        priors = linear_autoregressive_path(win.past, win.future[:, 0, :], grid)
        D = f.future.shape[1]
        ratios[i] = [mean_error(affine_rollout(p, f.past, D), f.future) / f.vel_error for p in priors]
    best = int(np.argmin(ratios.mean(axis=0)))
    return float(grid[best]), {"ridge_grid": np.asarray(grid).tolist(), "ridge_ratio": ratios.mean(0).tolist(),
                               "ridge_lambda_relative": float(grid[best])}


def choose_residual_weight(models: list[Any], folds: list[HeldOut], grid: np.ndarray = RESIDUAL_GRID
                           ) -> tuple[float, dict[str, Any]]:
    """The residual weight s with the lowest mean held-out D-step ratio to vel_pred (models: one per fold)."""
    ratios = np.zeros((len(folds), len(grid)))
    for i, (m, f) in enumerate(zip(models, folds, strict=True)):
        for j, s in enumerate(grid):
            m.residual_weight_ = float(s)
            pred, _ = m.rollout_batch(f.past, f.future.shape[1], return_var=False)
            ratios[i, j] = mean_error(pred, f.future) / f.vel_error
    best = int(np.argmin(ratios.mean(axis=0)))
    return float(grid[best]), {"residual_grid": np.asarray(grid).tolist(), "residual_ratio": ratios.mean(0).tolist(),
                               "residual_ratio_per_fold": ratios[:, best].tolist()}


def choose_variance_scale(models: list[Any], folds: list[HeldOut], n_windows: int, seed: int, passes: int = 2
                          ) -> tuple[float, dict[str, Any]]:
    """The variance scale c for which 90 % Gaussian intervals of sampled rollouts cover 90 % of held-out truth."""
    c, history = 1.0, []
    for _ in range(passes):
        z = []
        for k, (m, f) in enumerate(zip(models, folds, strict=True)):
            m.variance_scale_ = c
            past, truth = f.past[:n_windows], f.future[:n_windows]
            B, D, d = truth.shape
            s = m.sample(past, D, N_SAMPLES, seed=seed + k, noise=True).reshape(B, N_SAMPLES, D, d)
            sd = np.maximum(s.std(axis=1, ddof=1), 1e-12)
            z.append(np.abs(truth - s.mean(axis=1)).ravel() / sd.ravel())
        z = np.concatenate(z)
        history.append({"variance_scale": c, "coverage_90": float(np.mean(z <= Z90))})
        c *= float(np.quantile(z, 0.9) / Z90) ** 2
    return c, {"variance_passes": history}


def fold_model(model: Any, train: list[np.ndarray], penalty: float | None) -> Any:
    """A GPDynamics of ``model``'s settings on ``train`` with its GP hyperparameters (and inducing windows):
    one posterior solve, no hyperparameter search."""
    g = model.gp_
    hyper = {"alpha1": float(g.alpha1), "alpha2": float(g.alpha2), "theta": np.array(g.theta, float),
             "beta": float(g.beta)}
    inducing = None
    if model.gp == "sparse":  # normalised -> relative state units, re-normalised by the fold's encoding
        inducing = g.inducing_ * model.in_scale_ + model.in_mean_
    m = type(model)(**{**model.get_config(), "calibrate": False})
    return m._fit_core(train, penalty, (hyper, inducing))


def calibrate(model: Any, trajs: list[np.ndarray], groups: Sequence[Any] | None) -> None:
    """GPDynamics.fit with ``calibrate``: the ridge penalty, then the fit, then s and c (see the module)."""
    from humanpred.dynamics.means import RIDGE_GRID

    held = group_folds(len(trajs), groups, model.calibration_folds, model.seed)
    folds = [HeldOut(trajs, h, model.history, model.calibration_horizon, model.calibration_windows, model.seed + k)
             for k, h in enumerate(held)]
    folds = [f for f in folds if f.ok]
    if not folds:
        raise InputError(f"calibrate=True needs held-out trajectories of at least {model.history} + "
                         f"{model.calibration_horizon} frames; give longer trajectories or a smaller "
                         "calibration_horizon")
    info: dict[str, Any] = {"n_folds": len(folds), "grouped": groups is not None}
    penalty = None
    if model.mean == "linear":
        penalty, info_r = choose_ridge(folds, model.history, RIDGE_GRID)
        info.update(info_r)
    model._fit_core(trajs, penalty=penalty)
    models = [fold_model(model, f.train, penalty) for f in folds]
    s, info_s = choose_residual_weight(models, folds)
    for m in models:
        m.residual_weight_ = s
    c, info_c = choose_variance_scale(models, folds, min(30, max(2, model.calibration_windows // 2)), model.seed)
    info.update(info_s, **info_c, residual_weight=s, variance_scale=c)
    model.residual_weight_, model.variance_scale_, model.calibration_ = s, c, info


def from_header(calib: dict[str, Any] | None, path: Any) -> tuple[float, float, dict[str, Any]]:
    """(s, c, info) from a saved model's header["calibration"] (None, before format 3: 1, 1, {}), checked."""
    calib = calib or {}
    s, c = float(calib.get("residual_weight", 1.0)), float(calib.get("variance_scale", 1.0))
    if not (0.0 <= s <= 1.0 and np.isfinite(c) and c > 0):
        raise ModelFileError(f"{path}: header['calibration'] has residual_weight {s} (must be in [0, 1]) and "
                             f"variance_scale {c} (must be > 0 and finite); re-fit it with `humanpred fit`")
    return s, c, dict(calib.get("info", {}))
