"""Resolve a data argument (``synthetic``, ``synthetic-reaches`` or a path) to a :class:`Dataset`."""

from __future__ import annotations

from pathlib import Path

from humanpred.data.dataset import Dataset
from humanpred.errors import InputError

BUILTIN = ("synthetic", "synthetic-reaches")


def open_dataset(
    spec: str | Path,
    representation: str | None = None,
    fps: float | None = None,
    seed: int = 0,
    n_trajectories: int | None = None,
    **build_kwargs: object,
) -> Dataset:
    """The dataset named by ``spec``.

    Args:
        spec: ``"synthetic"`` (the paper's 1-D splines), ``"synthetic-reaches"`` (built-in reaching data)
            or a path (a saved Dataset .npz, an HDM05/ASF-AMC folder, a BVH/HDF5/CSV/C3D file or folder).
        representation: ``wrist``, ``arm`` or ``joint_angles`` for mocap and synthetic reaches
            (default ``joint_angles``); ignored for ``synthetic`` (always ``state``).
        fps: frame rate, for sources that do not carry one (text files).
        seed: seed of the built-in generators.
        n_trajectories: trajectories of the built-in generators (their defaults when None).
        build_kwargs: options of :func:`humanpred.data.mocap.build_dataset` for clip sources (e.g.
            ``reaches=False`` for whole clips).
    """
    spec_str = str(spec)
    if spec_str == "synthetic":
        from humanpred.data.synthetic.splines import synthetic_dataset

        return synthetic_dataset(**({"n_trajectories": n_trajectories} if n_trajectories else {}), seed=seed)
    rep = representation or "joint_angles"
    if spec_str == "synthetic-reaches":
        from humanpred.data.synthetic.reaches import synthetic_reaches

        kwargs = {"n_reaches": n_trajectories} if n_trajectories else {}
        return synthetic_reaches(seed=seed, representation=rep, **kwargs)
    path = Path(spec_str)
    if not path.exists():
        raise InputError(f"{path}: no such file or folder (or use one of the built-in data: {', '.join(BUILTIN)})")
    from humanpred.data.mocap import load_dataset

    return load_dataset(path, representation=rep, fps=fps, **build_kwargs)
