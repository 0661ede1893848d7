"""Figures of mocap data: a clip's wrist speed and height with its detected reach shaded."""

from __future__ import annotations

import os
from pathlib import Path


def plot_reach(clip, reach, path: str | os.PathLike[str], *, smooth_s: float = 0.1) -> Path:
    """Save a two-panel figure (wrist speed, wrist height over time) with ``reach`` shaded.

    Args:
        clip: a :class:`~humanpred.data.Clip` with a "wrist" landmark.
        reach: a :class:`~humanpred.data.Reach` of that clip (or a list of them, all shaded).
        path: output image (.png, .pdf, .svg).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    import numpy as np

    from humanpred.data.segmentation import wrist_speed

    reaches = reach if isinstance(reach, list | tuple) else [reach]
    w = clip.landmark("wrist")
    t = np.arange(clip.n_frames) / clip.fps
    v = wrist_speed(w, clip.fps, smooth_s)
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(7, 4.5))
    ax1.plot(t, v, color="C0", lw=1.2)
    ax1.set_ylabel("wrist speed (m/s)")
    ax2.plot(t, w[:, 2], color="C1", lw=1.2)
    ax2.set_ylabel("wrist height (m)")
    ax2.set_xlabel("time (s)")
    for k, r in enumerate(reaches):
        for ax in (ax1, ax2):
            ax.axvspan(r.start / clip.fps, r.end / clip.fps, color="C2", alpha=0.2, label="reach" if k == 0 else None)
        ax1.plot([r.peak / clip.fps], [r.peak_speed], "kv", ms=5)
        ax2.plot([r.end / clip.fps], [r.goal[2]], "ko", ms=5, label="goal" if k == 0 else None)
    ax1.legend(loc="upper right", fontsize=8)
    ax2.legend(loc="lower right", fontsize=8)
    ax1.set_title(f"{clip.name} ({clip.actor or 'unknown actor'}, {clip.fps:g} Hz)")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
