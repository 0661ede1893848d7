"""The paper's synthetic 1-D dataset (Kratzer et al. 2018, Sec. V-A).

Values are drawn at random from {0, 0.3, 0.8, 1} and joined by cubic interpolation with 50 samples
between consecutive values; prediction windows then start at random indices.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from humanpred.data.dataset import Dataset
from humanpred.errors import InputError

SPLINE_VALUES = (0.0, 0.3, 0.8, 1.0)
SAMPLES_BETWEEN = 50
# The paper gives no frame rate for its 1-D data; a nominal 120 Hz keeps T = 10 at 0.083 s as for mocap.
NOMINAL_FPS = 120.0


def synthetic_splines(
    n_trajectories: int,
    seed: int = 0,
    n_values: int = 12,
    samples_between: int = SAMPLES_BETWEEN,
    values: tuple[float, ...] = SPLINE_VALUES,
) -> list[np.ndarray]:
    """The paper's synthetic trajectories.

    Args:
        n_trajectories: number of trajectories.
        seed: seed of the random value sequence (same seed, same data).
        n_values: knots per trajectory (each drawn uniformly from ``values``).
        samples_between: samples from one knot to the next (the paper: 50).
        values: the set the knot values are drawn from (the paper: {0, 0.3, 0.8, 1}).

    Returns:
        ``n_trajectories`` arrays of shape ((n_values - 1) * samples_between + 1, 1).
    """
    if n_trajectories < 1:
        raise InputError(f"n_trajectories must be >= 1, got {n_trajectories}")
    if n_values < 2 or samples_between < 1:
        raise InputError(f"need n_values >= 2 and samples_between >= 1, got {n_values}, {samples_between}")
    rng = np.random.default_rng(seed)
    t = np.arange((n_values - 1) * samples_between + 1) / samples_between  # knot i at t = i
    out = []
    for _ in range(n_trajectories):
        knots = rng.choice(np.asarray(values, dtype=np.float64), size=n_values)
        # cubic interpolation through the knots (natural end conditions: no invented end slopes)
        out.append(CubicSpline(np.arange(n_values), knots, bc_type="natural")(t)[:, None])
    return out


def synthetic_dataset(n_trajectories: int = 100, seed: int = 0, test_fraction: float = 0.3) -> Dataset:
    """:func:`synthetic_splines` as a :class:`Dataset` with a seeded split by trajectory.

    ``meta["test_names"]`` holds the names of the test trajectories (the standard split); goals are
    unset because the 1-D goal is the ground truth at the last predicted step (chosen per window).
    """
    trajs = synthetic_splines(n_trajectories, seed)
    names = [f"spline_{i:03d}" for i in range(n_trajectories)]
    rng = np.random.default_rng(seed + 1)
    n_test = max(1, int(round(test_fraction * n_trajectories)))
    test = sorted(rng.choice(n_trajectories, size=n_test, replace=False).tolist())
    return Dataset(
        representation="state",
        trajectories=trajs,
        fps=NOMINAL_FPS,
        state_names=["state"],
        names=names,
        meta={
            "source": "synthetic",
            "seed": seed,
            "test_names": [names[i] for i in test],
            "description": "Kratzer et al. 2018 synthetic 1-D splines: values from {0, 0.3, 0.8, 1}, "
            "cubic interpolation, 50 samples between values",
        },
    )
