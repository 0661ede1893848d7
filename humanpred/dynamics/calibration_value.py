"""The calibration of a GPDynamics as a value: what it multiplies the GP residual and the rollout variance by.

:class:`Calibration` holds the six numbers that held-out-group calibration (:mod:`humanpred.dynamics.calibration`)
chooses, and applies them:

    mean  = m0(w) + r(w) + s (out_mean + out_scale f(x))              (the residual weight s)
    c(w)  = c0 max(v(w) / v_ref, 0.1)^p max(a(w) / a_ref, 0.1)^q      (the variance scale of a rollout)

with v(w) = norm(s_t - s_{t-1}) the speed of the observed window (state units per frame) and a(w) its mean
norm(s_u - 2 s_{u-1} + s_{u-2}) (per frame^2). ``Calibration()`` is the uncalibrated model: s = c0 = 1,
p = q = 0. A GPDynamics stores one as ``calibration_``, and its model file stores :meth:`Calibration.to_dict`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from humanpred.errors import InputError, ModelFileError

__all__ = ["Calibration", "SPEED_FLOOR", "speed_factor", "window_accel", "window_speed"]

SPEED_FLOOR = 0.1  # v / v_ref (and a / a_ref) is floored here, so that a window at rest keeps some variance
_NUMBERS = ("residual_weight", "variance_scale", "variance_speed_power", "variance_speed_ref",
            "variance_accel_power", "variance_accel_ref")


def window_speed(windows: np.ndarray) -> np.ndarray:
    """norm(s_t - s_{t-1}) of windows (B, T, d), state units per frame: (B,) (ones for T = 1)."""
    if windows.shape[1] < 2:
        return np.ones(len(windows))
    return np.linalg.norm(windows[:, -1] - windows[:, -2], axis=-1)


def window_accel(windows: np.ndarray) -> np.ndarray:
    """Mean norm(s_u - 2 s_{u-1} + s_{u-2}) over windows (B, T, d), state units per frame^2: (B,) (ones for T < 3)."""
    if windows.shape[1] < 3:
        return np.ones(len(windows))
    return np.linalg.norm(np.diff(windows, n=2, axis=1), axis=-1).mean(axis=1)


def speed_factor(speed: np.ndarray, ref: float, power: float) -> np.ndarray:
    """g = max(speed / ref, SPEED_FLOOR)^power, (B,)."""
    if power == 0.0:
        return np.ones(len(speed))
    return np.maximum(speed / max(ref, 1e-300), SPEED_FLOOR) ** power


def _allowed(name: str) -> str:
    """The range of one of the six numbers, for the messages."""
    if name == "residual_weight":
        return "in [0, 1]"
    return ">= 0" if name.endswith("power") else "> 0"


def _checked(name: str, raw: Any) -> float:
    """``raw`` as a float if it is a finite number in the range of ``name``, else InputError naming it."""
    if isinstance(raw, bool) or not isinstance(raw, int | float | np.integer | np.floating):
        raise InputError(f"Calibration.{name} must be a number, got {raw!r}")
    v = float(raw)
    ok = 0.0 <= v <= 1.0 if name == "residual_weight" else v >= 0.0 if name.endswith("power") else v > 0.0
    if not (math.isfinite(v) and ok):
        raise InputError(f"Calibration.{name} = {v} is out of range; it must be finite and {_allowed(name)}")
    return v


@dataclass(frozen=True)
class Calibration:
    """The residual weight and the speed-dependent variance scale of a GPDynamics (see the module docstring).

    Attributes:
        residual_weight: s in [0, 1]: 1 the fitted GP, 0 the prior mean alone.
        variance_scale: c0 > 0, the factor of every rollout step's variance at the reference speed.
        variance_speed_power: p >= 0, the exponent of the window's speed relative to ``variance_speed_ref``.
        variance_speed_ref: v_ref > 0, state units per frame (the training windows' median speed).
        variance_accel_power: q >= 0, the exponent of the window's acceleration relative to ``variance_accel_ref``.
        variance_accel_ref: a_ref > 0, state units per frame^2 (the training windows' median).
        info: how the numbers were chosen (grids tried, held-out ratios, coverage), JSON-serialisable; empty
            for an uncalibrated model. Not part of equality.

    Raises:
        InputError: a number that is not finite or out of its range (the message names it).
    """

    residual_weight: float = 1.0
    variance_scale: float = 1.0
    variance_speed_power: float = 0.0
    variance_speed_ref: float = 1.0
    variance_accel_power: float = 0.0
    variance_accel_ref: float = 1.0
    info: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        for name in _NUMBERS:
            object.__setattr__(self, name, _checked(name, getattr(self, name)))
        object.__setattr__(self, "info", dict(self.info))  # a copy: the caller's dict stays the caller's

    def rollout_scale(self, windows: np.ndarray) -> np.ndarray:
        """The variance scale c(w) (B,) of rollouts that start from the observed windows (B, T, d)."""
        g = speed_factor(window_speed(windows), self.variance_speed_ref, self.variance_speed_power)
        g = g * speed_factor(window_accel(windows), self.variance_accel_ref, self.variance_accel_power)
        return self.variance_scale * g

    def to_dict(self) -> dict[str, Any]:
        """The JSON of a model file's ``header["calibration"]``: the six numbers and ``"info"``."""
        return {**{name: float(getattr(self, name)) for name in _NUMBERS}, "info": dict(self.info)}

    @classmethod
    def from_dict(cls, data: Any, where: str) -> Calibration:
        """Read :meth:`to_dict`'s JSON; ModelFileError naming ``where`` (the file) and the field when it is not
        an object, a number is missing or out of range."""
        if not isinstance(data, dict):
            raise ModelFileError(f"{where}: header['calibration'] is a JSON {type(data).__name__}, not an object; "
                                 "re-fit it with `humanpred fit`")
        missing = [name for name in _NUMBERS if name not in data]
        if missing:
            raise ModelFileError(f"{where}: header['calibration'] has no '{missing[0]}'; re-fit it with "
                                 "`humanpred fit`")
        info = data.get("info", {})
        if not isinstance(info, dict):
            raise ModelFileError(f"{where}: header['calibration']['info'] is not an object; re-fit it with "
                                 "`humanpred fit`")
        for name in _NUMBERS:
            try:
                _checked(name, data[name])
            except InputError:
                raise ModelFileError(f"{where}: header['calibration']['{name}'] = {data[name]!r} is out of range "
                                     f"(it must be a finite number {_allowed(name)}); re-fit it with "
                                     "`humanpred fit`") from None
        return cls(**{name: data[name] for name in _NUMBERS}, info=info)
