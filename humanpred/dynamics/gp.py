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
  m0 + r + s (out_mean + out_scale f), and the rollout and sampling variances are scaled by c, s and c (and the
  linear prior's ridge penalty) chosen by held-out-group cross-validation on the training trajectories.

All maps are affine in the window, so the gradients that trajectory optimisation needs pass through them
exactly (the prior's constant gradient added to the GP's).
"""

from __future__ import annotations

import copy
import inspect
import json
import os
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import humanpred.dynamics.calibration as cal
from humanpred._io import NPZ_READ_ERRORS, atomic_savez, check_format, read_npz_header
from humanpred.data.windows import check_trajectories, make_windows
from humanpred.dynamics.encoding import WINDOW_ENCODINGS, WindowEncoding, check_window_encoding
from humanpred.dynamics.means import PRIOR_MEANS, AffineMean, fit_prior_mean
from humanpred.errors import (
    HumanPredDeprecationWarning,
    HumanPredError,
    InputError,
    MissingDependencyError,
    ModelFileError,
    NotFittedError,
    UnknownNameError,
)
from humanpred.gp.exact import GP_FORMAT, GP_FORMAT_VERSION, TrajectoryGP

STATE_REPRESENTATIONS = WINDOW_ENCODINGS  # deprecated name of the window encodings (kept for one release)
GP_KINDS = ("exact", "sparse")
DYNAMICS_FORMAT = "humanpred.gp_dynamics"
DYNAMICS_FORMAT_VERSION = 3  # 3: calibration; 2: prior mean, GP kind; older files load (s = c = 1, no prior)
#: Upper bound of alpha1 (normalised output units: the targets have unit RMS). The default TrajectoryGP bound
#: (1e4 x the target variance) let alpha1 run to it, a high-amplitude regressor that extrapolates instead of
#: reverting to the prior; 10 keeps the GP's prior variance within an order of magnitude of the data's.
ALPHA1_MAX = 10.0


def _sparse_gp_class() -> Any:
    try:
        from humanpred.gp.sparse import SparseTrajectoryGP
    except ImportError as exc:
        raise MissingDependencyError(f"gp='sparse' needs humanpred.gp.sparse.SparseTrajectoryGP ({exc})") from exc
    return SparseTrajectoryGP


class GPDynamics:
    """Next-state model s_{t+1} = f(s_{t-T+1..t}) learned by a trajectory GP (see the module docstring).

    Args:
        history: T, the number of past states in a window.
        window_encoding: ``"absolute"`` (default, as in the paper) or ``"relative"``. On the paper's synthetic
            data absolute wins at every training size (benchmarks/representation_choice.py): relative
            rollouts drift, they cannot know the level.
        normalize: per-dimension standardisation of GP inputs and outputs.
        max_windows: exact-GP training windows drawn (seeded, at random start indices); the exact GP costs
            max_windows^3. The sparse GP and the ``"linear"`` prior mean are fitted on all windows.
        seed: seed of the window draw.
        optimize: maximise the marginal likelihood (eq. 6) in fit; False keeps ``gp_options``' values.
        gp_options: keyword arguments for the GP (e.g. ``optimizer``, ``max_iter``, ``bounds``).
        mean: prior mean, one of ``"zero"`` (the paper), ``"constant_velocity"``, ``"linear"``.
        gp: ``"exact"`` (TrajectoryGP) or ``"sparse"`` (SparseTrajectoryGP with ``n_inducing`` windows).
        n_inducing: M, inducing windows of the sparse GP.
        representation: deprecated alias of ``window_encoding``.
        calibrate: choose the residual weight, the variance scale and (``mean="linear"``) the prior's ridge
            penalty by held-out-group cross-validation (:mod:`humanpred.dynamics.calibration`); False: s = c = 1.
        calibration_folds: folds of that cross-validation (groups or trajectories held out together).
        calibration_objective: ``"mean"`` (mean held-out ratio to constant velocity), ``"worst"`` (the
            worst held-out fold's) or ``"guarded"`` (the mean, among the choices whose worst fold is <= 1), see
            :mod:`humanpred.dynamics.calibration`.
        calibration_horizon: D of its held-out rollouts (steps).
        calibration_windows: held-out windows per fold for the mean (half of them, at most 30, for the variance).

    Learned (after fit): ``dim_`` (d), ``gp_``, ``encoding_``, ``prior_`` (AffineMean or None), ``in_mean_``,
    ``in_scale_``, ``out_mean_``, ``out_scale_`` (d,), ``n_windows_``, ``residual_weight_`` (s),
    ``variance_scale_`` (c0), ``variance_speed_power_`` (p), ``variance_speed_ref_`` (v_ref, state units per
    frame), ``variance_accel_power_`` (q), ``variance_accel_ref_`` (a_ref, per frame^2), ``calibration_`` (how
    they were chosen, a JSON-serialisable dict; {} without).
    """

    def __init__(
        self,
        history: int = 10,
        window_encoding: str = "absolute",
        normalize: bool = True,
        max_windows: int = 1000,
        seed: int = 0,
        optimize: bool = True,
        gp_options: dict[str, Any] | None = None,
        mean: str = "zero",
        gp: str = "exact",
        n_inducing: int = 500,
        representation: str | None = None,
        calibrate: bool = False,
        calibration_folds: int = 5,
        calibration_horizon: int = 30,
        calibration_windows: int = 60,
        calibration_objective: str = "mean",
    ) -> None:
        if representation is not None:
            warnings.warn("GPDynamics(representation=) is now GPDynamics(window_encoding=); the old name goes "
                          "in the next release", HumanPredDeprecationWarning, stacklevel=2)
            window_encoding = representation
        check_window_encoding(window_encoding)
        if mean not in PRIOR_MEANS:
            raise UnknownNameError("prior mean", str(mean), PRIOR_MEANS)
        if gp not in GP_KINDS:
            raise UnknownNameError("GP kind", str(gp), GP_KINDS)
        if history < 1:
            raise InputError(f"history must be >= 1, got {history}")
        if max_windows < 2:
            raise InputError(f"max_windows must be >= 2, got {max_windows}")
        if n_inducing < 1:
            raise InputError(f"n_inducing must be >= 1, got {n_inducing}")
        cal.check_settings(calibration_folds, calibration_horizon, calibration_windows, calibration_objective)
        self.history = int(history)
        self.window_encoding = window_encoding
        self.normalize = bool(normalize)
        self.max_windows = int(max_windows)
        self.seed = int(seed)
        self.optimize = bool(optimize)
        self.gp_options = dict(gp_options or {})
        self.mean, self.gp, self.n_inducing = mean, gp, int(n_inducing)
        self.calibrate, self.calibration_folds = bool(calibrate), int(calibration_folds)
        self.calibration_horizon, self.calibration_windows = int(calibration_horizon), int(calibration_windows)
        self.calibration_objective = calibration_objective
        cal.reset(self)  # the calibration state (cal.STATE) and calibration_
        self.gp_: Any = None
        self.dim_: int | None = None
        self.prior_: AffineMean | None = None
        self.encoding_: WindowEncoding | None = None

    @property
    def representation(self) -> str:
        """Deprecated alias of ``window_encoding``."""
        warnings.warn("GPDynamics.representation is now GPDynamics.window_encoding", HumanPredDeprecationWarning,
                      stacklevel=2)
        return self.window_encoding

    # ---- the affine maps (encoding + prior) --------------------------------------------------------
    def _offset(self, windows: np.ndarray) -> np.ndarray:
        """The prior relative to the encoding's reference, m0(w) - r(w): (B, d) (0 for mean="zero")."""
        if self.prior_ is None:
            return np.zeros((windows.shape[0], windows.shape[2]))
        return self.prior_(windows) - self.encoding_.reference(windows)

    def _encode(self, windows: np.ndarray) -> np.ndarray:
        return self.encoding_.encode(windows)

    def _decode(self, windows: np.ndarray, y: np.ndarray) -> np.ndarray:
        out = self.encoding_.decode(windows, self.residual_weight_ * y)  # s weights the GP residual
        return out if self.prior_ is None else out + self._offset(windows)

    # normalisation arrays (d,) in state units, None before fit (read by trajopt, the viewer and tests)
    in_mean_ = property(lambda self: None if self.encoding_ is None else self.encoding_.in_mean_)
    in_scale_ = property(lambda self: None if self.encoding_ is None else self.encoding_.in_scale_)
    out_mean_ = property(lambda self: None if self.encoding_ is None else self.encoding_.out_mean_)
    out_scale_ = property(lambda self: None if self.encoding_ is None else self.encoding_.out_scale_)

    def _new_gp(self) -> Any:
        opts = dict(self.gp_options)
        cls = _sparse_gp_class() if self.gp == "sparse" else TrajectoryGP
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
        cal.reset(self)
        if not self.calibrate:
            return self._fit_core(trajs)
        cal.calibrate(self, trajs, groups)  # fits self (with the chosen ridge penalty), then s and c
        return self

    def _fit_core(self, trajs: list[np.ndarray], penalty: float | None = None,
                  fixed_gp: tuple[dict[str, Any], np.ndarray | None] | None = None) -> GPDynamics:
        """The fit itself: prior (ridge ``penalty`` fixed if given), encoding, GP. ``fixed_gp`` =
        (hyperparameters, inducing windows in relative state units or None) reuses them without optimising."""
        n_win = None if self.gp == "sparse" else self.max_windows
        win = make_windows(trajs, self.history, 1, n_windows=n_win, seed=self.seed)
        if len(win) < 2:
            raise InputError(
                f"only {len(win)} training window(s) of {self.history + 1} frames; give longer or more "
                "trajectories"
            )
        past, nxt = win.past, win.future[:, 0, :]
        if self.mean == "linear":  # the closed-form prior sees every window, the exact GP a subset
            full = make_windows(trajs, self.history, 1, n_windows=None, seed=self.seed)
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

    @property
    def is_fitted(self) -> bool:
        return self.gp_ is not None

    def _check(self, windows: np.ndarray) -> np.ndarray:
        if self.gp_ is None:
            raise NotFittedError("this GPDynamics is not fitted yet; call fit(trajectories) first")
        try:
            w = np.asarray(windows, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError("past states must be numeric") from None
        if w.ndim == 2:
            w = w[None]
        if w.ndim != 3 or w.shape[2] != self.dim_ or w.shape[1] < self.history:
            raise InputError(
                f"past states have shape {np.shape(windows)}; expected (T, d) or (B, T, d) with "
                f"T >= {self.history} and d = {self.dim_}"
            )
        if not np.all(np.isfinite(w)):
            raise InputError("past states contain NaN or inf")
        return w[:, -self.history :, :]

    # ---- prediction ------------------------------------------------------------------------------
    def predict_next(self, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One step: windows (B, T, d) -> next-state mean (B, d) (eq. 2) and GP variance (B,) (eq. 3).

        The variance is the GP's latent variance in normalised output units (dimensionless, as in
        eq. 3); multiply by ``out_scale_**2`` for a per-dimension variance in state units.
        """
        w = self._check(windows)
        y, v = self.gp_.predict(self._encode(w), return_var=True)
        return self._decode(w, y), v

    def predict_next_with_gradients(
        self, windows: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Next-state mean and variance with their gradients w.r.t. the window.

        Args:
            windows: (B, T, d) in state units.

        Returns:
            mean (B, d); var (B,); dmean (B, d, T, d) with dmean[b, i, t, j] = d mean_i / d window[t, j];
            dvar (B, T, d).
        """
        w = self._check(windows)
        y, v, dy, dv = self.gp_.predict_with_gradients(self._encode(w))
        return self._decode(w, y), v, self._mean_gradient(dy), self.encoding_.input_gradient(dv)

    def predict_next_mean_jacobian(self, windows: np.ndarray, dtype: type | str = "auto"
                                   ) -> tuple[np.ndarray, np.ndarray]:
        """The next-state mean (B, d) and dmean (B, d, T, d) of :meth:`predict_next_with_gradients` alone, for
        a solver's curvature model: no variance, and the GP's O(B N d T d) product in ``dtype`` (np.float32:
        about half the time; np.float64: the same values; "auto": float32 where the GP's weights keep its
        rounding <= 1e-4 relative, see :meth:`humanpred.gp.TrajectoryGP.predict_mean_jacobian`)."""
        w = self._check(windows)
        y, dy = self.gp_.predict_mean_jacobian(self._encode(w), dtype)
        return self._decode(w, y), self._mean_gradient(dy)

    def _mean_gradient(self, dy: np.ndarray) -> np.ndarray:
        """d mean / d window (B, d, T, d) in state units from the GP's d y / d x (B, d, T, d)."""
        dmean = self.encoding_.output_gradient(self.residual_weight_ * dy)  # through x(w) and r(w); s of _decode
        if self.prior_ is not None:  # d(m0 - r)/dw: r's term cancels the one output_gradient added
            dmean += self.prior_.gradient(len(dy))
            if self.window_encoding == "relative":
                dmean[:, :, -1, :] -= np.eye(self.dim_)[None]
        return dmean

    def predict_next_vjp(self, windows: np.ndarray, cotangent: Callable[[np.ndarray, np.ndarray], np.ndarray]
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`predict_next_with_gradients` with the mean's gradient contracted: mean (B, d), var (B,),
        sum_i rho[b, i] dmean[b, i] (B, T, d) and dvar (B, T, d), where rho = cotangent(mean, var) (B, d) may
        depend on the prediction (eq. (5)'s residuals). Without the (B, d, T, d) Jacobian: O(B N (d + T d))
        instead of O(B N d T d) for N training (or inducing) windows."""
        w = self._check(windows)
        out: dict[str, np.ndarray] = {}
        s_out = self.residual_weight_ * self.encoding_.out_scale_

        def rho_gp(y: np.ndarray, v: np.ndarray) -> np.ndarray:  # the cotangent of the GP's normalised mean
            out["mean"] = self._decode(w, y)
            out["rho"] = np.asarray(cotangent(out["mean"], v), dtype=np.float64)
            return out["rho"] * s_out

        _, v, gy, dv = self.gp_.predict_with_vjp(self._encode(w), rho_gp)
        g = self.encoding_.input_gradient(gy)
        rho, relative = out["rho"], self.window_encoding == "relative"
        if self.prior_ is not None:  # as predict_next_with_gradients: the prior's A, and r's term cancelled
            g += np.einsum("bi,iuj->buj", rho, self.prior_.A)
        elif relative:  # decode adds r(w) = w[-1]
            g[:, -1, :] += rho
        return out["mean"], v, g, self.encoding_.input_gradient(dv)

    def variance_curvature(self, var: np.ndarray) -> np.ndarray:
        """A PSD model of the latent variance's curvature in the window, per coordinate: (B, d, T, T) in
        state units, from the variances var (B,) the windows were predicted with.

        d^2 var / dx^2 = 2 diag(w) k*^T C^-1 k* - 2 sum_i P_i (w d_i)(w d_i)^T - 2 dk*^T C^-1 dk*  (x the
        normalised window, d_i = x - x_i, P = (C^-1 k*) k*); this is its first term, 2 w_f (a1 - var), the
        diagonal the kernel's own curvature gives (the others are O(N^2 T d) a window and largely cancel it:
        measured 0.28x of it on the diagonal on HDM05 eq. (5) windows, min / max eigenvalue ratio ~ -0.02), chained
        through the encoding: E^T diag(h_j) E / in_scale_j^2 for coordinate j."""
        if self.gp_ is None:
            raise NotFittedError("this GPDynamics is not fitted yet; call fit(trajectories) first")
        T, d = self.history, self.dim_
        h = 2.0 * self.gp_.ard_weights().reshape(T, d)[None] * np.maximum(self.gp_.alpha1_ - var, 0.0)[:, None, None]
        h = h / self.encoding_.in_scale_**2  # (B, T, d)
        E = self.encoding_.time_matrix(T)
        EE = (E[:, :, None] * E[:, None, :]).reshape(T, T * T)  # EE[t, (u, v)] = E[t, u] E[t, v]
        return (h.transpose(0, 2, 1) @ EE).reshape(len(h), d, T, T)  # one BLAS product, not a 3-operand einsum

    def goal_informed(self) -> GPDynamics:
        """The model eq. (5) and goal inference use: this one with the full GP residual (s = 1).

        Calibration's residual weight s protects the goal-free rollout (eq. 4), whose errors grow over the
        horizon; with a goal the trajectory is pinned at both ends and the GP's learned shape of the motion
        helps: on HDM05 left-out classes (arm, sparse GP, benchmarks/generalisation.py) gp_trajopt / lin_pred
        was below 1 on all 9 classes uncalibrated (mean 0.43), while with eq. (5) on the calibrated s = 0 the
        hop class rose to 1.13 (6 windows; 1.03 on 16 with the constant-velocity prior), and 0.65 with this
        view (benchmarks/results/generalisation_sparse_arm_guarded.json). A shallow copy sharing the fitted
        GP; ``self`` when s is already 1.
        """
        if self.residual_weight_ == 1.0:
            return self
        view = copy.copy(self)
        view.residual_weight_ = 1.0
        return view

    def rollout(self, past: np.ndarray, steps: int, return_var: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """Multistep prediction with the mean (eq. 4): each predicted state joins the window.

        Args:
            past: (T', d) observed states, T' >= T (the last T are used).
            steps: D, number of states to predict.
            return_var: also the variance (False skips it: the mean-only path is about 10x faster).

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
        mean_of = self.gp_.predict
        if hasattr(self.gp_, "mean_unchecked"):  # the windows are checked above and stay finite
            self.gp_.predict(self._encode(w[:1]))  # refactorises if hyperparameters were set by hand
            mean_of = self.gp_.mean_unchecked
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
        return means, cal.rollout_scale(self, pasts_w)[:, None] * var.reshape(int(steps), B).T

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
        c = cal.rollout_scale(self, w)  # the variance scale, set by each rollout's observed window
        out = []
        for _ in range(int(steps)):
            mean, v = self.predict_next(w)
            sd = np.sqrt(c * (v + extra))[:, None] * self.out_scale_
            nxt = mean + sd * rng.standard_normal(mean.shape)
            out.append(nxt)
            w = np.concatenate([w[:, 1:], nxt[:, None]], axis=1)
        return np.stack(out, axis=1)

    # ---- persistence ---------------------------------------------------------------------------
    def save(self, path: str | os.PathLike[str], extra: dict[str, Any] | None = None) -> Path:
        """Write npz + JSON header (no pickle). ``extra`` is stored as JSON metadata (e.g. fps)."""
        if self.gp_ is None:
            raise NotFittedError("nothing to save: call fit first")
        gp_json, gp_arrays = self.gp_.state_dict()
        header = {
            "format": DYNAMICS_FORMAT,
            "format_version": DYNAMICS_FORMAT_VERSION,
            "config": self.get_config(),
            "dim": self.dim_,
            "n_windows": self.n_windows_,
            "gp": gp_json,
            "prior": None if self.prior_ is None else {"name": self.prior_.name, "info": self.prior_.info},
            "calibration": cal.to_header(self),
            "extra": extra or {},
        }
        arrays = {f"gp__{k}": v for k, v in gp_arrays.items()}
        arrays.update(in_mean=self.in_mean_, in_scale=self.in_scale_, out_mean=self.out_mean_,
                      out_scale=self.out_scale_)
        if self.prior_ is not None:
            arrays.update(prior_A=self.prior_.A, prior_b=self.prior_.b)
        arrays["header"] = np.array(json.dumps(header))
        atomic_savez(Path(path), arrays)
        return Path(path)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> GPDynamics:
        """Read a file written by :meth:`save` (also version-1 files, written before the prior means and the
        ``window_encoding`` name). ``.extra_`` holds its metadata."""
        header, z = read_npz_header(Path(path), DYNAMICS_FORMAT, DYNAMICS_FORMAT_VERSION)
        try:
            with z:
                config = dict(header["config"])
                if "representation" in config:  # a file saved before the rename: no warning to the user
                    config["window_encoding"] = config.pop("representation")
                self = cls(**config)
                if self.gp == "sparse":
                    from humanpred.gp.sparse import SPARSE_GP_FORMAT, SPARSE_GP_FORMAT_VERSION

                    check_format(header["gp"], SPARSE_GP_FORMAT, SPARSE_GP_FORMAT_VERSION, f"{path}: header['gp']")
                else:
                    check_format(header["gp"], GP_FORMAT, GP_FORMAT_VERSION, f"{path}: header['gp']")
                gp_arrays = {k[4:]: z[k] for k in z.files if k.startswith("gp__")}
                gp_cls = _sparse_gp_class() if self.gp == "sparse" else TrajectoryGP
                self.gp_ = gp_cls.from_state_dict(header["gp"], gp_arrays)
                self.encoding_ = WindowEncoding(self.window_encoding, self.normalize,
                                                center_outputs=header.get("prior") is None)
                self.encoding_.set_state(z["in_mean"], z["in_scale"], z["out_mean"], z["out_scale"])
                prior = header.get("prior")
                if prior is not None:
                    self.prior_ = AffineMean(prior["name"], z["prior_A"], z["prior_b"], prior.get("info"))
                cal.from_header(self, header.get("calibration"), path)  # none before version 3: uncalibrated
                self.dim_ = int(header["dim"])
                self.n_windows_ = int(header["n_windows"])
                self.extra_ = dict(header.get("extra", {}))
        except ModelFileError:
            raise
        except HumanPredError as exc:
            raise ModelFileError(f"{path}: inconsistent GPDynamics file ({exc}); "
                                 "re-fit it with `humanpred fit`") from None
        except (KeyError, TypeError, ValueError, AttributeError, OverflowError, *NPZ_READ_ERRORS) as exc:
            raise ModelFileError(f"{path}: damaged or inconsistent GPDynamics file ({type(exc).__name__}: {exc}); "
                                 "re-fit it with `humanpred fit`") from None
        return self

    def get_config(self) -> dict[str, Any]:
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
