"""A ring buffer of states resampled onto the model's frame grid: irregular timestamps, drops and NaN.

Samples ``(t, state)`` arrive at whatever times the stream delivers them. The buffer keeps the states on
the grid ``t_k = t0 + k / fps`` (``t0`` the first accepted sample's time), the grid a model was fitted on:

- a grid time that coincides with a sample (within ``snap`` of a period) takes that sample as it is, so a
  stream at exactly the model's rate passes through bit for bit (the replay tests rely on it);
- otherwise the state is interpolated linearly between the two samples around it, provided they are at
  most ``max_gap_s`` apart (a dropped frame or two); a longer gap leaves the grid points in it *missing*;
- a sample with NaN or inf, or one whose time is not after the previous sample's, is not used
  (``rejected`` counts it, with the reason): a NaN never reaches a window;
- a sample more than ``max_jump_s`` away from the previous one, later or earlier, starts a new *segment*:
  the grid starts over at it (``segments`` counts them), so that a jump never fills a grid of missing
  frames and the work per sample stays bounded by ``max_jump_s * fps`` grid points.

:meth:`ResampledBuffer.window` returns the last T grid states only when all of them are present, else None
with a reason ("not enough history"), so a prediction is never made on a window with a hole in it.
"""

from __future__ import annotations

from collections import Counter, deque

import numpy as np

from humanpred.errors import InputError

#: Longest interval between two samples that is bridged by interpolation, in frames of the model's grid
#: (the dataset gap filler's default is 12 frames; online a shorter bridge keeps windows honest).
DEFAULT_MAX_GAP_FRAMES = 4
#: A time step longer than this (s, either direction) starts a new segment (the stream restarted or its
#: clock jumped): longer than any gap worth bridging, short enough that a segment's grid is filled quickly.
DEFAULT_MAX_JUMP_S = 0.5


class ResampledBuffer:
    """States on a regular grid at ``fps``, the newest ``capacity`` kept.

    Args:
        fps: the model's frame rate (Hz).
        dim: d, the state dimension.
        capacity: grid states kept (>= the window length you will ask for).
        max_gap_s: longest sample interval bridged by interpolation, seconds (default 4 frames).
        snap: fraction of a period within which a sample counts as on the grid (default 1e-6).
        max_jump_s: a time step longer than this (s, either direction) starts a new segment.

    Attributes:
        rejected: reason -> samples not used; segments: segments started after the first; n_missing: grid
            points left missing by a gap.
    """

    def __init__(self, fps: float, dim: int, capacity: int = 256, max_gap_s: float | None = None,
                 snap: float = 1e-6, max_jump_s: float = DEFAULT_MAX_JUMP_S) -> None:
        if not (np.isfinite(fps) and fps > 0):
            raise InputError(f"fps must be a positive number of Hz, got {fps!r}")
        if capacity < 2:
            raise InputError(f"capacity must be >= 2, got {capacity}")
        self.fps, self.dim, self.capacity = float(fps), int(dim), int(capacity)
        self.period = 1.0 / self.fps
        self.max_gap_s = DEFAULT_MAX_GAP_FRAMES * self.period if max_gap_s is None else float(max_gap_s)
        if not self.max_gap_s >= 0:
            raise InputError(f"max_gap_s must be >= 0 seconds, got {max_gap_s}")
        self.snap = float(snap)
        if not self.max_gap_s < max_jump_s:
            raise InputError(f"max_jump_s must be > max_gap_s ({self.max_gap_s} s), got {max_jump_s}")
        self.max_jump_s = float(max_jump_s)
        self.reset()

    def reset(self) -> None:
        """Forget every sample and every count; the next sample starts a new grid."""
        self.rejected: Counter[str] = Counter()
        self.n_missing = 0
        self.segments = 0
        self.new_segment()

    def new_segment(self) -> None:
        """Forget the samples (not the counts); the next sample starts a new grid."""
        self.t0: float | None = None
        self.next_k = 0  # index of the next grid point to fill
        self.states: deque[np.ndarray | None] = deque(maxlen=self.capacity)  # None = missing
        self.last: tuple[float, np.ndarray] | None = None  # the newest usable sample
        self.last_time: float | None = None  # the newest sample's time, usable or not

    @property
    def n_grid(self) -> int:
        """Grid points filled so far (present or missing)."""
        return self.next_k

    def grid_time(self, k: int) -> float:
        assert self.t0 is not None
        return self.t0 + k * self.period

    def push(self, t: float, state: np.ndarray) -> int:
        """Add a sample at time ``t`` (s); returns the number of new grid points (present or missing)."""
        t = float(t)
        x = np.asarray(state, dtype=np.float64).reshape(-1)
        if x.size != self.dim:
            raise InputError(f"a state has {x.size} values; this buffer holds {self.dim}")
        if not np.isfinite(t):
            self.rejected["non-finite time"] += 1
            return 0
        if self.last_time is not None and abs(t - self.last_time) > self.max_jump_s:
            self.new_segment()
            self.segments += 1
        elif self.last_time is not None and t <= self.last_time:
            self.rejected["time not increasing"] += 1
            return 0
        self.last_time = t
        if not np.all(np.isfinite(x)):
            self.rejected["NaN or inf in the state"] += 1
            return 0
        if self.last is not None and t - self.last[0] > self.max_jump_s:  # a long dropout: start over here
            self.new_segment()
            self.segments += 1
            self.last_time = t
        if self.t0 is None:
            self.t0, self.last = t, (t, x.copy())
            self.states.append(x.copy())
            self.next_k = 1
            return 1
        assert self.last is not None
        t_prev, x_prev = self.last
        eps = self.snap * self.period
        added = 0
        while self.grid_time(self.next_k) <= t + eps:
            tg = self.grid_time(self.next_k)
            if abs(tg - t) <= eps:
                value: np.ndarray | None = x.copy()
            elif t - t_prev <= self.max_gap_s + eps and tg > t_prev - eps:
                a = (tg - t_prev) / (t - t_prev)
                value = x_prev + a * (x - x_prev)
            else:
                value = None
                self.n_missing += 1
            self.states.append(value)
            self.next_k += 1
            added += 1
        self.last = (t, x.copy())
        return added

    def window(self, length: int) -> tuple[np.ndarray | None, str]:
        """The newest ``length`` grid states (length, d), or (None, why not)."""
        if length > self.capacity:
            raise InputError(f"a window of {length} needs capacity >= {length}, got {self.capacity}")
        if len(self.states) < length:
            return None, f"not enough history: {len(self.states)} of {length} frames"
        recent = list(self.states)[-length:]
        holes = [i for i, s in enumerate(recent) if s is None]
        if holes:
            return None, (f"not enough history: a gap of more than {self.max_gap_s * 1e3:.0f} ms in the last "
                          f"{length} frames ({len(holes)} missing)")
        return np.stack(recent), ""

    def contiguous(self) -> int:
        """How many of the newest grid states are present without a hole."""
        n = 0
        for s in reversed(self.states):
            if s is None:
                break
            n += 1
        return n
