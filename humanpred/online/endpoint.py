"""Where will the wrist stop? A learned endpoint model, and the goal likelihood built on it.

The wrist's remaining displacement to the end of the reach is modelled as linear in its current velocity
and acceleration (reach frame):

    g - w_q = A^T phi_q + e,    phi_q = [v_q; a_q] (6,),    e ~ N(0, Sigma)

- w_q (m) is the newest wrist position; v_q (m/s) and a_q (m/s^2) are the first and second derivatives at
  the newest frame of a least-squares quadratic through the last ``window`` wrist positions (a
  Savitzky-Golay estimate: smoother than two finite differences, and exact for a quadratic path).
- A (6, 3) is fitted by ridge regression on every frame of the training reaches (the target of each frame is
  its reach's goal, the wrist at the reach end); Sigma (3, 3) is the covariance of the training residuals.
- There is no intercept and no position feature: the model is the same wherever the reach happens, so it
  learns how people decelerate and curve towards a target, not where the training targets were.

The goal likelihood is then ``P(xi | g) = N(g; w_q + A^T phi_q, Sigma)``, and the posterior over K candidates
``P(g | xi) proportional to P(g) exp(-c_g / tau)`` with ``c_g = 0.5 (g - mu)^T Sigma^-1 (g - mu)``
(:meth:`EndpointModel.cost`; tau = 1 is the fitted Gaussian, :func:`humanpred.online.goals.calibrate_tau`
recalibrates it). It is the alternative to Dragan & Srinivasa's cost-based likelihood, compared with it by
benchmarks/goal_inference.py ("endpoint"): that one asks which goal makes the observed motion
cheapest under eq. (5); this one asks where the observed motion is heading, with how people slow down learned
from data. ``humanpred fit`` fits one on reaching data and stores it in the model file.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import lru_cache
from typing import Any

import numpy as np

from humanpred._validation import as_float_array, check_finite_vector
from humanpred.errors import InputError

#: Version of the dictionary written by :meth:`EndpointModel.to_dict` (stored in model files' JSON header).
ENDPOINT_FORMAT, ENDPOINT_FORMAT_VERSION = "humanpred.endpoint_model", 1
#: Goal likelihoods: Dragan & Srinivasa's over eq. (5) costs, the learned endpoint model's, or their product.
GOAL_LIKELIHOODS = ("auto", "cost", "endpoint", "endpoint+cost")
#: Where ``humanpred fit`` stores the endpoint model in a model file's header (``extra``).
ENDPOINT_KEY = "goal_endpoint_model"
#: Training frames the fit needs: one more than the 6 features.
MIN_TRAINING_FRAMES = 7


@lru_cache(maxsize=16)
def _derivative_rows(window: int, fps: float) -> np.ndarray:
    """(2, window): rows that map the last ``window`` positions to velocity and acceleration at the newest (a
    least-squares quadratic; computed once per (window, fps), not at every posterior refresh)."""
    t = (np.arange(window) - (window - 1)) / float(fps)
    V = np.stack([np.ones_like(t), t, 0.5 * t * t], axis=1)  # p(t) = c0 + v t + a t^2 / 2
    rows = np.linalg.pinv(V)[1:]
    rows.flags.writeable = False
    return rows


class EndpointModel:
    """The linear endpoint model of the module docstring.

    Args:
        window: wrist positions (frames) the velocity and acceleration are estimated from, >= 3.
        ridge: ridge weight on the standardised features, relative to the number of training frames.

    Learned by :meth:`fit`: ``coef_`` (6, 3) A; ``cov_`` (3, 3) Sigma (m^2); ``fps_`` the frame rate (Hz) it
    was fitted at; ``n_samples_`` the training frames; ``rms_m_`` the root-mean-square training residual (m).
    """

    def __init__(self, window: int = 10, ridge: float = 1e-4) -> None:
        if int(window) < 3:
            raise InputError(f"window must be >= 3 frames (a quadratic needs 3), got {window}")
        if not ridge >= 0:
            raise InputError(f"ridge must be >= 0, got {ridge}")
        self.window, self.ridge = int(window), float(ridge)

    @property
    def is_fitted(self) -> bool:
        return hasattr(self, "coef_")

    def features(self, wrist: np.ndarray, fps: float | None = None) -> np.ndarray:
        """phi = [v; a] (..., 6) from wrist positions (..., n, 3), n >= window (the last ``window`` are used)."""
        fps = float(fps if fps is not None else self._require_fit().fps_)
        w = np.asarray(wrist, dtype=np.float64)
        if w.ndim < 2 or w.shape[-1] != 3 or w.shape[-2] < self.window:
            raise InputError(f"wrist positions have shape {w.shape}; expected (..., n >= {self.window}, 3)")
        va = np.einsum("rl,...lc->...rc", _derivative_rows(self.window, fps), w[..., -self.window :, :])
        return va.reshape(*va.shape[:-2], 6)

    def n_training_frames(self, tracks: Sequence[np.ndarray]) -> int:
        """The frames of ``tracks`` (n_i, 3) that :meth:`fit` can use: those with ``window`` positions up to them."""
        return int(sum(max(0, len(w) - self.window + 1) for w in tracks))

    def fit(self, tracks: Sequence[np.ndarray], goals: Sequence[np.ndarray], fps: float) -> EndpointModel:
        """Fit A and Sigma on reaches: ``tracks`` their wrist positions (n_i, 3), ``goals`` their goals (3,)."""
        if not fps > 0:
            raise InputError(f"fps must be > 0, got {fps}")
        if len(tracks) != len(goals) or len(tracks) == 0:
            raise InputError(f"need one goal per track and at least one track (got {len(tracks)} tracks, "
                             f"{len(goals)} goals)")
        X, Y = [], []
        for i, (w, g) in enumerate(zip(tracks, goals, strict=True)):
            w = as_float_array(f"track {i} wrist positions", w, hint="(n, 3) metres")
            g = check_finite_vector(f"goal {i}", g)
            if w.ndim != 2 or w.shape[1] != 3 or g.size != 3:
                raise InputError(f"track {i}: wrist positions {w.shape} and goal {g.shape}; expected (n, 3), (3,)")
            if len(w) < self.window:
                continue
            idx = np.arange(self.window, len(w) + 1)[:, None] - self.window + np.arange(self.window)[None]
            X.append(self.features(w[idx], fps))
            Y.append(g[None] - w[idx[:, -1]])
        if not X:
            raise InputError(f"no track has the {self.window} frames the endpoint model needs")
        Xa, Ya = np.concatenate(X), np.concatenate(Y)
        if len(Xa) < MIN_TRAINING_FRAMES:
            raise InputError(f"{len(Xa)} training frames; the endpoint model needs at least {MIN_TRAINING_FRAMES}")
        s = np.sqrt(np.mean(Xa * Xa, axis=0)) + 1e-12  # standardise so that one ridge weight fits v and a
        Z = Xa / s
        coef = np.linalg.solve(Z.T @ Z + self.ridge * len(Z) * np.eye(6), Z.T @ Ya) / s[:, None]
        R = Ya - Xa @ coef
        self.coef_ = coef
        self.cov_ = (R.T @ R) / max(len(R) - 6, 1) + 1e-10 * np.eye(3)
        self.fps_, self.n_samples_ = float(fps), int(len(Xa))
        self.rms_m_ = float(np.sqrt(np.mean(np.sum(R * R, axis=1))))
        return self

    def _require_fit(self) -> EndpointModel:
        if not self.is_fitted:
            raise InputError("the endpoint model is not fitted; call fit(tracks, goals, fps) first")
        return self

    def predict(self, wrist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The predicted reach end (..., 3) (m) from wrist positions (..., n, 3), and Sigma (3, 3)."""
        self._require_fit()
        w = np.asarray(wrist, dtype=np.float64)
        return w[..., -1, :] + self.features(w) @ self.coef_, self.cov_

    def cost(self, wrist: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """c_g = 0.5 (g - mu)^T Sigma^-1 (g - mu) (K,) for goals (K, 3) from wrist positions (n, 3)."""
        mu, cov = self.predict(wrist)
        d = np.asarray(goals, dtype=np.float64) - mu[None]
        return 0.5 * np.einsum("ki,ki->k", d, np.linalg.solve(cov, d.T).T)

    # ---- storage (JSON-safe: it lives in the model file's header) -----------------------------------------
    def to_dict(self) -> dict[str, Any]:
        self._require_fit()
        return {"format": ENDPOINT_FORMAT, "format_version": ENDPOINT_FORMAT_VERSION, "window": self.window,
                "ridge": self.ridge, "fps": self.fps_, "coef": self.coef_.tolist(), "cov": self.cov_.tolist(),
                "n_samples": self.n_samples_, "rms_m": self.rms_m_}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], what: str = "endpoint model") -> EndpointModel:
        """Rebuild from :meth:`to_dict`; InputError naming ``what`` if it is not one, or is damaged."""
        if not isinstance(d, Mapping) or d.get("format") != ENDPOINT_FORMAT:
            raise InputError(f"{what}: not a {ENDPOINT_FORMAT} dictionary")
        if d.get("format_version") != ENDPOINT_FORMAT_VERSION:
            raise InputError(f"{what}: format_version {d.get('format_version')!r}, this humanpred reads "
                             f"{ENDPOINT_FORMAT_VERSION}; re-fit the model with `humanpred fit`")
        try:
            self = cls(window=int(d["window"]), ridge=float(d["ridge"]))
            coef, cov = np.asarray(d["coef"], dtype=np.float64), np.asarray(d["cov"], dtype=np.float64)
            fps = float(d["fps"])
            n, rms = int(d["n_samples"]), float(d["rms_m"])
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            raise InputError(f"{what}: damaged ({type(exc).__name__}: {exc}); re-fit it") from None
        ok = (coef.shape == (6, 3) and cov.shape == (3, 3) and np.all(np.isfinite(coef)) and fps > 0
              and np.all(np.isfinite(cov)) and np.allclose(cov, cov.T) and np.all(np.linalg.eigvalsh(cov) > 0))
        if not ok:
            raise InputError(f"{what}: coef must be (6, 3) and finite, cov (3, 3) symmetric positive definite, "
                             f"fps > 0 (got {coef.shape}, {cov.shape}, {fps}); re-fit it")
        self.coef_, self.cov_, self.fps_, self.n_samples_, self.rms_m_ = coef, cov, fps, n, rms
        return self


def fit_on_reaches(data: Any, window: int = 10, ridge: float = 1e-4) -> EndpointModel | None:
    """An endpoint model fitted on a Dataset of reaches with goals (its wrist tracks, by FK for joint angles),
    or None when the data has no goals, is not a wrist / arm / joint-angle dataset, or has fewer than
    :data:`MIN_TRAINING_FRAMES` usable frames (what ``humanpred fit`` stores in the model file)."""
    from humanpred.representation import joint_positions

    if data.goals is None or data.representation not in ("wrist", "arm", "joint_angles"):
        return None
    model = EndpointModel(window, ridge)
    tracks = [joint_positions(data.representation, Q)["wrist"] for Q in data.trajectories]
    if model.n_training_frames(tracks) < MIN_TRAINING_FRAMES:
        return None
    return model.fit(tracks, data.goals, data.fps)


def resolve_endpoint_model(given: Any, metadata: Mapping[str, Any], fps: float, likelihood: str
                           ) -> EndpointModel | None:
    """The endpoint model an OnlinePredictor uses: ``given`` (an EndpointModel or its to_dict()), else the one
    stored in the model file's metadata (``metadata[ENDPOINT_KEY]``), else None; checked against the frame rate
    (Hz) and the goal likelihood (one of GOAL_LIKELIHOODS)."""
    if likelihood not in GOAL_LIKELIHOODS:
        raise InputError(f"goal_likelihood must be one of {', '.join(GOAL_LIKELIHOODS)}, got {likelihood!r}")
    if given is None:
        stored = metadata.get(ENDPOINT_KEY)
        given = None if stored is None else EndpointModel.from_dict(stored, f"the model's {ENDPOINT_KEY}")
    elif isinstance(given, Mapping):
        given = EndpointModel.from_dict(given, "endpoint_model")
    elif not isinstance(given, EndpointModel) or not given.is_fitted:
        raise InputError("endpoint_model must be a fitted EndpointModel or its to_dict()")
    if given is not None and abs(given.fps_ - fps) > 1e-6 * fps:
        raise InputError(f"the endpoint model was fitted at {given.fps_:g} Hz, the dynamics at {fps:g} Hz; fit it "
                         "on data at the model's frame rate")
    if given is None and "endpoint" in likelihood:
        raise InputError(f"goal_likelihood={likelihood!r} needs an endpoint model: a model file fitted by "
                         "`humanpred fit` on reaching data, or endpoint_model=EndpointModel().fit(...)")
    return given
