"""``humanpred stream --listen/--publish`` as a server: one process survives careless and hostile clients
(each case group below), and after each a well-behaved client still gets predictions.

All traffic goes to 127.0.0.1; every wait is bounded (socket timeouts, deadlines).
"""

from __future__ import annotations

import json
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from humanpred.online.protocol import decode, encode, frame_message
from humanpred.online.replay import clip_frames, state_frames

ROOT = Path(__file__).resolve().parents[1]
HOST = "127.0.0.1"


class Server:
    """The subprocess, its ports and a publish client collecting every line it receives."""

    def __init__(self, proc: subprocess.Popen, listen: int, publish: int, summary: Path) -> None:
        self.proc, self.listen, self.publish, self.summary = proc, listen, publish, summary
        self.lines: list[dict] = []
        self.sub = socket.create_connection((HOST, publish), timeout=30)
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        with self.sub.makefile("rb") as f:
            for line in f:
                self.lines.append(decode(line))

    def predictions(self) -> list[dict]:
        return [m for m in list(self.lines) if m["type"] == "prediction"]

    def alive(self) -> bool:
        return self.proc.poll() is None


def _ports(proc: subprocess.Popen, out: queue.Queue) -> tuple[int, int]:
    found: dict[str, int] = {}
    deadline = time.monotonic() + 120
    while len(found) < 2:
        assert proc.poll() is None, f"the server exited: {proc.stderr.read() if proc.stderr else ''}"
        try:
            line = out.get(timeout=0.5)
        except queue.Empty:
            assert time.monotonic() < deadline, "the server did not say its ports in time"
            continue
        for key, word in (("listen", "listening for frames on "), ("publish", "publishing predictions on ")):
            if line.startswith(word):
                found[key] = int(line.strip().rpartition(":")[2])
    return found["listen"], found["publish"]


@pytest.fixture(scope="module")
def data(wrist_gp_file):
    return wrist_gp_file[1]


@pytest.fixture(scope="module")
def server(tmp_path_factory, wrist_gp_file, data):
    tmp = tmp_path_factory.mktemp("server")
    model = wrist_gp_file[0]  # the shared wrist GP (tests/conftest.py)
    goals = tmp / "goals.csv"
    g = data.goals[50]
    goals.write_text(f"{g[0]},{g[1]},{g[2]}\n{g[0] + 0.3},{g[1]},{g[2]}\n")
    summary = tmp / "summary.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "humanpred.cli", "stream", "--model", str(model), "--listen", f"{HOST}:0",
           "--publish", f"{HOST}:0", "--goals", str(goals), "--frame", "identity", "--quiet", "--idle-timeout",
           "1.5", "--json", str(summary), "--out", str(tmp / "out.jsonl")]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp)
    out: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [out.put(x) for x in proc.stdout], daemon=True).start()
    srv = Server(proc, *_ports(proc, out), summary)
    yield srv
    if srv.alive():
        proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        srv.sub.close()


def _connect(port: int) -> socket.socket:
    return socket.create_connection((HOST, port), timeout=10)


def _reply(sock: socket.socket, limit_s: float = 10.0) -> dict | None:
    """The line the server answers (None: it closed without one)."""
    sock.settimeout(limit_s)
    data = b""
    try:
        while not data.endswith(b"\n"):
            chunk = sock.recv(1 << 16)
            if not chunk:
                break
            data += chunk
    except (ConnectionResetError, BrokenPipeError):
        pass
    return decode(data) if data.strip() else None


def _closed(sock: socket.socket, limit_s: float = 10.0) -> bool:
    sock.settimeout(limit_s)
    try:
        while sock.recv(1 << 16):
            pass
    except (ConnectionResetError, BrokenPipeError):
        pass
    return True


def _good_client(server: Server, data, n: int = 80, frames=None) -> None:
    """Stream a synthetic reach (or ``frames``); the publish client must then see a new ok prediction."""
    before = sum(m["ok"] for m in server.predictions())
    frames = state_frames("wrist", data.trajectories[50], data.fps) if frames is None else frames
    with _connect(server.listen) as s:
        for i, (f, t) in enumerate(frames):
            if i == n:
                break
            s.sendall(frame_message(t, landmarks=f))
            time.sleep(0.002)
        s.sendall(encode({"type": "end"}))
        _closed(s)
    deadline = time.monotonic() + 30
    while sum(m["ok"] for m in server.predictions()) <= before:
        assert time.monotonic() < deadline, "no prediction for the good client"
        assert server.alive()
        time.sleep(0.05)


def _refused(server: Server, payload: bytes, match: str) -> dict:
    with _connect(server.listen) as s:
        try:
            s.sendall(payload)
        except (ConnectionResetError, BrokenPipeError):
            pass
        reply = _reply(s)
    assert reply is not None and reply["type"] == "error" and reply["v"] == 1, payload[:60]
    assert match in reply["message"] and isinstance(reply["line"], int), reply
    return reply


def test_probes_half_lines_and_unknown_or_missing_landmarks_do_not_end_the_server(server, data):
    _refused(server, b"x\n", "not JSON")
    with _connect(server.listen) as s:
        s.sendall(b'{"v": 1, "type": "fra')  # half a line, then gone
    with _connect(server.listen):
        pass  # a port probe
    with _connect(server.listen) as s:  # an unknown name is ignored, a missing landmark is a dropout
        s.sendall(frame_message(0.0, landmarks={"nose": np.zeros(3), "wrist": np.zeros(3)}))
        s.sendall(frame_message(0.01, landmarks={"pelvis": np.zeros(3)}))
        s.sendall(frame_message(0.02, q=np.zeros(17)))  # joint angles for a wrist model: refused, counted
        s.sendall(encode({"type": "end"}))
        assert _closed(s)
    time.sleep(0.2)
    assert server.alive()
    _good_client(server, data)


def test_decoder_abuse_gets_one_error_line_each(server, data):
    good = json.dumps({"v": 1, "type": "frame", "t": 0.0, "landmarks": {"wrist": [0.1, 0.2, 0.3]}})
    cases = [
        (b"[" * 100_000 + b"\n", "nested"),
        (b'{"v": 1, "type": "frame", "t": ' + b"9" * 5000 + b', "landmarks": {}}\n', "not JSON"),
        (('{"v": 1, "type": "frame", "t": 0, "landmarks": {"wrist": [%s, 0, 0]}}\n' % ("9" * 400)).encode(), "JSON"),
        (b'{"v": 1, "type": "prediction"}\n', "'type'"),
        (good.replace('"v": 1', '"v": true').encode() + b"\n", "'v'"),
        (good.replace('"v": 1', '"v": 1.0').encode() + b"\n", "'v'"),
        (good.replace("0.1", '"0.3"').encode() + b"\n", "landmarks.wrist"),
        (good.replace("0.1", '"nan"').encode() + b"\n", "landmarks.wrist"),
        (good.replace("0.1", "true").encode() + b"\n", "landmarks.wrist"),
        (good.replace("0.1", "NaN").encode() + b"\n", "not JSON"),
        (good.replace('"t": 0.0', '"t": 1e400').encode() + b"\n", "not JSON"),
    ]
    for payload, match in cases:
        reply = _refused(server, good.encode() + b"\n" + payload, match)
        assert reply["line"] == 2 and "message line 2" in reply["message"]
    _refused(server, b"{" + b" " * (2 << 20), "longer than")  # a 2 MiB line without a newline
    assert server.alive()
    _good_client(server, data)


def test_idle_clients_and_a_flood_of_connections(server, data):
    with _connect(server.listen) as idle:
        t0 = time.monotonic()
        reply = _reply(idle, limit_s=15)
        assert reply is not None and "idle" in reply["message"] and time.monotonic() - t0 < 10
    flood = [_connect(server.listen) for _ in range(200)]
    try:
        _good_client(server, data)
    finally:
        for s in flood:
            s.close()


def test_a_jump_in_time_and_implausible_frames_neither_hang_nor_publish_them(server, data):
    frames = list(state_frames("wrist", data.trajectories[50], data.fps))
    n0 = len(server.predictions())
    with _connect(server.listen) as s:
        for f, t in frames[:120]:
            s.sendall(frame_message(t, landmarks=f))
        s.sendall(frame_message(1e9, landmarks=frames[120][0]))
        far = {"wrist": np.array([1e6, 0.0, 0.0])}
        for k in range(20):
            s.sendall(frame_message(1e9 + (k + 1) / data.fps, landmarks=far))
        s.sendall(encode({"type": "end"}))
        _closed(s)
    t0 = time.monotonic()
    _good_client(server, data)
    assert time.monotonic() - t0 < 20
    for m in server.predictions()[n0:]:
        if m["ok"]:
            assert np.all(np.abs(np.array(m["joints"]["wrist"])) < 10)


def test_publish_clients_get_the_latest_prediction_at_once_and_heartbeats(server, data):
    late = _connect(server.publish)
    first = _reply(late)
    assert first is not None and first["type"] in ("prediction", "heartbeat")
    if first["type"] == "heartbeat":  # the latest prediction comes first when there is one
        assert not server.predictions()
    deadline = time.monotonic() + 10
    while not any(m["type"] == "heartbeat" for m in server.lines):
        assert time.monotonic() < deadline, "no heartbeat in 10 s"
        time.sleep(0.1)
    _good_client(server, data, n=140)
    late.close()
    assert server.alive()


def test_a_reader_that_never_reads_is_dropped_and_never_blocks_the_server():
    from humanpred.online.server import StreamServer

    srv = StreamServer(None, f"{HOST}:0", send_buffer=64 << 10)
    try:
        stuck = socket.socket()
        stuck.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        stuck.connect(srv.publish_address)
        good = _connect(srv.publish_address[1])
        got = bytearray()
        line = encode({"type": "prediction", "pad": "x" * 10_000})
        t0 = time.monotonic()
        for _ in range(5000):  # bounded: about 50 MB at most
            srv.publish(line)
            srv.turn()
            good.settimeout(0.001)
            try:
                got += good.recv(1 << 20)
            except TimeoutError:
                pass
            if srv.counts["publish_dropped"]:
                break
        assert srv.counts["publish_dropped"] == 1 and srv.n_readers() == 1
        assert time.monotonic() - t0 < 30 and got.startswith(line)
        stuck.close()
        good.close()
    finally:
        srv.close()


def test_an_hdm05_clip_streamed_live_gets_predictions(server, data, hdm05_dir):
    from humanpred.data.mocap import load_clips

    clip = load_clips(next(iter(sorted((hdm05_dir / "grabHighR").glob("*.amc")))))[0]
    _good_client(server, data, n=240, frames=clip_frames(clip))


def test_sigterm_flushes_the_outputs_and_exits_cleanly(server, data):
    _good_client(server, data)
    server.proc.send_signal(signal.SIGTERM)
    assert server.proc.wait(timeout=60) == 0
    summary = json.loads(server.summary.read_text())
    assert summary["counts"]["sessions"] >= 5 and summary["counts"]["ok"] > 0
    assert summary["lag_ms"]["p99"] >= 0
    out = [json.loads(x) for x in (server.summary.parent / "out.jsonl").read_text().splitlines()]
    assert len(out) == summary["counts"]["predictions"] and len({m["session"] for m in out}) >= 3


def test_a_client_following_one_that_just_hung_up_is_not_refused():
    from humanpred.online.server import StreamServer

    srv = StreamServer(f"{HOST}:0")
    try:
        line = frame_message(0.0, landmarks={"wrist": np.zeros(3)})
        for k in range(5):
            a, b = _connect(srv.address[1]), _connect(srv.address[1])
            a.sendall(line)
            first = [m for _ in range(10) for m in srv.turn(0.05)]  # accept both, then read a
            assert [m.session for m in first] == [2 * k + 1]  # a is the source
            b.sendall(line)  # b's frame is ready before a's hang-up: b is read first in the next turn
            time.sleep(0.05)
            a.close()
            time.sleep(0.05)
            batch = srv.turn(0.5)
            assert srv.counts["errors"] == 0, srv.errors
            assert sorted((m.session, m.message["type"]) for m in batch) == [(2 * k + 1, "end"), (2 * k + 2, "frame")]
            b.close()
            srv.turn(0.1)
    finally:
        srv.close()


def test_a_source_that_hung_up_with_bytes_unread_does_not_refuse_the_next_client():
    from humanpred.online.server import READ_PER_TURN, StreamServer

    srv = StreamServer(f"{HOST}:0")
    try:
        line = frame_message(0.0, landmarks={"wrist": np.zeros(3)})
        a, b = _connect(srv.address[1]), _connect(srv.address[1])
        a.sendall(line)
        for _ in range(10):
            srv.turn(0.05)
        b.sendall(line)  # b's frame first in the next turn, while a's bytes are still queued in the kernel
        a.sendall(line * 3 + b'{"v": 1, "type": "frame", "pad": "' + b"x" * (2 * READ_PER_TURN))
        a.close()
        time.sleep(0.1)
        batch = srv.turn(0.5)
        assert srv.counts["errors"] == 0, srv.errors
        assert (2, "frame") in [(m.session, m.message["type"]) for m in batch]
        assert [m.message["type"] for m in batch if m.session == 1][-1] == "end"
        b.close()
    finally:
        srv.close()
