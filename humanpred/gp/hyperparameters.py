"""The hyperparameters of eq. (1) and the noise precision, shared by TrajectoryGP and SparseTrajectoryGP.

``Hyperparameters(alpha1, alpha2, theta (T, d), beta)``: a1 scales the kernel, a2 * theta[t, j] is the inverse
squared lengthscale of feature (t, j), beta = 1 / noise variance. A GP's settings hold one with None for "not
set"; its fit resolves the Nones (:meth:`Hyperparameters.resolved` with the documented values 1, 1, ones, 1e4,
or :meth:`Hyperparameters.data_start` with the data-driven start) and writes a complete one to
``hyperparameters_``. The optimisers work on the log vector [log a1, log a2, log Theta (F = T*d, row-major over
(t, j)), log beta] of eq. (6).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from humanpred._validation import as_float_array, check_positive
from humanpred.errors import InputError

#: the value of a scalar hyperparameter left unset (None) when a GP is used without optimisation; theta: ones
UNSET_VALUES = {"alpha1": 1.0, "alpha2": 1.0, "beta": 1e4}
#: the keys of a GP's ``bounds`` setting
BOUND_KEYS = ("alpha1", "alpha2", "theta", "beta")
_SCALARS = ("alpha1", "alpha2", "beta")


def split_log_vector(vec: np.ndarray) -> tuple[float, np.ndarray, float]:
    """(a1, w = a2 * theta.ravel() (F,), beta) of a log vector (F + 3,): what the kernel functions take."""
    e = np.exp(vec)
    return e[0], e[1] * e[2:-1], e[-1]


def check_bounds_setting(bounds: Any) -> dict[str, tuple[float, float]] | None:
    """A GP's ``bounds`` setting: None or a dict with keys among BOUND_KEYS -> (low, high)."""
    if bounds is None:
        return None
    if not isinstance(bounds, dict) or set(bounds) - set(BOUND_KEYS):
        raise InputError(f"bounds must be a dict with keys among {', '.join(BOUND_KEYS)}")
    return {k: tuple(v) for k, v in bounds.items()}


def resolve_bounds(bounds: dict[str, tuple[float, float]] | None, Y: np.ndarray) -> dict[str, tuple[float, float]]:
    """The box of the hyperparameter search: defaults relative to the mean column variance v of Y (N, k)
    (alpha1 [1e-4 v, 1e4 v], alpha2 [1e-4, 1e4], theta [1e-8, 1e8], beta [1e-2 / v, 1e8 / v]), overridden by
    the entries of ``bounds``."""
    v = _output_variance(Y)
    out = {"alpha1": (1e-4 * v, 1e4 * v), "alpha2": (1e-4, 1e4), "theta": (1e-8, 1e8), "beta": (1e-2 / v, 1e8 / v)}
    out.update(bounds or {})
    return out


def _output_variance(Y: np.ndarray) -> float:
    return max(float(Y.var(axis=0).mean()), 1e-12)


@dataclass(frozen=True, eq=False)
class Hyperparameters:
    """alpha1, alpha2, theta (T, d), beta of eq. (1); None = not set. Checked on construction (scalars finite
    and > 0, theta finite and >= 0; theta is stored as a read-only float64 copy)."""

    alpha1: float | None = None
    alpha2: float | None = None
    theta: np.ndarray | None = None
    beta: float | None = None

    def __post_init__(self) -> None:
        for name in _SCALARS:
            if getattr(self, name) is not None:
                object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        if self.theta is not None:
            theta = as_float_array("theta", self.theta, 2, "(T, d): one weight per time step and dimension").copy()
            if np.any(theta < 0):
                raise InputError("theta must be finite and non-negative (one weight per time step and dimension)")
            theta.flags.writeable = False
            object.__setattr__(self, "theta", theta)

    @property
    def is_complete(self) -> bool:
        return all(getattr(self, name) is not None for name in (*_SCALARS, "theta"))

    def check_shape(self, shape: tuple[int, int]) -> None:
        """InputError unless theta is unset or of the window shape (T, d)."""
        if self.theta is not None and self.theta.shape != tuple(shape):
            raise InputError(f"theta has shape {self.theta.shape} but the windows are {tuple(shape)}; "
                             "pass theta of shape (T, d) or theta=None")

    def resolved(self, shape: tuple[int, int]) -> Hyperparameters:
        """Every unset value replaced by the documented one (1, 1, ones (T, d), 1e4)."""
        self.check_shape(shape)
        pick = {n: UNSET_VALUES[n] if getattr(self, n) is None else getattr(self, n) for n in _SCALARS}
        return Hyperparameters(theta=np.ones(shape) if self.theta is None else self.theta, **pick)

    def data_start(self, Xc: np.ndarray, Y: np.ndarray, shape: tuple[int, int]) -> Hyperparameters:
        """The automatic start of the search: every unset value from the data, the set ones kept.

        Xc (N, F) centred flattened windows, Y (N, k) outputs: alpha1 = mean column variance v of Y, alpha2 = 1,
        theta_f = 1 / (F var(x_f)) (the expected exponent sum of eq. (1) between two random windows is then -1),
        beta = 100 / v (noise variance 1 % of the signal). A constant feature (e.g. the last step of a
        "relative" window, always 0) carries no information and gets no gradient: it starts at the median
        variance of the others instead of 1/0."""
        self.check_shape(shape)
        F = Xc.shape[1]
        v = _output_variance(Y)
        var_f = Xc.var(axis=0)
        informative = var_f > 1e-12 * max(float(var_f.max()), 1e-300)
        var_f = np.where(informative, var_f, np.median(var_f[informative]) if informative.any() else 1.0)
        return Hyperparameters(
            alpha1=v if self.alpha1 is None else self.alpha1,
            alpha2=UNSET_VALUES["alpha2"] if self.alpha2 is None else self.alpha2,
            theta=(1.0 / (F * var_f)).reshape(shape) if self.theta is None else self.theta,
            beta=100.0 / v if self.beta is None else self.beta,
        )

    # ---- the log vector of eq. (6)
    def log_vector(self) -> np.ndarray:
        """[log a1, log a2, log Theta.ravel() (T*d), log beta]  (T*d + 3,) of a complete set."""
        self._require_complete()
        with np.errstate(divide="ignore"):  # theta = 0 switches a feature off: log 0 = -inf
            return np.log(np.concatenate([[self.alpha1, self.alpha2], self.theta.ravel(), [self.beta]]))

    @classmethod
    def from_log_vector(cls, vec: Any, shape: tuple[int, int]) -> Hyperparameters:
        """The complete set of a log vector (T*d + 3,) (the layout of :meth:`log_vector`; -inf is log 0, a
        switched-off theta weight)."""
        T, d = shape
        raw = np.asarray(vec)
        finite = np.where(np.isneginf(raw), 0.0, raw) if raw.dtype.kind == "f" else raw
        as_float_array("log-hyperparameter vector", finite, 1, f"({T * d + 3},)")
        vec = raw.astype(np.float64)
        if vec.size != T * d + 3:
            raise InputError(f"log-hyperparameter vector has {vec.size} entries; expected T*d + 3 = {T * d + 3}")
        e = np.exp(vec)
        return cls(float(e[0]), float(e[1]), e[2:-1].reshape(T, d), float(e[-1]))

    def ard_weights(self) -> np.ndarray:
        """w_f = alpha2 theta_f (T*d,): the kernel's inverse squared lengthscales over the flattened window."""
        self._require_complete()
        return self.alpha2 * self.theta.ravel()

    def _require_complete(self) -> None:
        if not self.is_complete:
            raise InputError(f"hyperparameters {self} are not all set; resolve them first")

    # ---- JSON and arrays (reports, save / load)
    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable {alpha1, alpha2, theta (nested lists or None), beta}."""
        return {"alpha1": self.alpha1, "alpha2": self.alpha2, "beta": self.beta,
                "theta": None if self.theta is None else self.theta.tolist()}

    def to_state(self, array_name: str) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """(JSON header part, arrays): the scalars and whether theta is set; theta as the array ``array_name``."""
        header = {n: getattr(self, n) for n in _SCALARS}
        header["has_theta"] = self.theta is not None
        return header, ({} if self.theta is None else {array_name: np.array(self.theta)})

    @classmethod
    def from_state(cls, header: dict[str, Any], arrays: dict[str, np.ndarray], array_name: str) -> Hyperparameters:
        """The inverse of :meth:`to_state` (KeyError / TypeError for a part that is missing)."""
        theta = np.asarray(arrays[array_name], dtype=np.float64) if header["has_theta"] else None
        return cls(header["alpha1"], header["alpha2"], theta, header["beta"])

    def __repr__(self) -> str:
        theta = None if self.theta is None else f"<{self.theta.shape[0]}x{self.theta.shape[1]}>"
        return f"Hyperparameters(alpha1={self.alpha1}, alpha2={self.alpha2}, theta={theta}, beta={self.beta})"
