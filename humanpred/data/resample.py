"""Resampling trajectories to another frame rate, anti-aliased.

The filter: when the new rate is lower, a zero-phase low-pass first (a Butterworth filter of order
:data:`LOWPASS_ORDER` run forward and backward, ``scipy.signal.sosfiltfilt``, cut off at
:data:`CUTOFF_FRACTION` of the new Nyquist frequency), then a cubic spline through the filtered frames,
evaluated on the new grid ``t_j = j / fps_out``. Why this pair:

* the rates in use have no small integer ratio (120.0005 -> 120 Hz, 100 -> 120 Hz, 30 -> 120 Hz), so the
  new grid falls between the old frames and a polyphase decimator by an integer factor does not apply; a
  spline evaluates the motion at any time, and a cubic one keeps velocity and acceleration continuous, as
  the dynamics' windows need;
* the low-pass removes what the new grid cannot hold (above its Nyquist frequency), which would otherwise
  fold back into the band as slow spurious motion (aliasing);
* run forward and backward the filter has zero phase: the motion is not delayed, so the resampled reach
  starts and ends when the original does (a one-pass filter would shift a 30 Hz trajectory by frames).
  Order 8 forward and backward (16 in magnitude) keeps a component at half the new Nyquist frequency within
  0.1 % and removes one at 1.5 times it to < 0.01 % (tests/test_resample.py measures both). The ends are
  padded by odd reflection (``padtype="odd"``), which keeps each end's value and slope.

Raising the rate needs no low-pass (the spline adds nothing above the old Nyquist frequency). Rates that
are one rate (:func:`humanpred.data.rates.same_rate`) pass through untouched, so data at the model's rate is
never altered. Joint angles resample as the other coordinates: the IK gives bounded, continuous values
(joint limits within +-pi, solved frame to frame from the previous solution, never wrapped), so they are
smooth signals like positions; the IK itself runs at the data's own rate, before resampling
(:mod:`humanpred.data.mocap` builds the dataset first, :func:`resample_dataset` resamples it).

The online stream keeps samples at irregular times; :func:`resample_at` applies the same filter to them.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from humanpred._validation import check_finite, check_positive
from humanpred.data.rates import same_rate
from humanpred.errors import InputError

if TYPE_CHECKING:
    from humanpred.data.dataset import Dataset

#: Order of the Butterworth low-pass (run twice: zero phase, order 16 in magnitude).
LOWPASS_ORDER = 8
#: The low-pass cut-off as a fraction of the new Nyquist frequency (fps_out / 2).
CUTOFF_FRACTION = 0.8


def filter_description(fps_in: float, fps_out: float) -> dict[str, Any]:
    """What :func:`resample` does between these rates, for a dataset's or model's metadata (JSON-serialisable)."""
    down = float(fps_out) < float(fps_in) and not same_rate(fps_in, fps_out)
    return {
        "fps_in": float(fps_in),
        "fps_out": float(fps_out),
        "method": "none (one rate)" if same_rate(fps_in, fps_out) else
        ("zero-phase Butterworth low-pass (sosfiltfilt), then cubic spline" if down else "cubic spline"),
        "lowpass_order": LOWPASS_ORDER if down else None,
        "cutoff_hz": CUTOFF_FRACTION * float(fps_out) / 2 if down else None,
    }


def lowpass(x: np.ndarray, fps: float, cutoff_hz: float) -> np.ndarray:
    """``x`` (n, d) sampled at ``fps`` Hz, low-passed at ``cutoff_hz`` with zero phase (see module docstring)."""
    from scipy.signal import butter, sosfiltfilt

    if len(x) < 2 or cutoff_hz >= fps / 2:
        return x
    sos = butter(LOWPASS_ORDER, cutoff_hz, fs=fps, output="sos")
    default_pad = 3 * (2 * len(sos) + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum()))
    return sosfiltfilt(sos, x, axis=0, padtype="odd", padlen=min(int(default_pad), len(x) - 1))


def spline_at(x: np.ndarray, times_in: np.ndarray, times_out: np.ndarray) -> np.ndarray:
    """The cubic spline (not-a-knot) through ``x`` (n, d) at ``times_in`` (n,) s, at ``times_out`` (m,) s -> (m, d).

    ``times_out`` must lie within ``[times_in[0], times_in[-1]]`` (no extrapolation); one frame is returned as is.
    """
    from scipy.interpolate import CubicSpline

    times_out = np.asarray(times_out, dtype=np.float64)
    if len(times_out) and (times_out[0] < times_in[0] - 1e-9 or times_out[-1] > times_in[-1] + 1e-9):
        raise InputError(f"resampling times {times_out[0]:.4g}-{times_out[-1]:.4g} s lie outside the data's "
                         f"{times_in[0]:.4g}-{times_in[-1]:.4g} s")
    if len(x) == 1:
        return np.repeat(x, len(times_out), axis=0)
    return CubicSpline(times_in, x, axis=0)(np.clip(times_out, times_in[0], times_in[-1]))


def n_resampled(n: int, fps_in: float, fps_out: float) -> int:
    """Frames of a trajectory of ``n`` frames at ``fps_in`` resampled to ``fps_out`` (the grid within its span)."""
    return int(np.floor((n - 1) * float(fps_out) / float(fps_in) + 1e-9)) + 1


def resample(x: np.ndarray, fps_in: float, fps_out: float) -> np.ndarray:
    """``x`` (n, d), frames at ``k / fps_in`` s, resampled to ``t_j = j / fps_out`` s (anti-aliased, see the module).

    Returns (m, d) with m = :func:`n_resampled` (the new grid within the old one's span); ``x`` itself when
    the rates are one rate (:func:`~humanpred.data.rates.same_rate`).
    """
    fps_in = check_positive("fps_in", fps_in, "Hz")
    fps_out = check_positive("fps_out", fps_out, "Hz")
    if same_rate(fps_in, fps_out):
        return x
    x = check_finite("trajectory", x, shape=(None, None), hint="(n_frames, d)")
    n = len(x)
    times_in = np.arange(n) / fps_in
    times_out = np.arange(n_resampled(n, fps_in, fps_out)) / fps_out
    if fps_out < fps_in:
        x = lowpass(x, fps_in, CUTOFF_FRACTION * fps_out / 2)
    return spline_at(x, times_in, times_out)


def resample_at(times: np.ndarray, x: np.ndarray, times_out: np.ndarray, fps_out: float) -> np.ndarray:
    """Samples ``x`` (n, d) at increasing, possibly irregular ``times`` (n,) s, at ``times_out`` (m,) s.

    The same filter as :func:`resample` for a grid of rate ``fps_out``: the samples are splined onto a regular
    grid at their median rate, low-passed when that rate is above ``fps_out``, and splined to ``times_out``.
    For the stream's buffer (:mod:`humanpred.online.buffer`): call it on the recent samples with the grid
    times to fill; the zero-phase filter needs samples on both sides, so the newest grid point is exact
    only once a few later samples have arrived (the end is padded by odd reflection meanwhile).
    """
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    x = check_finite("samples", x, shape=(len(times), None), hint="(n_samples, d)")
    if len(times) > 1 and not np.all(np.diff(times) > 0):
        raise InputError("sample times must increase")
    if len(times) < 3:
        return spline_at(x, times, times_out)
    fps_in = 1.0 / float(np.median(np.diff(times)))
    if fps_in <= fps_out or same_rate(fps_in, fps_out):
        return spline_at(x, times, times_out)
    grid = times[0] + np.arange(int(np.floor((times[-1] - times[0]) * fps_in + 1e-9)) + 1) / fps_in
    regular = lowpass(spline_at(x, times, grid), fps_in, CUTOFF_FRACTION * fps_out / 2)
    return spline_at(regular, grid, times_out)


def resample_dataset(ds: Dataset, fps: float) -> Dataset:
    """``ds`` with every trajectory resampled to ``fps`` Hz (:func:`resample`); ``ds`` itself at the same rate.

    Goals (positions at the reach end) are kept; ``meta["resample"]`` records the filter
    (:func:`filter_description`), ``meta["trajectories"]``'s frame numbers stay those of the source clips.
    """
    fps = check_positive("rate", fps, "Hz")
    if same_rate(ds.fps, fps):
        return ds
    trajs = [resample(t, ds.fps, fps) for t in ds.trajectories]
    meta = {**ds.meta, "resample": filter_description(ds.fps, fps)}
    return replace(ds, trajectories=trajs, fps=float(fps), meta=meta,
                   goals=None if ds.goals is None else [g.copy() for g in ds.goals])


__all__ = ["CUTOFF_FRACTION", "LOWPASS_ORDER", "filter_description", "lowpass", "n_resampled", "resample",
           "resample_at", "resample_dataset", "spline_at"]
