"""GPDynamics: the trajectory GP applied to trajectories (the paper's learned dynamics, eq. 4).

A window of the last T states is mapped to the next state:

    s_{t+1} = m0(w) + r(w) + out_mean + out_scale * f(x),   x = (w - r(w) - in_mean) / in_scale

- the window encoding (:mod:`humanpred.dynamics.encoding`): r(w) = 0 (``"absolute"``, the paper) or s_t
  (``"relative"``), then per-dimension normalisation;
- the prior mean m0 (:mod:`humanpred.dynamics.means`): ``"zero"`` (the paper: m0 = 0, outputs centred),
  ``"constant_velocity"`` or ``"linear"`` (outputs scaled but not centred: far from its data f -> 0 and the
  prediction is the prior's, not the average training motion). Here m0 enters relative to r(w);
- f: a :class:`~humanpred.gp.exact.TrajectoryGP` (``gp="exact"``) or the inducing-point
  ``SparseTrajectoryGP`` (``gp="sparse"``) on the residual;
- with ``calibrate=True`` (:mod:`humanpred.dynamics.calibration`) the residual is weighted,
  m0 + r + s (out_mean + out_scale f), and the rollout and sampling variances are scaled by c
  (:class:`~humanpred.dynamics.calibration_value.Calibration`, and the linear prior's ridge penalty), chosen
  by held-out-group cross-validation on the training trajectories.

The one-step map and its derivatives are :class:`~humanpred.dynamics.gp_next.GPNextState`, the base class;
the model file is :mod:`humanpred.dynamics.gp_file`. This module holds the settings, the fit, the rollouts
(eq. 4) and sampling.
"""

from __future__ import annotations

import copy
import inspect
import os
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

import humanpred.dynamics.calibration as cal
from humanpred.data.windows import check_trajectories, make_windows
from humanpred.dynamics.calibration_value import Calibration
from humanpred.dynamics.encoding import WindowEncoding, check_window_encoding
from humanpred.dynamics.gp_file import read_dynamics, sparse_gp_class, windows_record, write_dynamics
from humanpred.dynamics.gp_next import GPNextState
from humanpred.dynamics.means import PRIOR_MEANS, AffineMean, fit_prior_mean
from humanpred.errors import InputError, UnknownNameError
from humanpred.gp.exact import TrajectoryGP

__all__ = ["ALPHA1_MAX", "GPDynamics", "GP_KINDS"]

GP_KINDS = ("exact", "sparse")
#: Upper bound of alpha1 (normalised output units: the targets have unit RMS) with a prior mean: the default
#: TrajectoryGP bound (1e4 x the target variance) lets alpha1 reach a high-amplitude regressor that extrapolates
#: instead of reverting to the prior; 10 keeps the GP's prior variance within an order of magnitude of the data's.
ALPHA1_MAX = 10.0


class GPDynamics(GPNextState):
    """Next-state model s_{t+1} = f(s_{t-T+1..t}) learned by a trajectory GP (see the module docstring).

    Args:
        history: T, the number of past states in a window.
        window_encoding: ``"absolute"`` (default, as in the paper) or ``"relative"`` (on the paper's synthetic
            data relative rollouts drift, they cannot know the level: benchmarks/representation_choice.py,
            results/representation_choice.json).
        normalize: per-dimension standardisation of GP inputs and outputs.
        max_windows: GP training windows drawn (seeded, at random start indices), for either GP; None: every
            window. The exact GP costs max_windows^3, the sparse GP about linearly in them. The ``"linear"``
            prior mean is fitted on all windows.
        seed: seed of the window draw.
        optimize: maximise the marginal likelihood (eq. 6) in fit; False keeps ``gp_options``' values.
        gp_options: keyword arguments for the GP (e.g. ``optimizer``, ``max_iter``, ``bounds``).
        mean: prior mean, one of ``"zero"`` (the paper), ``"constant_velocity"``, ``"linear"``.
        gp: ``"exact"`` (TrajectoryGP) or ``"sparse"`` (SparseTrajectoryGP with ``n_inducing`` windows).
        n_inducing: M, inducing windows of the sparse GP.
        calibrate: choose the residual weight, the variance scale and (``mean="linear"``) the prior's ridge
            penalty by held-out-group cross-validation (:mod:`humanpred.dynamics.calibration`); False: s = c = 1.
        calibration_folds: folds of that cross-validation (groups or trajectories held out together); None:
            every group its own fold (without groups, 5 parts of the trajectories).
        calibration_objective: ``"mean"`` (mean held-out ratio to constant velocity), ``"worst"`` (the
            worst held-out fold's), ``"guarded"`` (the mean, among the choices whose worst fold is <= 1) or
            ``"balanced"`` (the average of the mean and the worst fold's), see :mod:`humanpred.dynamics.calibration`.
        calibration_horizon: D of its held-out rollouts (steps).
        calibration_windows: held-out windows per fold for the mean (half of them, at most 30, for the variance).

    Learned (after fit): ``dim_`` (d), ``gp_``, ``encoding_``, ``prior_`` (AffineMean or None), ``in_mean_``,
    ``in_scale_``, ``out_mean_``, ``out_scale_`` (d,), ``n_windows_``, ``calibration_`` (a
    :class:`~humanpred.dynamics.calibration_value.Calibration`: the residual weight s, the variance scale c0,
    its speed and acceleration powers and references, and how they were chosen; ``Calibration()`` without
    calibration), ``extra_`` (a loaded file's metadata; {} after fit).
    """

    def __init__(
        self,
        history: int = 10,
        window_encoding: str = "absolute",
        normalize: bool = True,
        max_windows: int | None = 1000,
        seed: int = 0,
        optimize: bool = True,
        gp_options: dict[str, Any] | None = None,
        mean: str = "zero",
        gp: str = "exact",
        n_inducing: int = 500,
        calibrate: bool = False,
        calibration_folds: int | None = 5,
        calibration_horizon: int = 30,
        calibration_windows: int = 60,
        calibration_objective: str = "mean",
    ) -> None:
        check_window_encoding(window_encoding)
        if mean not in PRIOR_MEANS:
            raise UnknownNameError("prior mean", str(mean), PRIOR_MEANS)
        if gp not in GP_KINDS:
            raise UnknownNameError("GP kind", str(gp), GP_KINDS)
        if history < 1:
            raise InputError(f"history must be >= 1, got {history}")
        if max_windows is not None and max_windows < 2:
            raise InputError(f"max_windows must be >= 2 (or None: all windows), got {max_windows}")
        if n_inducing < 1:
            raise InputError(f"n_inducing must be >= 1, got {n_inducing}")
        cal.check_settings(calibration_folds, calibration_horizon, calibration_windows, calibration_objective)
        self.history = int(history)
        self.window_encoding = window_encoding
        self.normalize = bool(normalize)
        self.max_windows = None if max_windows is None else int(max_windows)
        self.seed = int(seed)
        self.optimize = bool(optimize)
        self.gp_options = dict(gp_options or {})
        self.mean, self.gp, self.n_inducing = mean, gp, int(n_inducing)
        self.calibrate = bool(calibrate)
        self.calibration_folds = None if calibration_folds is None else int(calibration_folds)
        self.calibration_horizon, self.calibration_windows = int(calibration_horizon), int(calibration_windows)
        self.calibration_objective = calibration_objective
        self.calibration_ = Calibration()
        self.gp_: Any = None
        self.dim_: int | None = None
        self.prior_: AffineMean | None = None
        self.encoding_: WindowEncoding | None = None
        self.n_windows_: int | None = None
        self.training_windows_: dict[str, Any] | None = None
        self.extra_: dict[str, Any] = {}

    def _new_gp(self) -> Any:
        opts = dict(self.gp_options)
        cls = sparse_gp_class() if self.gp == "sparse" else TrajectoryGP
        takes_bounds = "bounds" in inspect.signature(cls).parameters
        if self.mean != "zero" and self.optimize and takes_bounds:  # see ALPHA1_MAX
            bounds = dict(opts.get("bounds") or {})
            bounds.setdefault("alpha1", (1e-4, ALPHA1_MAX))
            opts["bounds"] = bounds
        if self.gp == "sparse":
            return cls(n_inducing=self.n_inducing, **opts)
        return cls(**opts)

    # ---- fitting --------------------------------------------------------------------------------
    def fit(self, trajectories: Sequence[np.ndarray], groups: Sequence[Any] | None = None) -> GPDynamics:
        """Fit on a list of (n_frames_i, d) trajectories; windows of T + 1 frames are drawn from them.

        groups: one label per trajectory (e.g. its motion class), used only with ``calibrate``: the
        cross-validation holds out whole groups (without groups, or with one, whole trajectories)."""
        trajs = check_trajectories(trajectories, min_length=self.history + 1)
        self.calibration_, self.extra_ = Calibration(), {}
        if not self.calibrate:
            return self._fit_core(trajs)
        cal.calibrate(self, trajs, groups)  # fits self (with the chosen ridge penalty), then s and c
        return self

    def _fit_core(self, trajs: list[np.ndarray], penalty: float | None = None,
                  fixed_gp: tuple[dict[str, Any], np.ndarray | None] | None = None) -> GPDynamics:
        """The fit itself: prior (ridge ``penalty`` fixed if given), encoding, GP. ``fixed_gp`` =
        (hyperparameters, inducing windows in relative state units or None) reuses them without optimising."""
        win = make_windows(trajs, self.history, 1, n_windows=self.max_windows, seed=self.seed)
        if len(win) < 2:
            raise InputError(
                f"only {len(win)} training window(s) of {self.history + 1} frames; give longer or more "
                "trajectories"
            )
        past, nxt = win.past, win.future[:, 0, :]
        self.training_windows_ = windows_record(past, nxt)
        if self.mean == "linear":  # the closed-form prior sees every window, the GP perhaps a subset
            full = win if self.max_windows is None else make_windows(trajs, self.history, 1, n_windows=None,
                                                                     seed=self.seed)
            self.prior_ = fit_prior_mean("linear", full.past, full.future[:, 0, :], penalty)
        else:
            self.prior_ = fit_prior_mean(self.mean, past, nxt)
        self.dim_ = past.shape[2]
        enc = WindowEncoding(self.window_encoding, self.normalize, center_outputs=self.prior_ is None)
        self.encoding_ = enc
        raw = nxt - self._offset(past)
        enc.fit(past, raw)
        gp = self._new_gp()
        X, Y = enc.encode(past), enc.targets(past, raw)
        if fixed_gp is None:
            self.gp_ = gp.fit(X, Y, optimize=self.optimize)
        else:
            hyper, inducing = fixed_gp
            for k, v in hyper.items():
                setattr(gp, k, v)
            if inducing is None:
                self.gp_ = gp.fit(X, Y, optimize=False)
            else:
                self.gp_ = gp.fit(X, Y, optimize=False, inducing=(inducing - enc.in_mean_) / enc.in_scale_)
        self.n_windows_ = len(win)
        return self

    def goal_informed(self) -> GPDynamics:
        """The model eq. (5) and goal inference use: this one with the full GP residual (s = 1).

        Calibration's residual weight s protects the goal-free rollout (eq. 4), whose errors grow over the
        horizon; with a goal the trajectory is pinned at both ends and the GP's learned shape of the motion
        helps (benchmarks/generalisation.py, results/generalisation_sparse_arm_guarded.json). A shallow copy
        sharing the fitted GP; ``self`` when s is already 1.
        """
        if self.calibration_.residual_weight == 1.0:
            return self
        view = copy.copy(self)
        view.calibration_ = replace(self.calibration_, residual_weight=1.0)
        return view

    def rollout(self, past: np.ndarray, steps: int, return_var: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """Multistep prediction with the mean (eq. 4): each predicted state joins the window.

        Args:
            past: (T', d) observed states, T' >= T (the last T are used).
            steps: D, number of states to predict.
            return_var: also the variance (False skips it, and the GP's triangular solves with it).

        Returns:
            mean (D, d) in state units; var (D,) the GP variance of each step's window (eq. 3) times the
            variance scale c (1 unless calibrated), or None.
        """
        mean, var = self.rollout_batch(np.asarray(past, dtype=np.float64)[None], steps, return_var)
        return mean[0], (None if var is None else var[0])

    def rollout_batch(self, pasts: np.ndarray, steps: int,
                      return_var: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """:meth:`rollout` for B windows at once: pasts (B, T', d) -> mean (B, D, d), var (B, D) or None.

        The mean does not depend on the variance, so the D steps run with the mean only and the variance of
        all B * D windows is computed afterwards in one batched call (one triangular solve with B * D
        right-hand sides instead of D solves)."""
        if int(steps) != steps or steps < 1:
            raise InputError(f"steps must be a positive integer, got {steps!r}")
        w = pasts_w = self._check(pasts).copy()
        B, T, d = w.shape
        means = np.empty((B, int(steps), d))
        inputs = np.empty((int(steps), B, T, d)) if return_var else None
        mean_of = self.gp_.mean_unchecked  # the windows are checked above and stay finite
        for k in range(int(steps)):
            x = self._encode(w)
            if inputs is not None:
                inputs[k] = x
            nxt = self._decode(w, mean_of(x))
            means[:, k] = nxt
            w = np.concatenate([w[:, 1:], nxt[:, None]], axis=1)  # eq. (4)
        if inputs is None:
            return means, None
        _, var = self.gp_.predict(inputs.reshape(-1, T, d), return_var=True)
        return means, self.calibration_.rollout_scale(pasts_w)[:, None] * var.reshape(int(steps), B).T

    def sample(self, past: np.ndarray, steps: int, n: int, seed: int = 0, noise: bool = False) -> np.ndarray:
        """n stochastic rollouts: each next state drawn from N(mean, c var out_scale^2) (eq. 4 sampled).

        With ``noise`` the observation noise 1/beta is added to the latent variance (the predictive of a
        measured next state, what calibration against recorded motion needs); c is the variance scale.
        past may be (B, T', d): then the B * n rollouts come window by window (rows b * n ... b * n + n - 1).

        Returns:
            (n, D, d) (or (B * n, D, d)) sampled future states in state units.
        """
        if n < 1:
            raise InputError(f"n must be >= 1, got {n}")
        rng = np.random.default_rng(seed)
        w = np.repeat(self._check(past), n, axis=0)
        extra = 1.0 / self.gp_.beta_ if noise else 0.0
        c = self.calibration_.rollout_scale(w)  # the variance scale, set by each rollout's observed window
        out = []
        for _ in range(int(steps)):
            mean, v = self.predict_next(w)
            sd = np.sqrt(c * (v + extra))[:, None] * self.out_scale_
            nxt = mean + sd * rng.standard_normal(mean.shape)
            out.append(nxt)
            w = np.concatenate([w[:, 1:], nxt[:, None]], axis=1)
        return np.stack(out, axis=1)

    # ---- persistence (humanpred.dynamics.gp_file) ----------------------------------------------------
    def save(self, path: str | os.PathLike[str], extra: dict[str, Any] | None = None) -> Path:
        """Write npz + JSON header (no pickle). ``extra`` is stored as JSON metadata (e.g. fps)."""
        return write_dynamics(self, path, extra)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> GPDynamics:
        """Read a file written by :meth:`save`; ``.extra_`` holds its metadata. ModelFileError for a missing,
        damaged or inconsistent file, or one of another format version than
        :data:`~humanpred.dynamics.gp_file.DYNAMICS_FORMAT_VERSION` (refit it)."""
        return read_dynamics(cls, path)

    def get_config(self) -> dict[str, Any]:
        """The ``__init__`` settings as a JSON-serialisable dict (a model file's ``config``)."""
        return {
            "history": self.history,
            "window_encoding": self.window_encoding,
            "normalize": self.normalize,
            "max_windows": self.max_windows,
            "seed": self.seed,
            "optimize": self.optimize,
            "gp_options": {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in self.gp_options.items()},
            "mean": self.mean,
            "gp": self.gp,
            "n_inducing": self.n_inducing,
            "calibrate": self.calibrate,
            "calibration_folds": self.calibration_folds,
            "calibration_horizon": self.calibration_horizon,
            "calibration_windows": self.calibration_windows,
            "calibration_objective": self.calibration_objective,
        }
