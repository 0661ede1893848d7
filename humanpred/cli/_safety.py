"""Checks every command makes before it starts work: flags in range, bounded inputs, enough data.

Output paths are checked by :func:`humanpred._io.check_outputs` (called from each ``cmd_*``); this module
holds the command-line bounds. Limits a user may need to lift are environment variables, named in the
error that enforces them:

* ``HUMANPRED_MAX_HORIZON``: the largest ``--horizon`` (default per method: :data:`MAX_HORIZON`).
* ``HUMANPRED_MAX_PAST_MB``: the largest ``--past`` file in MB (default :data:`MAX_PAST_MB`).
"""

from __future__ import annotations

import os
import stat
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from humanpred._validation import as_float_array
from humanpred.errors import InputError, UnknownNameError

#: Largest --horizon by method family. Trajectory optimisation holds dense (D, D, d) Jacobian blocks per
#: joint (humanpred.trajopt.problem), so D = 500 already needs ~100 MB; a rollout is D GP predictions of
#: linear cost, so 10,000 steps take seconds to minutes.
MAX_HORIZON = {"trajopt": 500, "rollout": 10_000}
MAX_PAST_MB = 64.0
MAX_SEED = 2**32 - 1
MIN_WINDOWS = 30


def _env_number(name: str, default: float) -> float:
    text = os.environ.get(name)
    if text is None:
        return default
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"environment variable {name}={text!r} is not a number") from None
    if not value > 0:
        raise InputError(f"environment variable {name}={text!r} must be positive")
    return value


def parse_methods(text: str, flag: str = "--methods") -> list[str]:
    """Comma-separated method names -> list; refuses an empty list, unknown names and repeats."""
    from humanpred import predictors

    names = [m.strip() for m in text.split(",") if m.strip()]
    if not names:
        raise InputError(f"{flag} {text!r} names no method; give e.g. {flag} vel_pred,gp_multistep "
                         f"(available: {', '.join(predictors.available())})")
    for m in names:
        if m not in predictors.available():
            raise UnknownNameError("method", m, predictors.available())
    repeated = sorted({m for m in names if names.count(m) > 1})
    if repeated:
        raise InputError(f"{flag} names {repeated[0]} twice; give each method once")
    return names


def check_seed(seed: int) -> int:
    """--seed in [0, 2**32 - 1] (numpy's seed range)."""
    if not 0 <= seed <= MAX_SEED:
        raise InputError(f"--seed must be in [0, {MAX_SEED}], got {seed}")
    return seed


def max_horizon(method: str) -> int:
    """The largest --horizon allowed for ``method`` (HUMANPRED_MAX_HORIZON overrides)."""
    default = MAX_HORIZON["trajopt"] if "trajopt" in method else MAX_HORIZON["rollout"]
    return int(_env_number("HUMANPRED_MAX_HORIZON", default))


def check_horizon(horizon: int, methods: Sequence[str]) -> int:
    """--horizon >= 1 and within every method's limit."""
    if horizon < 1:
        raise InputError(f"--horizon must be >= 1 (predicted steps), got {horizon}")
    for m in methods:
        limit = max_horizon(m)
        if horizon > limit:
            raise InputError(f"--horizon {horizon} is more than {m} can do in reasonable time and memory "
                             f"(limit {limit} steps); use a shorter horizon, or set HUMANPRED_MAX_HORIZON to lift "
                             "the limit")
    return horizon


def check_counts(**counts: int | None) -> None:
    """Flags that count things (history, windows) must be positive: ``check_counts(history=args.history)``."""
    for name, value in counts.items():
        if value is not None and value < 1:
            raise InputError(f"--{name.replace('_', '-')} must be >= 1, got {value}")


def read_past(path: Path) -> np.ndarray:
    """--past: (T, d) real, finite states from .npy, .csv or whitespace text; only a regular file under the
    size limit (HUMANPRED_MAX_PAST_MB) is read."""
    try:
        st = os.stat(path)
    except OSError:
        raise InputError(f"{path}: no such file") from None
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{path}: not a regular file (a device, pipe or folder); give a .npy, .csv or text file")
    limit_mb = _env_number("HUMANPRED_MAX_PAST_MB", MAX_PAST_MB)
    if st.st_size > limit_mb * 1e6:
        raise InputError(f"{path}: {st.st_size / 1e6:.1f} MB is more than the {limit_mb:g} MB limit for past "
                         "states; give the last frames only, or set HUMANPRED_MAX_PAST_MB")
    try:
        if path.suffix == ".npy":
            arr = np.load(path, allow_pickle=False)
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                arr = np.loadtxt(path, delimiter="," if path.suffix == ".csv" else None, ndmin=2)
    except (ValueError, OSError, EOFError) as exc:
        raise InputError(f"{path}: cannot read states ({exc})") from None
    return as_float_array(f"{path}: past states", arr, hint="(T, d)")


def check_enough_windows(n_windows: int, history: int, dim: int, allow_few: bool = False) -> None:
    """Refuse a GP fit on fewer windows than its T x d inputs (ARD weights), and fewer than MIN_WINDOWS.

    With ``allow_few`` it warns loudly instead. The message points sources without real reaches to
    whole-clip training.
    """
    need = max(MIN_WINDOWS, history * dim)
    if n_windows >= need:
        return
    msg = (f"only {n_windows} training windows for a GP with T x d = {history} x {dim} = {history * dim} inputs "
           f"(need at least {need}): its weights cannot be learned from so few. Use more data, a shorter "
           "--history, or, for a source without real reaches (e.g. camera data), train on whole clips "
           "(`humanpred data convert PATH --whole-clips --out clips.npz`, then `fit --data clips.npz`); "
           "--allow-few-windows fits anyway")
    if not allow_few:
        raise InputError(msg)
    print(f"WARNING: {msg}", flush=True)

