"""A ring buffer of states resampled onto the model's frame grid: any input rate, irregular times, drops, NaN.

Samples ``(t, state)`` arrive at whatever rate and times the stream delivers them. The buffer keeps the
states on the grid ``t_k = t0 + k / fps`` (``t0`` the first accepted sample's time, ``fps`` the rate the
model file records), the grid a model was fitted on, with the filter of the offline resampler
(:mod:`humanpred.data.resample`: a Butterworth low-pass of order
:data:`~humanpred.data.resample.LOWPASS_ORDER` at :data:`~humanpred.data.resample.CUTOFF_FRACTION` of the
model's Nyquist frequency, run forward and backward, then a cubic spline), applied online to a short lagged
window of the newest samples (the steps of :func:`~humanpred.data.resample.resample_at`, the filter's design
kept between calls):

- the input rate is the median interval of the recent samples; when it is the model's rate (within
  :data:`STREAM_RATE_RTOL`) or lower, there is no low-pass (the offline rule) and a grid point is filled as
  soon as a sample at or after it has come (**no added lag**): a sample that coincides with the grid point
  (within ``snap`` of a period) is taken as it is, so a stream at exactly the model's rate passes through bit
  for bit (the replay tests rely on it), and a grid point between samples is the cubic spline through the
  recent samples (a stream slower than the model, e.g. 30 or 100 Hz into a 120 Hz model);
- when the input rate is higher (e.g. 120 Hz into a 30 Hz model), a grid point is filled once the samples
  reach ``lag_s`` past it: the zero-phase filter then sees that much of the motion after the point (and
  :data:`CONTEXT_PERIODS` model frames before it), the rest of its reach at the end being odd reflection.
  This **adds a lag of** ``lag_s`` (default :data:`DEFAULT_LAG_PERIODS` model frames, 67 ms at 30 Hz) between
  the newest sample and the newest grid state: a window, and the prediction made from it, ends that much
  before the newest frame (``Prediction.window_t`` says when). The lag trades against the difference from the
  offline resampler, measured by benchmarks/stream_resample.py (benchmarks/results/stream_resample.json);
- samples at most ``max_gap_s`` apart (a dropped frame or two) are resampled across; a longer gap leaves
  the grid points in it *missing* (the samples before the gap fill their grid points at once, without the
  lag), and the resampling starts over after it;
- a sample with NaN or inf, or one whose time is not after the previous sample's, is not used
  (``rejected`` counts it, with the reason): a NaN never reaches a window;
- a sample more than ``max_jump_s`` away from the previous one, later or earlier, starts a new *segment*:
  the grid starts over at it (``segments`` counts them), so that a jump never fills a grid of missing
  frames and the work per sample stays bounded by ``max_jump_s * fps`` grid points.

:meth:`ResampledBuffer.window` returns the last T grid states only when all of them are present, else None
with a reason ("not enough history"), so a prediction is never made on a window with a hole in it.
"""

from __future__ import annotations

import statistics
from collections import Counter, deque
from typing import Any

import numpy as np

from humanpred.data.resample import CUTOFF_FRACTION, LOWPASS_ORDER, filter_description, spline_at
from humanpred.errors import InputError

#: Longest interval between two samples that is bridged by interpolation, in frames of the model's grid
#: (the dataset gap filler's default is 12 frames; online a shorter bridge keeps windows honest).
DEFAULT_MAX_GAP_FRAMES = 4
#: A time step longer than this (s, either direction) starts a new segment (the stream restarted or its
#: clock jumped): longer than any gap worth bridging, short enough that a segment's grid is filled quickly.
DEFAULT_MAX_JUMP_S = 0.5
#: Model frames of samples after a grid point before it is low-passed (an input faster than the model): the
#: lag this adds, against the difference from the offline resampler (benchmarks/stream_resample.py).
DEFAULT_LAG_PERIODS = 2
#: Model frames of samples before a grid point that the low-pass sees (the filter's memory; further back a
#: sample changes the point by less than the lag's error, benchmarks/stream_resample.py).
CONTEXT_PERIODS = 8
#: An input rate within this relative difference of the model's counts as the model's rate for the choice of
#: filter (no low-pass, no lag): a stream's clock jitter moves the median interval by a few per cent, and
#: aliasing from a 5 % faster input is above the filter's cut-off (0.8 of the model's Nyquist frequency) anyway.
STREAM_RATE_RTOL = 0.05
#: Sample intervals whose median is the input rate.
RATE_INTERVALS = 31
#: Most samples kept for the resampling window (a very fast input keeps its newest ones).
MAX_RECENT_SAMPLES = 4096


#: Samples up to which :func:`cubic_spline` solves its system itself (dense); more go to scipy's CubicSpline.
SMALL_SPLINE = 64


def cubic_spline(times: np.ndarray, x: np.ndarray, times_out: np.ndarray) -> np.ndarray:
    """The not-a-knot cubic spline through ``x`` (n, d) at increasing ``times`` (n,) s, at ``times_out`` (m,) s
    within them -> (m, d): :func:`humanpred.data.resample.spline_at` (scipy's CubicSpline), solved directly for
    the few samples of a stream's window, where scipy's set-up costs more than the solve (identical to it within
    rounding, tests/test_stream_rates.py)."""
    n = len(times)
    if n > SMALL_SPLINE or n < 3:
        return spline_at(x, times, times_out)
    dx = np.diff(times)
    slope = np.diff(x, axis=0) / dx[:, None]
    A = np.zeros((n, n))
    b = np.empty((n, x.shape[1]))
    if n == 3:  # one parabola through the three points (scipy's rule for not-a-knot at both ends)
        A[0, :2] = 1.0
        A[1] = dx[1], 2 * (dx[0] + dx[1]), dx[0]
        A[2, 1:] = 1.0
        b[0], b[1], b[2] = 2 * slope[0], 3 * (dx[0] * slope[1] + dx[1] * slope[0]), 2 * slope[1]
    else:
        i = np.arange(1, n - 1)
        A[i, i] = 2 * (dx[:-1] + dx[1:])
        A[i, i + 1] = dx[:-1]
        A[i, i - 1] = dx[1:]
        b[1:-1] = 3 * (dx[1:, None] * slope[:-1] + dx[:-1, None] * slope[1:])
        d0, d1 = dx[0] + dx[1], dx[-2] + dx[-1]
        A[0, 0], A[0, 1] = dx[1], d0
        b[0] = ((dx[0] + 2 * d0) * dx[1] * slope[0] + dx[0] ** 2 * slope[1]) / d0
        A[-1, -1], A[-1, -2] = dx[-2], d1
        b[-1] = (dx[-1] ** 2 * slope[-2] + (2 * d1 + dx[-1]) * dx[-2] * slope[-1]) / d1
    s = np.linalg.solve(A, b)  # the slopes at the samples
    k = np.clip(np.searchsorted(times, times_out, side="right") - 1, 0, n - 2)
    h, u = dx[k][:, None], (np.asarray(times_out) - times[k])[:, None]
    c = (s[k] + s[k + 1] - 2 * slope[k]) / h
    return x[k] + u * (s[k] + u * ((slope[k] - s[k]) / h - c + u * c / h))


class ResampledBuffer:
    """States on a regular grid at ``fps``, the newest ``capacity`` kept.

    Args:
        fps: the model's frame rate (Hz).
        dim: d, the state dimension.
        capacity: grid states kept (>= the window length you will ask for).
        max_gap_s: longest sample interval bridged by interpolation, seconds (default 4 frames).
        snap: fraction of a period within which a sample counts as on the grid (default 1e-6).
        max_jump_s: a time step longer than this (s, either direction) starts a new segment.
        lag_s: with an input faster than ``fps``, the time (s) after a grid point that the samples must
            reach before it is low-passed and filled (default :data:`DEFAULT_LAG_PERIODS` model frames).

    Attributes:
        rejected: reason -> samples not used; segments: segments started after the first; n_missing: grid
            points left missing by a gap; input_fps: the input's rate (Hz) estimated from the recent samples
            (None before two).
    """

    def __init__(self, fps: float, dim: int, capacity: int = 256, max_gap_s: float | None = None,
                 snap: float = 1e-6, max_jump_s: float = DEFAULT_MAX_JUMP_S, lag_s: float | None = None) -> None:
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
        self.lag_s = DEFAULT_LAG_PERIODS * self.period if lag_s is None else float(lag_s)
        if not (np.isfinite(self.lag_s) and 0 <= self.lag_s < self.max_jump_s):
            raise InputError(f"lag_s must be >= 0 and < max_jump_s ({self.max_jump_s} s), got {lag_s}")
        self.context_s = CONTEXT_PERIODS * self.period
        self._sos: dict[float, tuple[np.ndarray, np.ndarray, int]] = {}  # input rate -> the low-pass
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
        self._recent: deque[tuple[float, np.ndarray]] = deque(maxlen=MAX_RECENT_SAMPLES)  # since the last gap
        self.input_fps: float | None = None
        self._intervals: deque[float] = deque(maxlen=RATE_INTERVALS)

    @property
    def n_grid(self) -> int:
        """Grid points filled so far (present or missing)."""
        return self.next_k

    @property
    def lowpass(self) -> bool:
        """True when the input is faster than the model's rate (:data:`STREAM_RATE_RTOL`): low-pass, with lag."""
        return self.input_fps is not None and self.input_fps > self.fps * (1.0 + STREAM_RATE_RTOL)

    def filter(self) -> dict[str, Any]:
        """The filter in use, as :func:`~humanpred.data.resample.filter_description` says it, with the lag (s)."""
        near = self.input_fps is None or abs(self.input_fps - self.fps) <= STREAM_RATE_RTOL * self.fps
        fps_in = self.fps if near else float(self.input_fps)  # type: ignore[arg-type]
        return {**filter_description(fps_in, self.fps), "lag_s": self.lag_s if self.lowpass else 0.0}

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
            self._recent.append((t, x.copy()))
            self.states.append(x.copy())
            self.next_k = 1
            return 1
        assert self.last is not None
        eps = self.snap * self.period
        added = 0
        t_prev = self.last[0]
        if t - t_prev > self.max_gap_s + eps:  # a gap: what the samples before it cover, then missing points
            added += self._fill(t_prev)
            while self.grid_time(self.next_k) < t - eps:
                self._append(None)
                self.n_missing += 1
                added += 1
            self._recent.clear()
        self._recent.append((t, x.copy()))
        self.last = (t, x.copy())
        self._estimate_rate()
        added += self._fill(t - self.lag_s if self.lowpass else t)
        return added

    def _append(self, value: np.ndarray | None) -> None:
        self.states.append(value)
        self.next_k += 1

    def _estimate_rate(self) -> None:
        """The input rate from the median of the newest sample intervals (not across a gap)."""
        if len(self._recent) >= 2:
            self._intervals.append(self._recent[-1][0] - self._recent[-2][0])
            self.input_fps = 1.0 / statistics.median(self._intervals)

    def _fill(self, upto: float) -> int:
        """Fill the grid points at times <= ``upto`` from the recent samples (the filter of the module
        docstring); drop the samples no later point needs."""
        eps = self.snap * self.period
        n = 0
        while self.grid_time(self.next_k + n) <= upto + eps:
            n += 1
        if n == 0 or not self._recent:
            return 0
        newest_t, newest = self._recent[-1]
        if n == 1 and not self.lowpass and abs(newest_t - self.grid_time(self.next_k)) <= eps:
            self._append(newest.copy())  # the sample is on the grid (a stream at the model's rate)
            self._prune(newest_t - self.context_s)
            return 1
        tg = self.t0 + (self.next_k + np.arange(n)) * self.period  # type: ignore[operator]
        recent = list(self._recent)
        times = np.fromiter((s[0] for s in recent), dtype=np.float64, count=len(recent))
        xs = np.stack([s[1] for s in recent])
        values = None
        if not self.lowpass:  # the model's rate or slower: samples on the grid as they are, a spline between
            idx = np.clip(np.searchsorted(times, tg - eps), 0, len(times) - 1)
            on_grid = np.abs(times[idx] - tg) <= eps
            if on_grid.all():
                values = xs[idx]
        if values is None:
            lo = int(np.searchsorted(times, tg[0] - self.context_s, side="right")) - 1
            hi = int(np.searchsorted(times, tg[-1] + self.lag_s + eps, side="right")) + 1
            lo, hi = max(lo, 0), min(hi, len(times))
            values = self._resample(times[lo:hi], xs[lo:hi], tg)
            if not self.lowpass:
                idx = np.clip(np.searchsorted(times, tg - eps), 0, len(times) - 1)
                on_grid = np.abs(times[idx] - tg) <= eps
                values[on_grid] = xs[idx[on_grid]]
        for v in values:
            self._append(np.array(v, dtype=np.float64))
        self._prune(float(tg[-1]) + self.period - self.context_s)  # the next point's context
        return n

    def _prune(self, keep_from: float) -> None:
        """Drop the samples before ``keep_from`` (s) but the newest one before it."""
        while len(self._recent) > 2 and self._recent[1][0] < keep_from:
            self._recent.popleft()

    def _resample(self, times: np.ndarray, xs: np.ndarray, tg: np.ndarray) -> np.ndarray:
        """The samples ``xs`` (n, d) at ``times`` (n,) s at the grid times ``tg`` (m,) s: splined onto a regular
        grid at their median rate (they are that grid when they are regular), low-passed when that is above the
        model's rate, splined to ``tg`` (as :func:`humanpred.data.resample.resample_at`; a grid time past the
        regular grid's end takes its end). Irregular samples are splined onto a grid at their median rate
        rounded up to a 1 % step, so that the filter's design is computed once per step."""
        if len(times) < 3:
            return cubic_spline(times, xs, np.clip(tg, times[0], times[-1]))
        steps = np.diff(times)
        fps_in = self.input_fps or 1.0 / float(np.median(steps))
        if fps_in <= self.fps * (1.0 + STREAM_RATE_RTOL):
            return cubic_spline(times, xs, np.clip(tg, times[0], times[-1]))
        if float(steps.max() - steps.min()) <= 1e-6 / fps_in:  # regular samples: they are the grid
            grid, regular = times, xs
        else:
            fps_in = self.fps * 1.01 ** np.ceil(np.log(fps_in / self.fps) / np.log(1.01))
            grid = times[0] + np.arange(int(np.floor((times[-1] - times[0]) * fps_in + 1e-9)) + 1) / fps_in
            regular = cubic_spline(times, xs, grid)
        regular = self._lowpass(regular, fps_in)
        return cubic_spline(grid, regular, np.clip(tg, grid[0], grid[-1]))

    def _lowpass(self, x: np.ndarray, fps_in: float) -> np.ndarray:
        """:func:`humanpred.data.resample.lowpass` at the model's cut-off (``sosfiltfilt``'s steps: odd
        extension, the filter forward and backward from its steady state), its design and initial state kept per
        input rate: scipy's ``sosfiltfilt`` recomputes both at each call, which costs more than the filtering."""
        from scipy.signal import butter, sosfilt, sosfilt_zi

        if len(x) < 2:
            return x
        got = self._sos.get(fps_in)
        if got is None:
            if len(self._sos) >= 64:
                self._sos.clear()
            sos = butter(LOWPASS_ORDER, CUTOFF_FRACTION * self.fps / 2, fs=fps_in, output="sos")
            taps = 2 * len(sos) + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum())
            got = self._sos[fps_in] = (sos, sosfilt_zi(sos)[:, :, None], 3 * int(taps))
        sos, zi, pad = got
        pad = min(pad, len(x) - 1)
        ext = np.concatenate([2 * x[0] - x[pad:0:-1], x, 2 * x[-1] - x[-2 : -(pad + 2) : -1]]) if pad else x
        y, _ = sosfilt(sos, ext, axis=0, zi=zi * ext[0])
        y, _ = sosfilt(sos, y[::-1], axis=0, zi=zi * y[-1])
        y = y[::-1]
        return y[pad:-pad] if pad else y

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
