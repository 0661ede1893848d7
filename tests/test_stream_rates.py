"""The stream at any rate: the resampling buffer against the offline resampler, and streams faster and slower
than the model's rate giving predictions on the model's grid (a 30 Hz and a 120 Hz model)."""

from __future__ import annotations

import numpy as np
import pytest

from humanpred.data.resample import resample
from humanpred.data.sources import open_dataset
from humanpred.dynamics.gp import GPDynamics
from humanpred.online import OnlinePredictor, ResampledBuffer
from humanpred.online.buffer import DEFAULT_LAG_PERIODS
from humanpred.online.replay import state_frames


def _motion(fps: float, seconds: float = 3.0, tremor_m: float = 0.002) -> np.ndarray:
    """A smooth reach-like wrist path (n, 3) in metres at ``fps``, with a 25 Hz tremor of ``tremor_m``."""
    t = np.arange(int(seconds * fps)) / fps
    return np.column_stack([0.3 * np.sin(1.3 * t), 0.2 * np.cos(0.9 * t),
                            0.1 * t + tremor_m * np.sin(2 * np.pi * 25 * t)])


def _stream(buf: ResampledBuffer, x: np.ndarray, fps: float) -> np.ndarray:
    for i, s in enumerate(x):
        buf.push(i / fps, s)
    return np.stack([s for s in buf.states])


def test_a_faster_stream_is_low_passed_like_the_offline_resampler_with_the_documented_lag():
    x = _motion(120.0)
    buf = ResampledBuffer(30.0, 3, capacity=1000)
    online = _stream(buf, x, 120.0)
    offline = resample(x, 120.0, 30.0)
    assert buf.lowpass and buf.input_fps == pytest.approx(120.0)
    # the newest grid point waits for the lag: DEFAULT_LAG_PERIODS model frames behind the newest sample
    newest = (len(x) - 1) / 120.0
    assert newest - buf.grid_time(buf.n_grid - 1) == pytest.approx(DEFAULT_LAG_PERIODS / 30.0, abs=1 / 30.0)
    inner = slice(8, len(online) - 2)
    np.testing.assert_allclose(online[inner], offline[inner], atol=5e-4)  # within 0.5 mm of the offline filter
    # the 25 Hz tremor (above the 30 Hz grid's Nyquist frequency) is removed, as offline: a linear
    # interpolation of the samples would keep it (aliased), up to its 2 mm amplitude
    smooth = resample(_motion(120.0, tremor_m=0.0), 120.0, 30.0)
    assert np.abs(online[inner, 2] - smooth[inner, 2]).max() < 5e-4
    linear = np.interp(np.arange(len(online)) / 30.0, np.arange(len(x)) / 120.0, x[:, 2])
    assert np.abs(linear[inner] - smooth[inner, 2]).max() > 1e-3
    assert buf.filter()["lowpass_order"] is not None and buf.filter()["lag_s"] == pytest.approx(2 / 30.0)


def test_a_slower_stream_is_splined_without_lag_and_the_models_rate_passes_through():
    x = _motion(100.0, tremor_m=0.0)
    buf = ResampledBuffer(120.0, 3, capacity=1000)
    online = _stream(buf, x, 100.0)
    offline = resample(x, 100.0, 120.0)
    assert not buf.lowpass and buf.grid_time(buf.n_grid - 1) > (len(x) - 2) / 100.0  # no lag
    np.testing.assert_allclose(online[4:-2], offline[4 : len(online) - 2], atol=2e-5)
    assert buf.filter()["method"] == "cubic spline" and buf.filter()["lag_s"] == 0.0
    same = _stream(ResampledBuffer(120.0, 3, capacity=1000), x, 120.0)  # the model's rate: bit for bit
    assert np.array_equal(same, x)


@pytest.fixture(scope="session")
def model_30hz(tmp_path_factory):
    """A tiny wrist model fitted on the synthetic reaches resampled to 30 Hz (``open_dataset(..., rate=30)``)."""
    data = open_dataset("synthetic-reaches", "wrist", rate=30)
    assert data.fps == 30.0
    dyn = GPDynamics(history=5, window_encoding="relative", max_windows=150, optimize=False)
    dyn.fit(data.trajectories[:20])
    path = tmp_path_factory.mktemp("rates") / "wrist30.npz"
    dyn.save(path, extra={"representation": "wrist", "fps": data.fps, "state_names": data.state_names})
    return path


@pytest.fixture(scope="module")
def model_120hz(tmp_path_factory):
    data = open_dataset("synthetic-reaches", "wrist")
    dyn = GPDynamics(history=10, window_encoding="relative", max_windows=150, optimize=False)
    dyn.fit(data.trajectories[:20])
    path = tmp_path_factory.mktemp("rates") / "wrist120.npz"
    dyn.save(path, extra={"representation": "wrist", "fps": data.fps, "state_names": data.state_names})
    return path


def _predictions(model, fps_in: float, every: int, horizon: int) -> tuple[list, OnlinePredictor]:
    data = open_dataset("synthetic-reaches", "wrist")
    traj = resample(data.trajectories[30], data.fps, fps_in)
    online = OnlinePredictor(model, every=every, horizon=horizon, threaded=False,
                             reach_frame=(np.zeros(3), np.eye(3)))
    out = [p for f, t in state_frames("wrist", traj, fps_in) if (p := online.push(f, t)) is not None and p.ok]
    return out, online


def test_a_120hz_stream_against_a_30hz_model_predicts_on_the_models_grid(model_30hz):
    preds, online = _predictions(model_30hz, 120.0, every=4, horizon=30)
    assert online.fps == 30.0 and online.buffer.lowpass and len(preds) > 5
    for p in preds:
        k = p.window_t * 30.0
        assert k == pytest.approx(round(k), abs=1e-6)  # the window ends on the 30 Hz grid (t0 = 0)
        assert p.states.shape == (30, 3)  # D = 30 steps of 1/30 s: 1 s
        assert p.t - p.window_t == pytest.approx(DEFAULT_LAG_PERIODS / 30.0, abs=1 / 30.0 + 1e-9)  # the lag


def test_a_100hz_stream_against_a_120hz_model_predicts_on_the_models_grid(model_120hz):
    preds, online = _predictions(model_120hz, 100.0, every=5, horizon=12)
    assert online.fps == 120.0 and not online.buffer.lowpass and len(preds) > 5
    for p in preds:
        k = p.window_t * 120.0
        assert k == pytest.approx(round(k), abs=1e-6) and p.states.shape == (12, 3)
        assert 0 <= p.t - p.window_t < 1 / 120.0 + 1e-9  # the newest grid point at or before the frame: no lag
