"""The stream at any rate: the resampling buffer against the offline resampler, and streams faster and slower
than the model's rate giving predictions on the model's grid (a 30 Hz and a 120 Hz model)."""

from __future__ import annotations

import json
import time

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


# ---- humanpred stream --horizon SECONDS, --rate, --landmarks ----------------------------------------------
def _replay(model, tmp_path, *extra: str) -> tuple[dict, list[dict]]:
    from humanpred.cli import main as cli_main
    from humanpred.online.protocol import decode

    js, out = tmp_path / "s.json", tmp_path / "s.jsonl"
    assert cli_main(["stream", "--model", str(model), "--data", "synthetic-reaches", "--trajectory", "30",
                     "--json", str(js), "--out", str(out), "--quiet", *extra]) == 0
    return json.loads(js.read_text()), [decode(x) for x in out.read_bytes().splitlines()]


def test_horizon_in_seconds_is_frames_at_the_models_rate(model_30hz, model_120hz, tmp_path):
    summary, preds = _replay(model_30hz, tmp_path, "--horizon", "1s")  # 120 Hz frames, a 30 Hz model
    ok = [p for p in preds if p["ok"]]
    assert summary["horizon"] == 30 and summary["horizon_s"] == pytest.approx(1.0) and summary["fps"] == 30.0
    assert ok and all(len(p["states"]) == 30 and p["fps"] == 30.0 for p in ok)
    assert summary["input_fps"] == pytest.approx(120.0) and summary["resample"]["lag_s"] == pytest.approx(2 / 30)
    summary, preds = _replay(model_120hz, tmp_path, "--horizon", "0.25s")
    assert summary["horizon"] == 30 and all(len(p["states"]) == 30 for p in preds if p["ok"])
    summary, preds = _replay(model_120hz, tmp_path, "--horizon", "12")
    assert summary["horizon"] == 12 and summary["horizon_s"] == pytest.approx(0.1)


def test_rate_replays_the_clip_as_a_device_at_that_rate(model_120hz, tmp_path, capsys):
    from humanpred.cli import main as cli_main

    summary, preds = _replay(model_120hz, tmp_path, "--rate", "100", "--every", "5")
    assert summary["input_fps"] == pytest.approx(100.0) and summary["resample"]["method"] == "cubic spline"
    ok = [p for p in preds if p["ok"]]
    assert ok and all(abs(p["window_t"] * 120 - round(p["window_t"] * 120)) < 1e-6 for p in ok)  # the model's grid
    assert [p["t"] for p in preds][:2] == pytest.approx([4 / 100, 9 / 100])  # frames at 1/100 s
    # --rate with a live source is refused, before the model loads
    assert cli_main(["stream", "--model", "no-such-model.npz", "--listen", "127.0.0.1:0", "--rate", "30"]) == 2
    assert "--rate 30 resamples a replayed --data clip" in capsys.readouterr().err


def test_landmarks_name_the_frames_of_a_live_stream_and_the_rest_are_ignored_once(model_120hz):
    from humanpred.online.names import StreamNames
    from humanpred.online.server import Inbound
    from humanpred.online.session import StreamSessions

    data = open_dataset("synthetic-reaches", "wrist")
    online = OnlinePredictor(model_120hz, every=4, threaded=False, reach_frame=(np.zeros(3), np.eye(3)))
    warnings: list[str] = []
    sessions = StreamSessions(online, [], warn=warnings.append, names=StreamNames("wrist=Subject:RHand"))
    batch = [Inbound({"v": 1, "type": "frame", "t": t, "landmarks": {"rhand": f["wrist"], "nose": [0.0, 0.0, 0.0]}},
                     0.0, i, 1) for i, (f, t) in enumerate(state_frames("wrist", data.trajectories[30], data.fps))]
    for m in batch:  # one frame a turn, as a client at the stream's rate
        sessions.act([m])
    assert sessions.counts["ok"] > 10 and not online.frames.dropouts  # rhand (case, namespace aside) is the wrist
    assert len(warnings) == 1 and "nose" in warnings[0] and "--landmarks" in warnings[0]
    # a canonical name the map gives to another joint is not that landmark
    online.reset()
    sessions = StreamSessions(online, [], warn=warnings.append, names=StreamNames({"wrist": "RHand"}))
    for m in batch[:20]:
        sessions.act([Inbound({**m.message, "landmarks": {"wrist": m.message["landmarks"]["rhand"]}}, 0.0, 0, 1)])
    assert online.frames.dropouts["a needed landmark missing"] == 20 and "maps wrist to RHand" in warnings[-1]


def test_landmarks_name_lsl_channels_and_the_option_is_checked(capsys):
    from humanpred.cli import main as cli_main
    from humanpred.errors import InputError
    from humanpred.online.lsl import channel_layout
    from humanpred.online.names import StreamNames

    labels = ["RWRA_x", "RWRA_y", "RWRA_z", "wrist_x", "wrist_y", "wrist_z", "elbow_x", "elbow_y", "elbow_z", "LFHD_x"]
    layout = channel_layout(labels, StreamNames("wrist=RWRA"))
    assert {k: v.tolist() for k, v in layout.items()} == {"wrist": [0, 1, 2], "elbow": [6, 7, 8]}
    assert channel_layout(labels)["wrist"].tolist() == [3, 4, 5]  # without the map: the canonical labels
    with pytest.raises(InputError, match="--landmarks landmark=NAME"):
        channel_layout(["RWRA_x", "RWRA_y", "RWRA_z"])
    with pytest.raises(SystemExit) as exc:  # a usage error, before anything loads
        cli_main(["stream", "--model", "m.npz", "--lsl", "mocap", "--landmarks", "hand=RWRA"])
    assert exc.value.code == 2 and "unknown landmark 'hand'" in capsys.readouterr().err


def test_landmarks_with_listen_end_to_end(model_120hz, tmp_path):
    import socket
    import threading

    from humanpred.cli import main as cli_main
    from humanpred.online.protocol import encode, frame_message

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    js = tmp_path / "live.json"
    rc: list[int] = []
    cmd = ["stream", "--model", str(model_120hz), "--listen", f"127.0.0.1:{port}", "--frame", "identity", "--once",
           "--keep-backlog", "--quiet", "--landmarks", "wrist=RWRA", "--horizon", "0.1s", "--json", str(js)]
    server = threading.Thread(target=lambda: rc.append(cli_main(cmd)))
    server.start()
    deadline = time.monotonic() + 60
    while True:
        try:
            src = socket.create_connection(("127.0.0.1", port), timeout=10)
            break
        except OSError:
            assert time.monotonic() < deadline, "the server did not listen"
            time.sleep(0.1)
    data = open_dataset("synthetic-reaches", "wrist")
    for f, t in state_frames("wrist", data.trajectories[30], data.fps):
        src.sendall(frame_message(t, landmarks={"RWRA": f["wrist"]}))
    src.sendall(encode({"type": "end"}))
    src.close()
    server.join(timeout=120)
    summary = json.loads(js.read_text())
    assert rc == [0] and summary["counts"]["ok"] > 10 and summary["horizon"] == 12 and not summary["dropouts"]


def test_the_buffers_small_spline_is_scipys_not_a_knot_spline():
    from scipy.interpolate import CubicSpline

    from humanpred.online.buffer import SMALL_SPLINE, cubic_spline

    rng = np.random.default_rng(0)
    for n in (2, 3, 4, 5, 9, SMALL_SPLINE, SMALL_SPLINE + 5):
        t = np.cumsum(rng.uniform(0.5, 1.5, n))
        x = rng.normal(size=(n, 3))
        at = np.concatenate([t[[0, -1]], rng.uniform(t[0], t[-1], 20)])
        np.testing.assert_allclose(cubic_spline(t, x, at), CubicSpline(t, x)(at), rtol=0, atol=1e-12)


def test_the_buffers_low_pass_is_the_offline_one():
    from humanpred.data.resample import CUTOFF_FRACTION, lowpass

    buf = ResampledBuffer(30.0, 3)
    rng = np.random.default_rng(1)
    for n in (2, 3, 10, 28, 40, 200):  # shorter than the padding, and longer
        x = rng.normal(size=(n, 3))
        for fps_in in (120.0, 100.0, 121.2):
            np.testing.assert_allclose(buf._lowpass(x, fps_in), lowpass(x, fps_in, CUTOFF_FRACTION * 30.0 / 2),
                                       rtol=0, atol=1e-13)
