"""Windowing: (past, future) pairs of history T and horizon D from a list of trajectories."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from humanpred._validation import check_trajectories
from humanpred.errors import InputError

__all__ = ["Windows", "check_trajectories", "make_windows", "split_indices"]


@dataclass(frozen=True)
class Windows:
    """A batch of windows cut from trajectories.

    Attributes:
        past: (N, T, d) the observed states s_{t-T+1..t}.
        future: (N, D, d) the states to predict s_{t+1..t+D} (D may be 0).
        trajectory: (N,) index of the source trajectory.
        start: (N,) frame index of the first past state in that trajectory.
    """

    past: np.ndarray
    future: np.ndarray
    trajectory: np.ndarray
    start: np.ndarray

    def __len__(self) -> int:
        return self.past.shape[0]


def make_windows(
    trajectories: Sequence[np.ndarray],
    history: int,
    horizon: int,
    n_windows: int | None = None,
    seed: int = 0,
    stride: int = 1,
) -> Windows:
    """Cut (past, future) windows from trajectories.

    Args:
        trajectories: list of (n_frames_i, d) arrays; those shorter than history + horizon are skipped.
            Checked by :func:`humanpred._validation.check_trajectories` (a single 2-D array is refused:
            wrap it in a list).
        history: T, observed states per window (>= 1).
        horizon: D, future states per window (>= 0).
        n_windows: if given, draw this many windows at random start indices (seeded, without
            replacement; all of them when fewer exist); if None, every start index (with ``stride``).
        seed: seed of the random draw.
        stride: step between consecutive start indices when all are taken.

    Returns:
        :class:`Windows` with past (N, T, d) and future (N, D, d), in trajectory order.
    """
    if history < 1 or horizon < 0:
        raise InputError(f"need history >= 1 and horizon >= 0, got {history}, {horizon}")
    if stride < 1:
        raise InputError(f"stride must be >= 1, got {stride}")
    length = history + horizon
    trajs = check_trajectories(trajectories, min_length=length)
    d = trajs[0].shape[1]
    pairs = [(i, s) for i, t in enumerate(trajs) for s in range(0, len(t) - length + 1, stride)]
    if n_windows is not None:
        if n_windows < 1:
            raise InputError(f"n_windows must be >= 1, got {n_windows}")
        if n_windows < len(pairs):
            rng = np.random.default_rng(seed)
            chosen = np.sort(rng.choice(len(pairs), size=n_windows, replace=False))
            pairs = [pairs[k] for k in chosen]
    traj_idx = np.array([p[0] for p in pairs], dtype=np.int64)
    start = np.array([p[1] for p in pairs], dtype=np.int64)
    seg = np.stack([trajs[i][s : s + length] for i, s in pairs]) if pairs else np.zeros((0, length, d))
    return Windows(past=seg[:, :history], future=seg[:, history:], trajectory=traj_idx, start=start)


def split_indices(n: int, test_fraction: float = 0.3, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A seeded split of ``n`` trajectories: (train indices, test indices), disjoint and sorted."""
    if n < 2:
        raise InputError(f"need at least 2 trajectories to split, got {n}")
    if not 0.0 < test_fraction < 1.0:
        raise InputError(f"test_fraction must be in (0, 1), got {test_fraction}")
    n_test = min(n - 1, max(1, int(round(test_fraction * n))))
    perm = np.random.default_rng(seed).permutation(n)
    return np.sort(perm[n_test:]), np.sort(perm[:n_test])
