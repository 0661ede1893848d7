"""The training data of ``humanpred fit`` and ``evaluate``: --all-reaches, the hint to --clips, and the real
reaches among the sources (what the endpoint model of goal inference is fitted on)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from humanpred.errors import InputError

if TYPE_CHECKING:
    from humanpred.data.dataset import Dataset

__all__ = ["open_training_data", "reach_options", "real_reaches"]


def reach_options(args: argparse.Namespace) -> dict:
    """open_dataset's options from --all-reaches (every reach of a clip, not only the first)."""
    return {"max_reaches": None} if getattr(args, "all_reaches", False) else {}


def open_training_data(args: argparse.Namespace, spec: object) -> Dataset:
    """fit's data; a reaching source in which no reach was found points to --clips."""
    from humanpred.data.sources import open_dataset

    try:
        return open_dataset(spec, args.representation, fps=args.fps, seed=args.seed, **reach_options(args))
    except InputError as exc:
        if "no reach found" not in str(exc):
            raise
        raise InputError(f"{exc}. --data segments its clips into reaches; for whole motions without reaches "
                         "(walks, squats, camera data) give them with --clips PATH instead") from None


def real_reaches(data: Dataset) -> Dataset | None:
    """The trajectories of ``data`` that are reaches (from a source segmented into reaches, with their goal),
    not whole clips; None when there are none (the endpoint model of goal inference is fitted on these)."""
    sources = data.meta.get("sources")
    if sources is None:  # one source
        return data if data.meta.get("reaches", True) else None
    keep, start = [], 0
    for src in sources:
        n = int(src["n_trajectories"])
        if src.get("reaches", True):
            keep.extend(range(start, start + n))
        start += n
    return data.subset(keep) if keep and start == len(data) else None
