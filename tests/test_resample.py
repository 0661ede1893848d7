"""Resampling (humanpred.data.resample): the anti-aliasing filter's pass and stop band, exact pass-through at
one rate, grids, irregular samples, and datasets resampled with their metadata."""

from __future__ import annotations

import numpy as np
import pytest

from humanpred.data.dataset import Dataset
from humanpred.data.rates import format_rate, same_rate
from humanpred.data.resample import filter_description, n_resampled, resample, resample_at, resample_dataset
from humanpred.errors import InputError


def _amplitude(y: np.ndarray, t: np.ndarray, f: float) -> float:
    """Least-squares amplitude of the f-Hz sinusoid in y(t)."""
    A = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t), np.ones_like(t)])
    c = np.linalg.lstsq(A, y, rcond=None)[0]
    return float(np.hypot(c[0], c[1]))


@pytest.mark.parametrize(("fps_in", "fps_out"), [(120.0, 30.0), (120.0, 60.0), (100.0, 30.0)])
def test_a_sinusoid_below_the_new_nyquist_passes(fps_in, fps_out):
    f = 0.5 * fps_out / 2  # half the new Nyquist frequency
    t = np.arange(int(6 * fps_in)) / fps_in
    y = resample(np.sin(2 * np.pi * f * t)[:, None], fps_in, fps_out)[:, 0]
    t_out = np.arange(len(y)) / fps_out
    mid = (t_out > 1.0) & (t_out < t_out[-1] - 1.0)  # away from the padded ends
    assert abs(_amplitude(y[mid], t_out[mid], f) - 1.0) < 2e-3
    np.testing.assert_allclose(y[mid], np.sin(2 * np.pi * f * t_out[mid]), atol=5e-3)  # and with no delay


@pytest.mark.parametrize(("fps_in", "fps_out"), [(120.0, 30.0), (120.0, 60.0)])
def test_a_sinusoid_above_the_new_nyquist_is_removed(fps_in, fps_out):
    f = 1.5 * fps_out / 2  # it would alias to 0.5 of the new Nyquist frequency
    t = np.arange(int(6 * fps_in)) / fps_in
    x = np.sin(2 * np.pi * f * t)[:, None]
    y = resample(x, fps_in, fps_out)[:, 0]
    mid = slice(int(fps_out), len(y) - int(fps_out))
    assert np.sqrt(np.mean(y[mid] ** 2)) < 1e-2
    naive = x[:: int(fps_in // fps_out), 0]  # plain decimation folds it back at full amplitude
    assert np.sqrt(np.mean(naive[mid] ** 2)) > 0.5


def test_one_rate_passes_through_untouched():
    x = np.random.default_rng(0).normal(size=(50, 3))
    assert resample(x, 1 / 0.0083333, 120.0) is x  # CMU's 120.0005 Hz is 120 Hz
    assert same_rate(120.0005, 120.0) and not same_rate(119.8, 120.0)
    assert format_rate(1 / 0.0083333) == "120.0005 Hz" and format_rate(120.0) == "120 Hz"
    assert filter_description(120.0005, 120.0)["cutoff_hz"] is None


def test_upsampling_is_the_spline_through_the_frames():
    t = np.arange(31) / 30.0
    x = np.column_stack([np.sin(2 * t), t ** 2])
    y = resample(x, 30.0, 120.0)
    assert len(y) == n_resampled(31, 30.0, 120.0) == 121
    np.testing.assert_allclose(y[::4], x, atol=1e-12)  # the old frames are on the new grid
    t_out = np.arange(len(y)) / 120.0
    np.testing.assert_allclose(y[:, 0], np.sin(2 * t_out), atol=1e-4)
    np.testing.assert_allclose(y[:, 1], t_out ** 2, atol=1e-10)


def test_a_smooth_reach_keeps_its_shape_and_timing():
    t = np.arange(241) / 120.0
    s = np.clip(t / 2.0, 0, 1)
    x = (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)[:, None] * np.array([0.4, -0.2, 0.3])  # minimum jerk, 2 s
    y = resample(x, 120.0, 30.0)
    assert len(y) == 61
    np.testing.assert_allclose(y, x[::4], atol=2e-4)


def test_irregular_samples_use_the_same_filter():
    rng = np.random.default_rng(1)
    times = np.cumsum(np.full(720, 1 / 120.0) + rng.uniform(-2e-4, 2e-4, 720))
    f_hi, f_lo = 22.5, 5.0
    x = (np.sin(2 * np.pi * f_lo * times) + np.sin(2 * np.pi * f_hi * times))[:, None]
    grid = np.arange(np.ceil(times[0] * 30), np.floor(times[-1] * 30)) / 30.0
    y = resample_at(times, x, grid, 30.0)[:, 0]
    mid = slice(30, len(y) - 30)
    np.testing.assert_allclose(y[mid], np.sin(2 * np.pi * f_lo * grid[mid]), atol=2e-2)
    with pytest.raises(InputError, match="increase"):
        resample_at(times[::-1], x, grid, 30.0)


def test_resample_dataset_records_its_rate_and_filter():
    t = np.arange(121) / 120.0
    ds = Dataset("wrist", [np.column_stack([t, t ** 2, np.sin(t)])], 120.0, ["wrist_x", "wrist_y", "wrist_z"],
                 goals=[np.array([1.0, 1.0, np.sin(1.0)])], meta={"source": "x"})
    out = resample_dataset(ds, 30.0)
    assert out.fps == 30.0 and len(out.trajectories[0]) == 31 and out.meta["source"] == "x"
    assert out.meta["resample"]["fps_in"] == 120.0 and out.meta["resample"]["cutoff_hz"] == pytest.approx(12.0)
    np.testing.assert_allclose(out.goals[0], ds.goals[0])
    assert resample_dataset(ds, 120.0005) is ds
    with pytest.raises(InputError, match="rate"):
        resample_dataset(ds, -30.0)
