"""GPDynamics: the trajectory GP applied to trajectories (the paper's learned dynamics, eq. 4).

A window of the last T states is mapped to the next state. Two state representations:

- ``"absolute"`` (the paper; the default): GP input = the window, output = the next state s_{t+1}.
- ``"relative"``: input = the window minus its last state s_t, output = the delta s_{t+1} - s_t.
  Invariant to where the motion happens, which is what lets a few reaches generalise.

Both are followed by per-dimension normalisation (mean and standard deviation from the training
windows), so the GP always sees unit-scale inputs and outputs. All maps are affine in the window,
so the gradients that trajectory optimisation needs pass through them exactly.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from humanpred.data.dataset import NPZ_READ_ERRORS, atomic_savez, read_npz_header
from humanpred.data.windows import check_trajectories, make_windows
from humanpred.errors import HumanPredError, InputError, ModelFileError, NotFittedError, UnknownNameError
from humanpred.gp.exact import GP_FORMAT, GP_FORMAT_VERSION, TrajectoryGP

STATE_REPRESENTATIONS = ("absolute", "relative")
DYNAMICS_FORMAT = "humanpred.gp_dynamics"
DYNAMICS_FORMAT_VERSION = 1
_SD_FLOOR = 1e-8  # normalisation floor for constant dimensions (e.g. segment lengths), in state units


class GPDynamics:
    """Next-state model s_{t+1} = f(s_{t-T+1..t}) learned by a :class:`TrajectoryGP`.

    Args:
        history: T, the number of past states in a window.
        representation: ``"absolute"`` (default, as in the paper) or ``"relative"`` (see the module
            docstring). On the paper's synthetic data absolute wins at every training size
            (benchmarks/representation_choice.py): relative rollouts drift, they cannot know the level.
        normalize: per-dimension standardisation of GP inputs and outputs.
        max_windows: training windows drawn (seeded, at random start indices) from the trajectories;
            exact GP cost grows as max_windows^3.
        seed: seed of the window draw.
        optimize: maximise the marginal likelihood (eq. 6) in fit; False keeps ``gp_options``' values.
        gp_options: keyword arguments for :class:`TrajectoryGP` (e.g. ``optimizer``, ``max_iter``).
    """

    def __init__(
        self,
        history: int = 10,
        representation: str = "absolute",
        normalize: bool = True,
        max_windows: int = 1000,
        seed: int = 0,
        optimize: bool = True,
        gp_options: dict[str, Any] | None = None,
    ) -> None:
        if representation not in STATE_REPRESENTATIONS:
            raise UnknownNameError("state representation", representation, STATE_REPRESENTATIONS)
        if history < 1:
            raise InputError(f"history must be >= 1, got {history}")
        if max_windows < 2:
            raise InputError(f"max_windows must be >= 2, got {max_windows}")
        self.history = int(history)
        self.representation = representation
        self.normalize = bool(normalize)
        self.max_windows = int(max_windows)
        self.seed = int(seed)
        self.optimize = bool(optimize)
        self.gp_options = dict(gp_options or {})
        self.gp_: TrajectoryGP | None = None

    # ---- representation: affine maps between windows and GP inputs/outputs ---------------------
    def _center(self, windows: np.ndarray) -> np.ndarray:
        """The reference state subtracted from inputs and added to outputs: (B, d)."""
        if self.representation == "relative":
            return windows[:, -1, :]
        return np.zeros((windows.shape[0], windows.shape[2]))

    def _encode(self, windows: np.ndarray) -> np.ndarray:
        """Windows (B, T, d) in state units -> GP inputs (B, T, d)."""
        return (windows - self._center(windows)[:, None, :] - self.in_mean_) / self.in_scale_

    def _targets(self, windows: np.ndarray, nxt: np.ndarray) -> np.ndarray:
        """Next states (B, d) -> GP outputs (B, d)."""
        return (nxt - self._center(windows) - self.out_mean_) / self.out_scale_

    def _decode(self, windows: np.ndarray, y: np.ndarray) -> np.ndarray:
        """GP outputs (B, d) -> next states (B, d)."""
        return self._center(windows) + self.out_mean_ + self.out_scale_ * y

    # ---- fitting --------------------------------------------------------------------------------
    def fit(self, trajectories: Sequence[np.ndarray]) -> GPDynamics:
        """Fit on a list of (n_frames_i, d) trajectories; windows of T + 1 frames are drawn from them."""
        trajs = check_trajectories(trajectories, min_length=self.history + 1)
        win = make_windows(trajs, self.history, 1, n_windows=self.max_windows, seed=self.seed)
        if len(win) < 2:
            raise InputError(
                f"only {len(win)} training window(s) of {self.history + 1} frames; give longer or more "
                "trajectories"
            )
        past, nxt = win.past, win.future[:, 0, :]
        d = past.shape[2]
        self.dim_ = d
        self.in_mean_, self.in_scale_ = np.zeros(d), np.ones(d)
        self.out_mean_, self.out_scale_ = np.zeros(d), np.ones(d)
        if self.normalize:
            rel_in = past - self._center(past)[:, None, :]
            rel_out = nxt - self._center(past)
            self.in_mean_ = rel_in.reshape(-1, d).mean(0)
            self.in_scale_ = np.maximum(rel_in.reshape(-1, d).std(0), _SD_FLOOR)
            self.out_mean_ = rel_out.mean(0)
            self.out_scale_ = np.maximum(rel_out.std(0), _SD_FLOOR)
        gp = TrajectoryGP(**self.gp_options)
        self.gp_ = gp.fit(self._encode(past), self._targets(past, nxt), optimize=self.optimize)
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
        # chain rule through x = (w - c(w) - mu_in) / sd_in and mean = c(w) + mu_out + sd_out * y
        dy = dy / self.in_scale_[None, None, None, :]
        dv = dv / self.in_scale_[None, None, :]
        dmean = self.out_scale_[None, :, None, None] * dy
        if self.representation == "relative":
            # c(w) = w[:, -1]: inputs lose the sum over t of their gradient at the last step ...
            dmean[:, :, -1, :] -= dmean.sum(axis=2)
            dv[:, -1, :] -= dv.sum(axis=1)
            # ... and the output gains the identity there
            dmean[:, :, -1, :] += np.eye(self.dim_)[None]
        return self._decode(w, y), v, dmean, dv

    def rollout(self, past: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Multistep prediction with the mean (eq. 4): each predicted state joins the window.

        Args:
            past: (T', d) observed states, T' >= T (the last T are used).
            steps: D, number of states to predict.

        Returns:
            mean (D, d) in state units; var (D,) the GP variance of each step's window (eq. 3).
        """
        mean, var = self.rollout_batch(np.asarray(past, dtype=np.float64)[None], steps)
        return mean[0], var[0]

    def rollout_batch(self, pasts: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`rollout` for B windows at once: pasts (B, T', d) -> mean (B, D, d), var (B, D)."""
        if int(steps) != steps or steps < 1:
            raise InputError(f"steps must be a positive integer, got {steps!r}")
        w = self._check(pasts).copy()
        means, variances = [], []
        for _ in range(int(steps)):
            nxt, v = self.predict_next(w)
            means.append(nxt)
            variances.append(v)
            w = np.concatenate([w[:, 1:], nxt[:, None]], axis=1)  # eq. (4)
        return np.stack(means, axis=1), np.stack(variances, axis=1)

    def sample(self, past: np.ndarray, steps: int, n: int, seed: int = 0) -> np.ndarray:
        """n stochastic rollouts: each next state drawn from N(mean, var * out_scale^2) (eq. 4 sampled).

        Returns:
            (n, D, d) sampled future states in state units.
        """
        if n < 1:
            raise InputError(f"n must be >= 1, got {n}")
        rng = np.random.default_rng(seed)
        w = np.repeat(self._check(past), n, axis=0)
        out = []
        for _ in range(int(steps)):
            mean, v = self.predict_next(w)
            nxt = mean + np.sqrt(v)[:, None] * self.out_scale_ * rng.standard_normal(mean.shape)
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
            "extra": extra or {},
        }
        arrays = {f"gp__{k}": v for k, v in gp_arrays.items()}
        arrays.update(
            in_mean=self.in_mean_, in_scale=self.in_scale_, out_mean=self.out_mean_, out_scale=self.out_scale_
        )
        arrays["header"] = np.array(json.dumps(header))
        atomic_savez(Path(path), arrays)
        return Path(path)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> GPDynamics:
        """Read a file written by :meth:`save`. ``.extra_`` holds its metadata."""
        header, z = read_npz_header(Path(path), DYNAMICS_FORMAT, DYNAMICS_FORMAT_VERSION,
                                    nested={"gp": (GP_FORMAT, GP_FORMAT_VERSION)})
        try:
            with z:
                self = cls(**header["config"])
                gp_arrays = {k[4:]: z[k] for k in z.files if k.startswith("gp__")}
                self.gp_ = TrajectoryGP.from_state_dict(header["gp"], gp_arrays)
                self.in_mean_, self.in_scale_ = z["in_mean"], z["in_scale"]
                self.out_mean_, self.out_scale_ = z["out_mean"], z["out_scale"]
            self.dim_ = int(header["dim"])
            self.n_windows_ = int(header["n_windows"])
            self.extra_ = dict(header.get("extra", {}))
        except ModelFileError as exc:
            raise ModelFileError(f"{path}: {exc}") from None
        except HumanPredError:
            raise
        except (KeyError, TypeError, AttributeError, OverflowError, *NPZ_READ_ERRORS) as exc:
            raise ModelFileError(f"{path}: damaged or inconsistent model file ({type(exc).__name__}: {exc}); "
                                 "re-fit it with `humanpred fit`") from None
        return self

    def get_config(self) -> dict[str, Any]:
        return {
            "history": self.history,
            "representation": self.representation,
            "normalize": self.normalize,
            "max_windows": self.max_windows,
            "seed": self.seed,
            "optimize": self.optimize,
            "gp_options": self.gp_options,
        }
