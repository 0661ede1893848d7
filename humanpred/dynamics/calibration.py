"""Held-out-group calibration of the GP dynamics: what the model should trust on motions it has not seen.

GPDynamics(calibrate=True) emulates, inside fit and on the training data only, the situation the model meets
when a person does something new: the training trajectories are split into folds by their group (e.g. the
motion class; without groups, by trajectory), and for each fold a model fitted on the other folds rolls out
D steps (eq. 4) on windows of the held-out fold. Three numbers are chosen from these held-out rollouts:

1. the linear prior's ridge penalty g (``mean="linear"`` only): the g of :data:`CALIBRATION_RIDGE_GRID`
   (1e-8 to 1e6, the top practically constant velocity) whose prior-only D-step rollouts have the lowest
   held-out error. The window-level leave-one-out of the prior's own fit picks a small penalty, because neighbouring
   windows of one trajectory are almost the same; a held-out group tells how far the AR coefficients carry to
   other motions;
2. the residual weight s in [0, 1] (grid :data:`RESIDUAL_GRID`): the mean becomes m0 + r + s * GP residual
   (s = 1: the fitted GP, s = 0: the prior alone), the s with the lowest held-out D-step error of the mean
   rollout;
3. the variance scale c(w) = c0 max(v(w) / v_ref, 0.1)^p max(a(w) / a_ref, 0.1)^q of a rollout, v(w) =
   norm(s_t - s_{t-1}), the speed of its observed window (state units per frame), a(w) the window's mean
   norm(s_u - 2 s_{u-1} + s_{u-2}) (per frame^2), v_ref and a_ref their training medians: the one-step variance of
   every step of the rollout (eq. 4, latent variance plus noise 1/beta) is multiplied by it. Fast and jerky
   motions err more than the GP's homoscedastic noise says, slow smooth ones less. From sampled rollouts of
   the held-out windows at c = 1 and z the truth's standardised distance from the samples' mean (sampled
   spread grows as sqrt(c)): for each (p, q) of :data:`SPEED_POWERS` squared, c0 makes the central 90 %
   Gaussian interval cover 90 % of the held-out true coordinates, c0 = (q90(abs(z) / sqrt(g)) / 1.645)^2 with
   g the two factors, and (p, q) is the pair with the lowest held-out Gaussian negative log-likelihood; a
   second sampling pass at (c0, p, q) refines c0 by the same fixed point.

The errors are the mean Euclidean distance over the D steps in state units, divided per fold by the
constant-velocity extrapolation's (so that fast motions do not outweigh slow ones). The objective over folds
(``objective``) is their mean ratio to vel_pred (``"mean"``), the worst fold's (``"worst"``: the choice
that is safest for the group the model fits worst, as the target "no unseen class worse than constant
velocity" asks), the mean among the choices whose worst fold is no worse than constant velocity
(``"guarded"``, falling back to ``"worst"`` when none is), or the average of the mean and the worst fold's
(``"balanced"``: the residual weight between the two; the ridge penalty, which sets what the rollout reverts to,
still by the worst fold). Fold models reuse the full fit's GP
hyperparameters (and inducing windows), so each costs one posterior solve, not a hyperparameter search.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from humanpred.data.windows import make_windows
from humanpred.dynamics.calibration_value import Calibration, speed_factor, window_accel, window_speed
from humanpred.dynamics.means import RIDGE_GRID
from humanpred.errors import InputError, UnknownNameError

#: Residual weights s tried (prediction = prior + s * GP residual).
RESIDUAL_GRID = np.linspace(0.0, 1.0, 11)
OBJECTIVES = ("mean", "worst", "guarded", "balanced")
#: The ``"guarded"`` objective's bound on the worst held-out fold's ratio to constant velocity.
GUARD = 1.0
#: Relative ridge penalties of the linear prior tried on the held-out folds: the leave-one-out grid
#: (:data:`~humanpred.dynamics.means.RIDGE_GRID`, up to 100) and on to 1e6, where the prior is constant
#: velocity to within 1e-4 of its coefficients, so that the search can end at constant velocity.
CALIBRATION_RIDGE_GRID = np.concatenate([RIDGE_GRID, np.logspace(2.5, 6.0, 8)])
Z90 = 1.6448536269514722  # the standard normal's 95 % quantile: a central 90 % interval is mean +- Z90 std
N_SAMPLES = 30  # sampled rollouts per held-out window for the variance scale
SPEED_POWERS = np.array([0.0, 0.5, 1.0, 1.5, 2.0])  # p tried in the speed-dependent variance scale
#: Folds of ``calibration_folds=None`` when the trajectories have fewer than two groups (parts of them).
TRAJECTORY_FOLDS = 5


def check_settings(folds: int | None, horizon: int, windows: int, objective: str) -> None:
    """GPDynamics' calibration settings (``folds`` None: one fold per group): InputError / UnknownNameError naming
    the bad one."""
    checks = [("calibration_horizon", horizon, 1), ("calibration_windows", windows, 2)]
    if folds is not None:
        checks.insert(0, ("calibration_folds", folds, 2))
    for name, val, low in checks:
        if isinstance(val, bool) or int(val) != val or val < low:
            raise InputError(f"{name} must be an integer >= {low}, got {val!r}")
    if objective not in OBJECTIVES:
        raise UnknownNameError("calibration objective", str(objective), OBJECTIVES)


def fold_count(n_folds: int | None, n_groups: int) -> int:
    """The folds :func:`group_folds` deals for ``n_groups`` distinct groups: at most ``n_folds`` whole groups each
    (None: one per group); with fewer than 2 groups, ``n_folds`` parts of the trajectories (None:
    :data:`TRAJECTORY_FOLDS`; fewer when there are fewer trajectories)."""
    if n_groups >= 2:
        return n_groups if n_folds is None else min(n_folds, n_groups)
    return TRAJECTORY_FOLDS if n_folds is None else n_folds


def group_folds(n: int, groups: Sequence[Any] | None, n_folds: int | None, seed: int) -> list[np.ndarray]:
    """Held-out trajectory indices of each fold: whole groups (at most ``n_folds`` folds, groups dealt out in a
    seeded order; None: every group its own fold), or, with fewer than 2 groups, a seeded split of the n
    trajectories into n_folds parts (None: :data:`TRAJECTORY_FOLDS`)."""
    if n_folds is not None and n_folds < 2:
        raise InputError(f"calibration_folds must be >= 2, got {n_folds}")
    rng = np.random.default_rng(seed)
    if groups is not None:
        groups = list(groups)
        if len(groups) != n:
            raise InputError(f"groups has {len(groups)} entries for {n} trajectories; give one group per trajectory")
        names = sorted({str(g) for g in groups})
        if len(names) >= 2:
            k = fold_count(n_folds, len(names))
            order = rng.permutation(len(names))
            fold_of = {names[j]: i % k for i, j in enumerate(order)}
            labels = np.array([fold_of[str(g)] for g in groups])
            return [np.flatnonzero(labels == f) for f in range(k)]
    if n < 2:
        raise InputError("calibration needs at least 2 training trajectories")
    parts = np.array_split(rng.permutation(n), min(fold_count(n_folds, 0), n))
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


def _best(ratios: np.ndarray, objective: str) -> int:
    """(folds, grid) held-out ratios -> the chosen grid index: the lowest mean over the folds (``"mean"``), the
    lowest worst fold (``"worst"``), the lowest mean among the choices whose worst fold is at most
    :data:`GUARD` (``"guarded"``; the ``"worst"`` choice when there is none), or the lowest average of the mean and
    the worst fold (``"balanced"``)."""
    if objective not in OBJECTIVES:
        raise InputError(f"calibration objective must be one of {', '.join(OBJECTIVES)}, not {objective!r}")
    mean, worst = ratios.mean(axis=0), ratios.max(axis=0)
    if objective == "mean":
        return int(np.argmin(mean))
    if objective == "balanced":
        return int(np.argmin(0.5 * (mean + worst)))
    if objective == "guarded" and np.any(worst <= GUARD):
        return int(np.argmin(np.where(worst <= GUARD, mean, np.inf)))
    return int(np.argmin(worst))


def choose_ridge(folds: list[HeldOut], history: int, grid: np.ndarray, objective: str = "mean"
                 ) -> tuple[float, dict[str, Any]]:
    """The relative ridge penalty of the linear prior with the lowest held-out ratio to vel_pred (objective)."""
    from humanpred.dynamics.means import linear_autoregressive_path

    ratios = np.zeros((len(folds), len(grid)))
    for i, f in enumerate(folds):
        win = make_windows(f.train, history, 1, n_windows=None, seed=0)
        priors = linear_autoregressive_path(win.past, win.future[:, 0, :], grid)
        D = f.future.shape[1]
        ratios[i] = [mean_error(affine_rollout(p, f.past, D), f.future) / f.vel_error for p in priors]
    best = _best(ratios, objective)
    return float(grid[best]), {"ridge_grid": np.asarray(grid).tolist(), "ridge_ratio": ratios.mean(0).tolist(),
                               "ridge_ratio_worst": ratios.max(0).tolist(), "ridge_lambda_relative": float(grid[best])}


def choose_residual_weight(models: list[Any], folds: list[HeldOut], grid: np.ndarray = RESIDUAL_GRID,
                           objective: str = "mean") -> tuple[float, dict[str, Any]]:
    """The residual weight s with the lowest held-out D-step ratio to vel_pred (objective; one model a fold)."""
    ratios = np.zeros((len(folds), len(grid)))
    for i, (m, f) in enumerate(zip(models, folds, strict=True)):
        for j, s in enumerate(grid):
            m.calibration_ = replace(m.calibration_, residual_weight=float(s))
            pred, _ = m.rollout_batch(f.past, f.future.shape[1], return_var=False)
            ratios[i, j] = mean_error(pred, f.future) / f.vel_error
    best = _best(ratios, objective)
    return float(grid[best]), {"residual_grid": np.asarray(grid).tolist(), "residual_ratio": ratios.mean(0).tolist(),
                               "residual_ratio_worst": ratios.max(0).tolist(),
                               "residual_ratio_per_fold": ratios[:, best].tolist()}


def _held_out_z(models: list[Any], folds: list[HeldOut], n_windows: int, seed: int
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """abs(truth - sample mean) / sample sd, the sample sd, and the start window's speed and acceleration, per
    held-out coordinate."""
    z, sd_all, speed, accel = [], [], [], []
    for k, (m, f) in enumerate(zip(models, folds, strict=True)):
        past, truth = f.past[:n_windows], f.future[:n_windows]
        B, D, d = truth.shape
        s = m.sample(past, D, N_SAMPLES, seed=seed + k, noise=True).reshape(B, N_SAMPLES, D, d)
        sd = np.maximum(s.std(axis=1, ddof=1), 1e-12)
        z.append((np.abs(truth - s.mean(axis=1)) / sd).ravel())
        sd_all.append(sd.ravel())
        speed.append(np.repeat(window_speed(past), D * d))
        accel.append(np.repeat(window_accel(past), D * d))
    return np.concatenate(z), np.concatenate(sd_all), np.concatenate(speed), np.concatenate(accel)


def choose_variance_scale(models: list[Any], folds: list[HeldOut], n_windows: int, seed: int,
                          refs: tuple[float, float] = (1.0, 1.0), powers: np.ndarray = SPEED_POWERS,
                          accel_powers: np.ndarray = SPEED_POWERS) -> tuple[float, float, float, dict[str, Any]]:
    """(c0, p, q, info): the variance scale c0 g_v^p g_a^q whose 90 % intervals cover 90 % of held-out truth."""
    for m in models:
        m.calibration_ = replace(m.calibration_, variance_scale=1.0, variance_speed_power=0.0, variance_accel_power=0.0,
                                 variance_speed_ref=refs[0], variance_accel_ref=refs[1])
    z, sd, speed, accel = _held_out_z(models, folds, n_windows, seed)
    grid = [(float(p), float(q)) for p in powers for q in accel_powers]
    nll, c0s = [], []
    for p, q in grid:  # the truth's Gaussian NLL under N(sample mean, c0 g sd^2)
        g = speed_factor(speed, refs[0], p) * speed_factor(accel, refs[1], q)
        c0 = float(np.quantile(z / np.sqrt(g), 0.9) / Z90) ** 2
        c0s.append(c0)
        nll.append(float(np.mean(0.5 * np.log(2 * np.pi * c0 * g * sd**2) + 0.5 * z**2 / (c0 * g))))
    best = int(np.argmin(nll))
    (p, q), c0 = grid[best], c0s[best]
    passes = [{"variance_scale": 1.0, "variance_speed_power": 0.0, "variance_accel_power": 0.0,
               "coverage_90": float(np.mean(z <= Z90))}]
    for m in models:
        m.calibration_ = replace(m.calibration_, variance_scale=c0, variance_speed_power=p, variance_accel_power=q)
    z2 = _held_out_z(models, folds, n_windows, seed)[0]
    passes.append({"variance_scale": c0, "variance_speed_power": p, "variance_accel_power": q,
                   "coverage_90": float(np.mean(z2 <= Z90))})
    c0 *= float(np.quantile(z2, 0.9) / Z90) ** 2
    return c0, p, q, {"variance_passes": passes, "variance_powers": grid, "variance_power_nll": nll,
                      "variance_speed_ref": refs[0], "variance_accel_ref": refs[1]}


def fold_model(model: Any, train: list[np.ndarray], penalty: float | None) -> Any:
    """A GPDynamics of ``model``'s settings on ``train`` with its GP hyperparameters (and inducing windows):
    one posterior solve, no hyperparameter search."""
    g = model.gp_
    hyper = {"alpha1": g.alpha1_, "alpha2": g.alpha2_, "theta": np.array(g.theta_), "beta": g.beta_}
    inducing = None
    if model.gp == "sparse":  # normalised -> relative state units, re-normalised by the fold's encoding
        inducing = g.inducing_ * model.in_scale_ + model.in_mean_
    m = type(model)(**{**model.get_config(), "calibrate": False})
    return m._fit_core(train, penalty, (hyper, inducing))


def _progress(model: Any, total: int) -> Any:
    """A tqdm bar (with its ETA) over the calibration's steps when the model's GP is verbose."""
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="calibration (fold posteriors, s, c)", unit="step",
                disable=not model.gp_options.get("verbose"))


def calibrate(model: Any, trajs: list[np.ndarray], groups: Sequence[Any] | None) -> None:
    """GPDynamics.fit with ``calibrate``: the ridge penalty, then the fit, then s and c (see the module)."""
    held = group_folds(len(trajs), groups, model.calibration_folds, model.seed)
    folds = [HeldOut(trajs, h, model.history, model.calibration_horizon, model.calibration_windows, model.seed + k)
             for k, h in enumerate(held)]
    folds = [f for f in folds if f.ok]
    if not folds:
        raise InputError(f"calibrate=True needs held-out trajectories of at least {model.history} + "
                         f"{model.calibration_horizon} frames; give longer trajectories or a smaller "
                         "calibration_horizon")
    info: dict[str, Any] = {"n_folds": len(folds), "grouped": groups is not None,
                            "objective": model.calibration_objective,
                            "held_out_groups": [sorted({str(groups[i]) for i in h}) for h in held] if groups else None}
    penalty = None
    clock = [time.perf_counter()]

    def lap() -> float:  # seconds since the last lap
        clock.append(time.perf_counter())
        return clock[-1] - clock[-2]

    if model.mean == "linear":
        ridge_objective = "worst" if model.calibration_objective == "balanced" else model.calibration_objective
        penalty, info_r = choose_ridge(folds, model.history, CALIBRATION_RIDGE_GRID, ridge_objective)
        info.update(info_r)
    times = {"ridge": lap()}
    model._fit_core(trajs, penalty=penalty)
    times["full_fit"] = lap()
    with _progress(model, len(folds) + 2) as bar:
        models = []
        for f in folds:
            models.append(fold_model(model, f.train, penalty))
            bar.update()
        times["fold_posteriors"] = lap()
        with threadpool_limits(limits=1):  # small batched rollouts: threaded BLAS only adds overhead here
            s, info_s = choose_residual_weight(models, folds, objective=model.calibration_objective)
        times["residual_weight"] = lap()
        bar.update()
        for m in models:
            m.calibration_ = replace(m.calibration_, residual_weight=s)
        windows = make_windows(trajs, model.history, 1, n_windows=None, seed=0).past
        refs = (max(float(np.median(window_speed(windows))), 1e-12),
                max(float(np.median(window_accel(windows))), 1e-12))
        with threadpool_limits(limits=1):
            c, p, q, info_c = choose_variance_scale(
                models, folds, min(30, max(2, model.calibration_windows // 2)), model.seed, refs,
                SPEED_POWERS if model.history >= 2 else np.zeros(1),
                SPEED_POWERS if model.history >= 3 else np.zeros(1))
        times["variance_scale"] = lap()
        bar.update()
    info["time_s"] = times
    info.update(info_s, **info_c, residual_weight=s, variance_scale=c, variance_speed_power=p, variance_accel_power=q)
    model.calibration_ = Calibration(residual_weight=s, variance_scale=c, variance_speed_power=p,
                                     variance_speed_ref=refs[0], variance_accel_power=q, variance_accel_ref=refs[1],
                                     info=info)
