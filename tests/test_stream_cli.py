"""``humanpred stream``: replay with JSON and JSON-lines output, live frames over --listen with --publish, the live
viewer's goal spheres in headless Chromium, and bad input."""

from __future__ import annotations

import json
import socket
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from test_viewer import CHROMIUM_FLAGS, _chromium, _hue_pixels  # the project's screenshot helpers
from threadpoolctl import threadpool_limits

from humanpred.cli import main as cli_main
from humanpred.dynamics.gp import GPDynamics
from humanpred.online.protocol import decode, encode, frame_message
from humanpred.online.replay import state_frames


@pytest.fixture(scope="module")
def wrist_model(wrist_gp_file) -> tuple[Path, object]:
    """The shared wrist GP file (tests/conftest.py) and its data."""
    return wrist_gp_file


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_replay_writes_summary_json_and_predictions_npz(wrist_model, tmp_path, capsys):
    model, data = wrist_model
    js, out = tmp_path / "s.json", tmp_path / "s.jsonl"
    rc = cli_main(["stream", "--model", str(model), "--data", "synthetic-reaches", "--trajectory", "50",
                   "--distractors", "4", "--sync-goals", "--json", str(js), "--out", str(out), "--quiet"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "p50 ms" in printed and "rollout" in printed and "goal_inference" in printed
    summary = json.loads(js.read_text())
    assert set(summary["latency_ms"]["rollout"]) == {"p50", "p99"}
    assert len(summary["goals"]) == 5 and np.allclose(summary["goals"][0], data.goals[50])
    assert summary["representation"] == "wrist" and "predictions" not in summary  # the summary holds counts
    n = len(data.trajectories[50])
    preds = [decode(x) for x in out.read_bytes().splitlines()]
    assert [p["frame"] for p in preds] == list(range(3, n, 4)) and len(preds) == summary["counts"]["predictions"]
    last = preds[-1]["goal_posterior"]
    assert len(last) == 5 and abs(sum(last) - 1) < 1e-9 and int(np.argmax(last)) == 0
    assert sum(p["ok"] for p in preds) == len(preds) - 2 == summary["counts"]["ok"]
    past = data.trajectories[50][preds[-1]["frame"] - 9 : preds[-1]["frame"] + 1]
    with threadpool_limits(limits=1, user_api="blas"):  # as the command loads and runs it: the same round-off
        rollout = GPDynamics.load(model).rollout(past, 30)[0]
    assert np.array_equal(np.array(preds[-1]["states"]), rollout)  # JSON floats round-trip
    assert all(p["lag_s"] >= 0 and p["skipped"] == [] and p["session"] == 1 for p in preds)
    assert [p["received"] for p in preds] == [p["frame"] for p in preds]  # nothing dropped: one numbering


def test_replay_with_gp_trajopt_plans_each_prediction_to_a_goal(wrist_model, tmp_path):
    model, data = wrist_model
    js, out = tmp_path / "s.json", tmp_path / "s.jsonl"
    rc = cli_main(["stream", "--model", str(model), "--data", "synthetic-reaches", "--trajectory", "50",
                   "--distractors", "2", "--sync-goals", "--method", "gp_trajopt", "--every", "8",
                   "--json", str(js), "--out", str(out), "--quiet"])
    assert rc == 0
    goals = np.array(json.loads(js.read_text())["goals"])
    preds = [p for p in (decode(x) for x in out.read_bytes().splitlines()) if p["ok"]]
    assert preds
    ends = np.array([p["states"][-1] for p in preds])
    gap = np.linalg.norm(ends[:, None, :] - goals[None, :, :], axis=2).min(axis=1)
    assert np.all(gap < 1e-4), gap  # eq. (5) ends each plan at a candidate goal; a rollout would not


def test_replay_with_the_goal_worker_in_a_process(wrist_model, tmp_path):
    model, data = wrist_model
    js, out = tmp_path / "p.json", tmp_path / "p.jsonl"
    assert cli_main(["stream", "--model", str(model), "--data", "synthetic-reaches", "--trajectory", "50",
                     "--distractors", "4", "--goal-worker", "process", "--json", str(js), "--out", str(out),
                     "--quiet"]) == 0
    summary = json.loads(js.read_text())
    preds = [decode(x) for x in out.read_bytes().splitlines()]
    posts = [p["goal_posterior"] for p in preds if p.get("goal_posterior") is not None]
    assert posts and all(len(p) == 5 and abs(sum(p) - 1) < 1e-9 for p in posts)
    assert "goal_inference" in summary["latency_ms"]


def test_a_client_sends_a_clip_through_listen_and_receives_predictions(wrist_model, tmp_path):
    model, data = wrist_model
    goals = tmp_path / "goals.csv"
    g = data.goals[50]
    goals.write_text(f"# x, y, z (m)\n{g[0]},{g[1]},{g[2]}\n{g[0] + 0.3},{g[1]},{g[2]}\n")
    lp, pp = _free_port(), _free_port()
    rc: list[int] = []
    cmd = ["stream", "--model", str(model), "--listen", f"127.0.0.1:{lp}", "--publish", f"127.0.0.1:{pp}",
           "--goals", str(goals), "--sync-goals", "--every", "4", "--frame", "identity", "--quiet", "--once",
           "--keep-backlog"]
    server = threading.Thread(target=lambda: rc.append(cli_main(cmd)))
    server.start()
    sub = _connect_when_listening(pp)
    time.sleep(0.3)  # let the publisher register the subscriber before frames flow
    src = _connect_when_listening(lp)
    traj = data.trajectories[50]
    lines: list[bytes] = []
    reader = threading.Thread(target=lambda: lines.extend(sub.makefile("rb")))
    reader.start()
    for f, t in state_frames("wrist", traj, data.fps):
        src.sendall(frame_message(t, landmarks=f))
    src.sendall(encode({"type": "end"}))
    src.close()
    server.join(timeout=120)
    reader.join(timeout=30)
    sub.close()
    assert rc == [0]
    msgs = [decode(x) for x in lines]
    assert [m["frame"] for m in msgs] == list(range(3, len(traj), 4))
    with threadpool_limits(limits=1, user_api="blas"):  # as the command loads and runs it: the same round-off
        dyn = GPDynamics.load(model)
        rollouts = {m["frame"]: dyn.rollout(traj[m["frame"] - 9 : m["frame"] + 1], 30)[0] for m in msgs[2:]}
    for m in msgs[2:]:
        assert m["type"] == "prediction" and m["v"] == 1 and m["ok"]
        assert np.array_equal(np.array(m["states"]), rollouts[m["frame"]])  # JSON floats round-trip exactly
        assert len(m["goal_posterior"]) == 2 and m["posterior_age_s"] >= 0
    assert not msgs[0]["ok"] and "not enough history" in msgs[0]["message"]
    assert np.argmax(msgs[-1]["goal_posterior"]) == 0


def test_two_sources_at_once_are_two_sessions_each_with_its_predictor(wrist_model, tmp_path):
    model, data = wrist_model
    lp, pp = _free_port(), _free_port()
    rc: list[int] = []
    cmd = ["stream", "--model", str(model), "--listen", f"127.0.0.1:{lp}", "--publish", f"127.0.0.1:{pp}",
           "--frame", "identity", "--quiet", "--once", "--sources", "2", "--keep-backlog"]
    server = threading.Thread(target=lambda: rc.append(cli_main(cmd)))
    server.start()
    sub = _connect_when_listening(pp)
    lines: list[bytes] = []
    reader = threading.Thread(target=lambda: lines.extend(sub.makefile("rb")))
    reader.start()
    time.sleep(0.3)
    a, b = _connect_when_listening(lp), _connect_when_listening(lp)
    frames_a = list(state_frames("wrist", data.trajectories[50], data.fps))
    frames_b = list(state_frames("wrist", data.trajectories[51], data.fps))
    for (fa, ta), (fb, tb) in zip(frames_a[:100], frames_b[:100], strict=True):
        a.sendall(frame_message(ta, landmarks=fa))
        b.sendall(frame_message(tb + 100.0, landmarks=fb))  # its own clock
    time.sleep(1.0)
    a.sendall(encode({"type": "end"}))
    server.join(timeout=60)
    reader.join(timeout=30)
    for s in (a, b, sub):
        s.close()
    assert rc == [0]
    preds = [m for m in map(decode, lines) if m["type"] == "prediction"]
    by_session = {s: [m for m in preds if m["session"] == s] for s in {m["session"] for m in preds}}
    assert len(by_session) == 2 and all(sum(m["ok"] for m in ms) > 10 for ms in by_session.values())
    clocks = sorted(tuple(sorted({m["t"] >= 100.0 for m in ms})) for ms in by_session.values())
    assert clocks == [(False,), (True,)]  # each session holds one client's frames


def _connect_when_listening(port: int) -> socket.socket:
    deadline = time.monotonic() + 60
    while True:
        try:
            return socket.create_connection(("127.0.0.1", port), timeout=30)
        except OSError:
            assert time.monotonic() < deadline, f"nothing listens on {port}"
            time.sleep(0.05)


def test_bad_input_is_one_line_and_exit_status_2(wrist_model, tmp_path, capsys):
    model, _ = wrist_model
    bad = tmp_path / "goals.csv"
    bad.write_text("0.1,0.2,0.3\n0.1,zero,0.3\n")
    assert cli_main(["stream", "--model", str(model), "--data", "synthetic-reaches", "--goals", str(bad)]) == 2
    assert "goals.csv:2" in capsys.readouterr().err
    assert cli_main(["stream", "--model", str(model), "--listen", "0.0.0.0:5555"]) == 2
    assert "loopback" in capsys.readouterr().err
    assert cli_main(["stream", "--model", str(tmp_path / "none.npz"), "--listen", "127.0.0.1:1", "--publish",
                     "10.0.0.1:5556"]) == 2  # the addresses are checked before the model loads
    assert "loopback" in capsys.readouterr().err
    assert cli_main(["stream", "--model", str(model), "--listen", "127.0.0.1:0", "--sources", "0"]) == 2
    assert "--sources" in capsys.readouterr().err
    assert cli_main(["stream", "--model", str(model), "--data", "synthetic-reaches", "--trajectory", "nope"]) == 2
    assert "nope" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli_main(["stream", "--help"])
    assert "example" in capsys.readouterr().out


@pytest.mark.browser
def test_live_page_shows_goal_spheres_sized_by_probability(wrist_model, tmp_path):
    import matplotlib.image as mimage

    from humanpred.online import OnlinePredictor
    from humanpred.viewer.live import OTHER_GOAL_COLOR, LiveView, goal_radius
    from humanpred.viewer.scene import TARGET_COLOR

    exe = _chromium()
    model, data = wrist_model
    g = data.goals[50]
    goals = np.vstack([g, g + [0.0, 0.3, 0.0], g + [0.0, -0.3, 0.0]])
    online = OnlinePredictor(str(model), goals=goals, reach_frame=(np.zeros(3), np.eye(3)), threaded=False)
    view = LiveView("wrist", goals)
    try:
        assert view.url.startswith("http://127.0.0.1:")
        for f, t in list(state_frames("wrist", data.trajectories[50], data.fps))[:100]:
            p = online.push(f, t)
            if p is not None:
                view.update(p, online.goals)
        assert p.map_goal == 0 and p.goal_posterior[0] > 0.9
        png = tmp_path / "live.png"
        subprocess.run([exe, *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={png}",
                        view.url], capture_output=True, timeout=120, cwd=tmp_path)
        assert png.is_file()
        img = mimage.imread(str(png))[..., :3]
    finally:
        view.close()
    gold, violet = _hue_pixels(img, TARGET_COLOR), _hue_pixels(img, OTHER_GOAL_COLOR)
    assert gold > 300, "no big gold sphere (the most probable goal) in the live page"
    assert 0 < violet < gold, "the less probable goals are not there as smaller violet spheres"
    assert goal_radius(1.0) > 3 * goal_radius(0.0)


def test_lsl_frames_in_and_predictions_out_on_the_loopback(wrist_model, tmp_path):
    pylsl = pytest.importorskip("pylsl")
    from humanpred.online.lsl import channel_layout
    from humanpred.online.names import StreamNames

    model, data = wrist_model
    name = f"humanpred-test-{time.monotonic_ns()}"
    info = pylsl.StreamInfo(name, "Mocap", 6, data.fps, pylsl.cf_double64, name)
    chans = info.desc().append_child("channels")
    labels = ["RHand_x", "RHand_y", "RHand_z", "nose_x", "nose_y", "nose_z"]  # the mocap app's names
    for lab in labels:
        chans.append_child("channel").append_child_value("label", lab)
    assert set(channel_layout(labels, StreamNames("wrist=RHand"))) == {"wrist"}
    outlet = pylsl.StreamOutlet(info)
    js = tmp_path / "lsl.json"
    rc: list[int] = []
    cmd = ["stream", "--model", str(model), "--lsl", name, "--landmarks", "wrist=RHand", "--publish-lsl",
           name + "-out", "--frame", "identity", "--quiet", "--once", "--idle-timeout", "3", "--json", str(js),
           "--sync-goals"]
    server = threading.Thread(target=lambda: rc.append(cli_main(cmd)))
    server.start()
    found = pylsl.resolve_byprop("name", name + "-out", timeout=30)
    assert found, "the prediction stream did not appear"
    inlet = pylsl.StreamInlet(found[0])
    inlet.open_stream(timeout=10)  # an inlet gets the samples pushed after it connects
    desc = inlet.info().desc()
    assert desc.child("humanpred").child_value("horizon") == "30"
    assert desc.child("channels").child("channel").child_value("label") == "wrist_x_1"
    traj = data.trajectories[50]
    assert outlet.wait_for_consumers(30)  # the server's inlet is connected: it gets every sample from here
    for f, _ in state_frames("wrist", traj, data.fps):
        outlet.push_sample([*f["wrist"], 0.0, 0.0, 0.0])
        time.sleep(1 / data.fps)
    server.join(timeout=60)
    samples, _ = inlet.pull_chunk(timeout=2.0, max_samples=1000)
    assert rc == [0]
    assert len(samples) > 10 and np.array(samples).shape[1] == 3 * 30 + 0 + 1
    ok = [s for s in samples if s[-1] == 1.0]
    assert ok and all(np.all(np.isfinite(s[:90])) for s in ok)
    summary = json.loads(js.read_text())
    assert summary["counts"]["ok"] >= len(ok) and summary["counts"]["frames"] > 100


def test_lsl_without_pylsl_names_the_pip_command(wrist_model, monkeypatch, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "pylsl", None)  # import pylsl raises ImportError
    model, _ = wrist_model
    assert cli_main(["stream", "--model", str(model), "--lsl", "mocap", "--quiet"]) == 2
    assert 'pip install "humanpred[lsl]"' in capsys.readouterr().err
