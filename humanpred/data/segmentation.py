"""Reach segmentation from the wrist speed profile.

A reach is one movement of the wrist that ends in a hold:

1. **peak**: the wrist speed first exceeds the peak threshold ``max(peak_speed, peak_fraction *
   max speed of the clip)``; the reach's peak is the fastest frame from there to the reach end.
2. **end**: the first frame after the peak where the speed stays below ``plateau_speed`` for at
   least ``min_plateau_s`` (the hold; HDM05 grabHighR: < 0.2 m/s while grasping). If the speed
   never settles that low before it rises above the peak threshold again (or the clip ends), the
   end is the slowest frame in between, provided it is below ``fallback_factor * plateau_speed``;
   such a reach has ``plateau=False``.
3. **start** (onset): searched back from the peak, the first frame of the rise, i.e. one after the
   last frame slower than ``onset_speed``; frame 0 when the clip starts already moving.

4. **size**: a candidate shorter than ``min_reach_s`` or whose wrist travels less than ``min_travel_m``
   from onset to end is dropped as noise (camera tracking jitter), and the search continues after it.

The goal is the wrist position at the reach end. After a reach, the search continues after its
hold, so a clip can give several reaches (a retraction that ends at rest counts as one; a movement
cut off by the end of the clip does not, since it has no goal).

Speeds come from a Savitzky-Golay derivative (quadratic, window ``smooth_s``) of the positions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from humanpred._validation import check_finite, check_positive


@dataclass
class Reach:
    """One detected reach. Frames are indices into the clip (or wrist array) it came from.

    Attributes:
        start: onset frame (first frame of the reach).
        end: reach-end frame (inclusive): the first frame of the hold.
        peak: frame of the peak wrist speed.
        goal: (3,) wrist position at ``end`` (metres, the input's frame).
        peak_speed: wrist speed at ``peak``, m/s.
        plateau: True when the hold met ``plateau_speed`` for ``min_plateau_s`` (see module doc).
        hold_end: first frame after the hold (speed above ``plateau_speed`` again), or n_frames.
    """

    start: int
    end: int
    peak: int
    goal: np.ndarray
    peak_speed: float
    plateau: bool = True
    hold_end: int = -1

    @property
    def n_frames(self) -> int:
        return self.end - self.start + 1

    def as_dict(self, fps: float | None = None) -> dict:
        d = {
            "start": int(self.start),
            "end": int(self.end),
            "peak": int(self.peak),
            "goal": [float(x) for x in self.goal],
            "peak_speed_mps": float(self.peak_speed),
            "plateau": bool(self.plateau),
            "hold_end": int(self.hold_end),
        }
        if fps:
            d["duration_s"] = (self.end - self.start) / fps
        return d


def wrist_speed(wrist: np.ndarray, fps: float, smooth_s: float = 0.1) -> np.ndarray:
    """(n,) speed in m/s of an (n, 3) trajectory, Savitzky-Golay derivative over ``smooth_s`` seconds."""
    from scipy.signal import savgol_filter

    wrist = np.asarray(wrist, dtype=np.float64)
    n = wrist.shape[0]
    if n < 2:
        return np.zeros(n)
    win = max(3, int(round(smooth_s * fps)) | 1)
    if win > n:
        win = n if n % 2 == 1 else n - 1
    if win < 3:
        return np.linalg.norm(np.gradient(wrist, axis=0), axis=1) * fps
    vel = savgol_filter(wrist, win, min(2, win - 1), deriv=1, axis=0, mode="interp") * fps
    return np.linalg.norm(vel, axis=1)


def segment_reaches(
    wrist,
    fps: float | None = None,
    *,
    onset_speed: float = 0.25,
    peak_speed: float = 0.5,
    peak_fraction: float = 0.4,
    plateau_speed: float = 0.2,
    min_plateau_s: float = 0.1,
    smooth_s: float = 0.1,
    fallback_factor: float = 2.5,
    max_reaches: int | None = None,
    min_reach_s: float = 0.4,
    min_travel_m: float = 0.15,
) -> list[Reach]:
    """Detect reaches in a wrist trajectory (see the module docstring for the rules).

    Args:
        wrist: (n_frames, 3) wrist positions in metres, or a :class:`~humanpred.data.Clip` (its
            ``"wrist"`` landmark and fps are used).
        fps: frame rate in Hz (required for an array; defaults to the clip's).
        onset_speed: m/s; the onset is where the speed last rose above this before the peak.
        peak_speed: m/s; absolute floor of the peak threshold.
        peak_fraction: the peak threshold is at least this fraction of the clip's max speed.
        plateau_speed: m/s; the hold that ends a reach is slower than this.
        min_plateau_s: s; the hold lasts at least this long (or until the clip ends).
        smooth_s: s; Savitzky-Golay window of the speed estimate.
        fallback_factor: a hold that never gets below ``plateau_speed`` is accepted at its slowest
            frame if that is below ``fallback_factor * plateau_speed`` (``plateau=False``).
        max_reaches: stop after this many (None: all).
        min_reach_s: s; a candidate shorter than this from onset to end is not a reach (tracking jitter of
            camera data gives 2-30 frame "reaches"), and the search goes on after it.
        min_travel_m: m; nor is one whose wrist moves less than this from onset to end.

    Returns the reaches in time order (possibly empty). Raises InputError on NaN input.
    """
    if hasattr(wrist, "landmark"):
        clip = wrist
        fps = clip.fps if fps is None else fps
        wrist = clip.landmark("wrist")
    fps = check_positive("segment_reaches: fps", fps, "Hz")
    wrist = check_finite("wrist trajectory", wrist, shape=(None, 3), hint="(n_frames, 3)",
                         fix="fill or split gaps first (humanpred.data.fill_nan_gaps)")
    n = wrist.shape[0]
    if n < 3:
        return []
    speed = wrist_speed(wrist, fps, smooth_s)
    threshold = max(peak_speed, peak_fraction * float(speed.max()))
    min_hold = max(1, int(round(min_plateau_s * fps)))
    reaches: list[Reach] = []
    cursor = 0
    while cursor < n and (max_reaches is None or len(reaches) < max_reaches):
        found = _next_candidate(speed, cursor, threshold, onset_speed, plateau_speed, min_hold, fallback_factor)
        if found is None:
            break
        start, end, peak, plateau, hold_end = found
        cursor = max(hold_end, end + 1)
        if (end - start) / fps < min_reach_s or np.linalg.norm(wrist[end] - wrist[start]) < min_travel_m:
            continue  # too short or too small to be a reach (noise)
        reaches.append(
            Reach(
                start=start,
                end=end,
                peak=peak,
                goal=wrist[end].copy(),
                peak_speed=float(speed[peak]),
                plateau=plateau,
                hold_end=hold_end,
            )
        )
    return reaches


def _next_candidate(speed: np.ndarray, cursor: int, threshold: float, onset_speed: float, plateau_speed: float,
                    min_hold: int, fallback: float) -> tuple[int, int, int, bool, int] | None:
    """The first movement from frame ``cursor`` on whose speed passes ``threshold``: (onset, end, peak, strict
    plateau, frame where the hold ends), or None when there is none (or it never comes to a hold)."""
    n = speed.size
    above = np.flatnonzero(speed[cursor:] > threshold)
    if above.size == 0:
        return None
    first_fast = cursor + int(above[0])
    end, plateau = _find_hold(speed, first_fast, plateau_speed, min_hold, threshold, fallback)
    if end is None:
        return None
    peak = first_fast + int(np.argmax(speed[first_fast : end + 1]))
    slow_before = np.flatnonzero(speed[cursor:peak] < onset_speed)
    start = cursor + int(slow_before[-1]) + 1 if slow_before.size else cursor
    start = min(start, peak)
    moving = np.flatnonzero(speed[end:] > plateau_speed)
    hold_end = end + int(moving[0]) if moving.size else n
    if not plateau:
        hold_end = end + 1
    return start, end, peak, plateau, hold_end


def _find_hold(
    speed: np.ndarray, first_fast: int, plateau_speed: float, min_hold: int, threshold: float, fallback: float
) -> tuple[int | None, bool]:
    """First frame after ``first_fast`` that starts a hold; (frame, strict) or (None, False)."""
    n = speed.size
    slow = speed < plateau_speed
    # the window to search: until the speed exceeds the peak threshold again after having slowed down
    i = first_fast
    while i < n and speed[i] > threshold:
        i += 1
    refast = np.flatnonzero(speed[i:] > threshold)
    limit = i + int(refast[0]) if refast.size else n
    run = 0
    for j in range(first_fast, limit):
        run = run + 1 if slow[j] else 0
        if run >= min_hold or (run > 0 and j == n - 1):
            return j - run + 1, True
    if limit <= first_fast + 1:
        return None, False
    j = first_fast + int(np.argmin(speed[first_fast:limit]))
    if speed[j] < fallback * plateau_speed and j < n - 1:
        return j, False
    return None, False
