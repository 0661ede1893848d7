"""Windows and scores of the 1 s study of ``humanpred reproduce`` (the experiment itself is
:func:`humanpred.evaluation.reproduce.long_reach_experiment`): D = 120 on whole test clips, windows from the reach
onset every ``LONG_STRIDE`` frames to the middle of the reach, goal = the true wrist D frames later, errors
averaged per clip first (overlapping windows of one clip do not inflate the count)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from humanpred.data.dataset import Dataset
from humanpred.data.windows import Windows
from humanpred.errors import InputError

__all__ = ["LONG_STRIDE", "onset_windows", "per_clip_summary", "whole_test_clips"]


#: the 1 s study's windows start every LONG_STRIDE frames from the reach onset up to the middle of the reach
LONG_STRIDE = 6


def whole_test_clips(tests: Mapping[str, Dataset]) -> tuple[dict[str, Dataset], list[tuple[int, int, int]]]:
    """The whole clips the test reaches were cut from, and per reach (clip index, onset, end) in frames.

    Reaches segmented from mocap clips (``meta["reaches"]``, with each reach's clip, start and stop) are
    reloaded without segmentation (``reaches=False``; the joint-angle IK is cached), in the arm and
    joint-angle representations; data that are not cut from clips (the synthetic reaches) are their own
    clips, onset 0 and end at the last frame.
    """
    from humanpred.data.sources import open_dataset

    arm = tests["arm"]
    spans = arm.meta.get("trajectories")
    if not arm.meta.get("reaches") or not spans or not Path(str(arm.meta.get("source", ""))).exists():
        return dict(tests), [(i, 0, len(t)) for i, t in enumerate(arm.trajectories)]
    by_name = {sp["name"]: sp for sp in spans}
    clips: dict[str, Dataset] = {}
    for rep in ("arm", "joint_angles"):
        whole = open_dataset(Path(str(arm.meta["source"])).parent, rep, reaches=False)
        clips[rep] = whole
    index = {n: k for k, n in enumerate(clips["arm"].names)}
    if clips["joint_angles"].names != clips["arm"].names:
        raise InputError(f"{arm.meta['source']}: the arm and joint-angle clips differ; rebuild the cache")
    out = []
    for name in arm.names:
        sp = by_name.get(name)
        if sp is None or sp["clip"] not in index:
            raise InputError(f"{arm.meta['source']}: reach {name} has no clip among {sorted(index)[:5]}...")
        out.append((index[sp["clip"]], int(sp["start"]), int(sp["stop"])))
    return clips, out


def onset_windows(clips: Mapping[str, Dataset], spans: list[tuple[int, int, int]], history: int, horizon: int,
                  stride: int = LONG_STRIDE) -> dict[str, Windows]:
    """Per representation, windows whose past starts at onset, onset + stride, ... up to the middle of each
    reach, where the clip holds T + D frames from there (the 1 s study's windows): Windows with
    ``trajectory`` = the clip index."""
    picks = [(c, s) for c, on, end in spans for s in range(on, (on + end) // 2 + 1, stride)
             if s + history + horizon <= len(clips["arm"].trajectories[c])]
    if not picks:
        raise InputError(f"no test clip holds T + D = {history + horizon} frames after a reach onset")
    out = {}
    for rep, data in clips.items():
        past = np.stack([data.trajectories[c][s : s + history] for c, s in picks])
        fut = np.stack([data.trajectories[c][s + history : s + history + horizon] for c, s in picks])
        out[rep] = Windows(past, fut, np.array([c for c, _ in picks]), np.array([s for _, s in picks]))
    return out


def per_clip_summary(dist: np.ndarray, clip: np.ndarray) -> dict[str, Any]:
    """(B, D) distances of windows from clips ``clip`` (B,): per-step mean and SEM over clips of the clips'
    mean curves (overlapping windows of one clip count once), the mean, the SD over clips of the clips' means."""
    ids = np.unique(clip)
    curves = np.stack([dist[clip == c].mean(axis=0) for c in ids])  # (n_clips, D)
    n = len(ids)
    means = curves.mean(axis=1)
    return {"per_step_mean": curves.mean(axis=0).tolist(),
            "per_step_sem": (curves.std(axis=0, ddof=1) / np.sqrt(n) if n > 1 else np.zeros(curves.shape[1])).tolist(),
            "mean": float(means.mean()), "sd": float(means.std(ddof=1)) if n > 1 else 0.0,
            "per_clip_mean": means.tolist(), "n_clips": int(n), "n_windows": int(len(dist)),
            # what the claims' paired comparisons (figures.compare) pair between methods: here the clips
            "per_window_mean": means.tolist()}
