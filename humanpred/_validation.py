"""The shared input checks: one rule per kind of array, one wording of the messages.

Rules (every public entry point that takes arrays follows them):

- Values: real numbers only. Booleans, integers and floats become float64; complex, string, object and
  other dtypes are refused (a string "1.5" is not silently read as a number); NaN and inf are refused.
- A *trajectory* is a 2-D (n_frames, d) array. A *list of trajectories* is a list or tuple of those (or a
  3-D (n, n_frames, d) array of equal-length ones); all share d. A single 2-D array is refused: it could be
  one trajectory or n_frames 1-D ones, so the caller wraps it in a list (``[traj]``). A 1-D array is not a
  trajectory (write it as (n_frames, 1)). Trajectories shorter than the window length are skipped
  (they give no window), but at least one must be long enough.
- A batch of *windows* is 3-D (N, T, d).
- A *positive number* (a frame rate, a length) is a finite real number > 0.

Messages name the argument (or the file and field), say what is wrong, and what to do.

This module imports only :mod:`humanpred.errors` (the lowest layer), so every layer can use it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from humanpred.errors import InputError

__all__ = ["as_float_array", "check_finite", "check_finite_vector", "check_integer", "check_positive",
           "check_trajectories", "check_windows", "nonfinite_problem"]

_REAL_KINDS = "biuf"  # bool, signed and unsigned integers, floats


def as_float_array(name: str, value: Any, ndim: int | tuple[int, ...] | None = None, hint: str = "") -> np.ndarray:
    """``value`` as a finite float64 array, else InputError naming ``name``, the problem and the fix.

    Args:
        name: how the message names the argument ("past", "trajectory 3", ...).
        value: anything array-like of real numbers.
        ndim: allowed number(s) of dimensions (None: any).
        hint: the expected shape in words, e.g. "(N, T, d)", for the messages.
    """
    arr = _real_array(name, value, hint)
    if ndim is not None:
        ndims = (ndim,) if isinstance(ndim, int) else tuple(ndim)
        if arr.ndim not in ndims:
            expected = f"; expected {hint}" if hint else f"; expected {ndims[0]} dimensions"
            raise InputError(f"{name} has shape {arr.shape}{expected}")
    _require_finite(name, arr, "fill or drop those samples first")
    return arr


def check_finite(
    name: str, value: Any, *, shape: tuple[int | None, ...] | None = None, hint: str = "",
    fix: str = "fill or drop those samples first",
) -> np.ndarray:
    """``value`` as a finite float64 array of ``shape`` (None entries: any length), else InputError.

    Args:
        name: how the message names the argument ("goal", "past states", "--goal", a file and its field).
        value: anything array-like of real numbers.
        shape: the required shape, e.g. ``(None, 3)`` for (n, 3) positions; None: any.
        hint: the expected shape in words for the message (default written from ``shape``: "(n, 3)").
        fix: what the message tells the user to do about NaN or inf.
    """
    if hint == "" and shape is not None:
        hint = "(" + ", ".join("n" if k is None else str(k) for k in shape) + ("," if len(shape) == 1 else "") + ")"
    arr = _real_array(name, value, hint)
    if shape is not None and (arr.ndim != len(shape)
                              or any(k is not None and k != m for k, m in zip(shape, arr.shape, strict=True))):
        raise InputError(f"{name} has shape {arr.shape}; expected {hint}")
    _require_finite(name, arr, fix)
    return arr


def nonfinite_problem(name: str, arr: np.ndarray) -> str | None:
    """The message part "<name> contains NaN or inf (first at index (i, j))", or None when ``arr`` is finite.

    For callers that raise another error than InputError (a ParseError naming a file) in the same words.
    """
    finite = np.isfinite(arr)
    if finite.all():
        return None
    where = f" (first at index {tuple(int(i) for i in np.argwhere(~finite)[0])})" if arr.ndim else ""
    return f"{name} contains NaN or inf{where}"


def check_positive(name: str, value: Any, unit: str = "") -> float:
    """``value`` as a finite float > 0 (a frame rate, a length), else InputError naming it and its unit."""
    of = f" of {unit}" if unit else ""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a positive number{of}, got {value!r}") from None
    if isinstance(value, bool) or not (np.isfinite(v) and v > 0):
        raise InputError(f"{name} must be a positive number{of}, got {value!r}")
    return v


def _real_array(name: str, value: Any, hint: str) -> np.ndarray:
    """``value`` as float64 when it holds real numbers (bool, int, float); InputError for other dtypes."""
    expected = f"; expected {hint}" if hint else ""
    try:
        raw = value if isinstance(value, np.ndarray) else np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged nested lists and the like
        raise InputError(f"{name} is not a numeric array ({exc}){expected}") from None
    kind = raw.dtype.kind
    if kind == "c":
        raise InputError(f"{name} is complex; pass real float64 values{expected}")
    if kind not in _REAL_KINDS:
        raise InputError(f"{name} is not numeric (dtype kind {kind!r}); pass an array of real numbers{expected}")
    return np.asarray(raw, dtype=np.float64)


def _require_finite(name: str, arr: np.ndarray, fix: str) -> None:
    problem = nonfinite_problem(name, arr)
    if problem is not None:
        raise InputError(f"{problem}; {fix}")


def check_finite_vector(name: str, value: Any, size: int | None = None, *,
                        fix: str = "fill or drop those samples first") -> np.ndarray:
    """``value`` flattened to a finite float64 vector (of ``size`` entries when given); ``fix`` is what the
    message about NaN or inf tells the user to do."""
    v = check_finite(name, value, fix=fix).reshape(-1)
    if size is not None and v.size != size:
        raise InputError(f"{name} has {v.size} values; expected {size}")
    return v


def check_trajectories(
    trajectories: Any, min_length: int = 1, dim: int | None = None, name: str = "trajectories"
) -> list[np.ndarray]:
    """A list of (n_frames_i, d) float64 trajectories, checked by the rules of this module.

    Args:
        trajectories: a list/tuple of (n_frames_i, d) arrays, or an (n, n_frames, d) array.
        min_length: frames a window needs (history + horizon); shorter trajectories are kept (callers
            skip them) but at least one must reach it.
        dim: the required d (e.g. a fitted model's), or None for any.
        name: how messages name the argument.

    Raises:
        InputError: naming the trajectory (by index) and what is wrong.
    """
    if isinstance(trajectories, np.ndarray):
        if trajectories.ndim == 2:
            raise InputError(
                f"{name}: got one (n_frames, d) array {trajectories.shape}; pass a list of trajectories "
                "(wrap a single one in [ ])"
            )
        if trajectories.ndim != 3:
            raise InputError(f"{name} has shape {trajectories.shape}; expected a list of (n_frames, d) arrays")
        trajectories = list(trajectories)
    if isinstance(trajectories, (str, bytes)) or not isinstance(trajectories, Sequence):
        raise InputError(f"{name} must be a list of (n_frames, d) arrays, got {type(trajectories).__name__}")
    if len(trajectories) == 0:
        raise InputError(f"{name}: none given; pass a non-empty list of (n_frames, d) arrays")
    out: list[np.ndarray] = []
    d = dim
    for i, t in enumerate(trajectories):
        a = as_float_array(f"trajectory {i}", t, 2, "(n_frames, d)")
        if a.shape[1] == 0:
            raise InputError(f"trajectory {i} has shape {a.shape}; expected (n_frames, d) with d >= 1")
        if d is None:
            d = a.shape[1]
        elif a.shape[1] != d:
            first = "expected" if dim is not None else "trajectory 0 has"
            raise InputError(f"trajectory {i} has {a.shape[1]} dimensions (d={a.shape[1]}); {first} d={d}")
        out.append(a)
    if max(len(a) for a in out) < min_length:
        raise InputError(
            f"every trajectory is shorter than {min_length} frames (history + horizon); "
            "use longer trajectories or a shorter history/horizon"
        )
    return out


def check_windows(
    windows: Any, history: int | None = None, dim: int | None = None, name: str = "windows"
) -> np.ndarray:
    """A finite float64 batch of windows (N, T, d), with T = ``history`` and d = ``dim`` when given."""
    want = f"(N, {history if history is not None else 'T'}, {dim if dim is not None else 'd'})"
    w = as_float_array(name, windows, 3, f"{want}: N windows of T states (one window: w[None])")
    if (history is not None and w.shape[1] != history) or (dim is not None and w.shape[2] != dim):
        raise InputError(f"{name} has shape {w.shape}; expected {want}")
    return w


def check_integer(name: str, value: Any, minimum: int) -> int:
    """``value`` as an int >= ``minimum`` (booleans and floats refused), else InputError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise InputError(f"{name} = {value!r} must be an integer >= {minimum}")
    return int(value)
