"""NaN gaps (marker or detector dropouts): interpolate the short ones, split the clip at the long ones.

Rule: each coordinate column is treated on its own. A run of NaN frames *inside* the data that is at
most ``max_gap_frames`` long is filled by linear interpolation between the finite frames on either
side. Longer runs, and NaN at the very start or end (nothing to interpolate from), stay missing; the
clip is then split into the maximal runs of fully finite frames that are at least
``min_segment_frames`` long. So nothing that leaves here holds NaN, and datasets stay finite.

The default of 12 frames is 0.1 s at 120 Hz (HDM05) and 0.4 s at 30 Hz (ICL camera data): short
enough that linear interpolation stays within a few millimetres for arm motion at those rates.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from humanpred.errors import InputError

DEFAULT_MAX_GAP_FRAMES = 12


def _nan_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of the runs of True in a 1-D bool mask."""
    if not mask.any():
        return []
    padded = np.concatenate([[False], mask, [False]])
    d = np.diff(padded.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True))


def interpolate_gaps(positions: np.ndarray, max_gap_frames: int = DEFAULT_MAX_GAP_FRAMES) -> np.ndarray:
    """Copy of ``positions`` (n_frames, ...) with interior NaN runs of <= max_gap_frames filled linearly."""
    if max_gap_frames < 0:
        raise InputError(f"max_gap_frames must be >= 0, got {max_gap_frames}")
    x = np.array(positions, dtype=np.float64, copy=True)
    n = x.shape[0]
    flat = x.reshape(n, -1)
    t = np.arange(n, dtype=np.float64)
    for c in range(flat.shape[1]):
        col = flat[:, c]
        bad = ~np.isfinite(col)
        for a, b in _nan_runs(bad):
            if a == 0 or b == n or (b - a) > max_gap_frames:
                continue
            col[a:b] = np.interp(t[a:b], [a - 1, b], [col[a - 1], col[b]])
        col[~np.isfinite(col)] = np.nan  # inf counts as missing too
    return x


def finite_segments(positions: np.ndarray, min_segment_frames: int = 2) -> list[tuple[int, int]]:
    """(start, stop) runs of frames whose values are all finite, at least min_segment_frames long."""
    n = positions.shape[0]
    good = np.all(np.isfinite(np.asarray(positions).reshape(n, -1)), axis=1)
    return [(int(a), int(b)) for a, b in _nan_runs(good) if b - a >= min_segment_frames]


def fill_nan_gaps(
    data,
    max_gap_frames: int = DEFAULT_MAX_GAP_FRAMES,
    *,
    min_segment_frames: int = 2,
    joints: Sequence[str] | None = None,
):
    """Interpolate short NaN gaps and split at long ones (see the module docstring).

    Args:
        data: an array (n_frames, ...) of positions, or a :class:`~humanpred.data.Clip`.
        max_gap_frames: longest NaN run (frames) that is interpolated.
        min_segment_frames: shorter finite pieces are dropped.
        joints: for a Clip, the joints that must be finite (default all). Other joints are
            interpolated too, but may keep NaN in the pieces returned.

    Returns:
        for an array: ``(filled, segments)``, the interpolated array (long gaps still NaN) and the
        list of ``(start, stop)`` frame ranges (stop exclusive) that are fully finite;
        for a Clip: a list of Clips (``clip.slice`` of each finite piece; names get ``_partK``
        when the clip is split), possibly empty.
    """
    if hasattr(data, "positions") and hasattr(data, "slice"):
        clip = data
        filled = interpolate_gaps(clip.positions, max_gap_frames)
        idx = list(range(clip.n_joints)) if joints is None else [clip.joint_names.index(j) for j in joints]
        segs = finite_segments(filled[:, idx, :], min_segment_frames)
        work = clip.slice(0, clip.n_frames)
        work.positions = filled
        if len(segs) == 1 and segs[0] == (0, clip.n_frames):
            return [work]
        out = []
        for k, (a, b) in enumerate(segs):
            piece = work.slice(a, b)
            piece.name = f"{clip.name}_part{k}"
            out.append(piece)
        return out
    arr = np.asarray(data, dtype=np.float64)
    if arr.ndim < 1 or arr.shape[0] == 0:
        raise InputError(f"fill_nan_gaps needs an (n_frames, ...) array, got shape {arr.shape}")
    filled = interpolate_gaps(arr, max_gap_frames)
    return filled, finite_segments(filled, min_segment_frames)
