"""Socket-level fuzzing of ``humanpred stream --listen``: mutated and generated message sequences against one
running server (benchmarks/stream_harness.py), each on its own loopback connection.

A sequence is 1-6 lines, each a valid frame, reset or end message, or one of them mutated: truncated, a byte
flipped, random bytes, a field dropped or given another JSON type, a huge integer, deep nesting, a NaN literal,
1e6 m coordinates, a jump in time, a long line; a sequence may stop mid-line, never send, or close without
reading. Every ``--probe-every`` sequences a good client streams a synthetic reach and must see a new ``ok``
prediction within ``--hang-s`` (else a hang is recorded). Recorded: the server's exit, any traceback on its
stderr, hangs, its RSS after the first 100 sequences and at the end. Bounded by ``--sequences`` and
``--max-seconds``; only 127.0.0.1 is contacted.

    python benchmarks/stream_fuzz.py [--sequences 10000] [--max-seconds 900] [--out benchmarks/results/stream_fuzz.json]

Target: >= 10,000 sequences, 0 exits, 0 tracebacks, 0 hangs, RSS at the end within 20 MB of RSS after 100.
"""

from __future__ import annotations

import argparse
import json
import random
import socket
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # stream_harness.py
from stream_harness import HOST, RunningServer, quick_model, write_result  # noqa: E402

from humanpred.online.protocol import encode, frame_message  # noqa: E402
from humanpred.online.replay import state_frames  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
_TYPES = [None, True, 1.0, "1", [], {}, 10**30, -1]


def _valid(rng: random.Random, t: float) -> dict:
    kind = rng.random()
    if kind < 0.7:
        return {"v": 1, "type": "frame", "t": t, "landmarks": {"wrist": [rng.uniform(-1, 1) for _ in range(3)]}}
    if kind < 0.8:
        return {"v": 1, "type": "frame", "t": t, "q": [rng.uniform(-1, 1) for _ in range(rng.choice([3, 17]))]}
    return {"v": 1, "type": "reset" if kind < 0.9 else "end"}


def _mutate(rng: random.Random, msg: dict) -> bytes:
    """One mutated line (bytes, usually newline-terminated)."""
    line = json.dumps(msg).encode() + b"\n"
    op = rng.randrange(14)
    if op == 0:
        return line[: rng.randrange(len(line))]
    if op == 1:
        b = bytearray(line)
        b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        return bytes(b)
    if op == 2:
        return bytes(rng.randrange(256) for _ in range(rng.randrange(1, 200))) + b"\n"
    if op == 3 and msg:
        msg = dict(msg)
        msg.pop(rng.choice(list(msg)))
    elif op == 4 and msg:
        msg = {**msg, rng.choice(list(msg)): rng.choice(_TYPES)}
    elif op == 5:
        return line.replace(b'"t": ', b'"t": ' + b"9" * rng.choice([20, 400, 5000]), 1)
    elif op == 6:
        return b"[" * rng.choice([10, 1000, 100_000]) + b"\n"
    elif op == 7:
        return line.replace(b"0.", b"NaN, 0.", 1)
    elif op == 8 and "landmarks" in msg:
        msg = {**msg, "landmarks": {"wrist": [1e6, 0.0, 0.0], "nose": [0, 0, 0]}}
    elif op == 9 and "t" in msg:
        msg = {**msg, "t": rng.choice([1e9, -1e9, 1e300, msg["t"] - 1.0])}
    elif op == 10:
        return b'{"v": 1, "type": "frame", "pad": "' + b"x" * rng.choice([1000, 1 << 20, 3 << 20]) + b'"}\n'
    elif op == 11:
        msg = {**msg, "type": rng.choice(["prediction", "heartbeat", "error", "", 5])}
    return json.dumps(msg).encode() + b"\n"


def _sequence(rng: random.Random, port: int, t0: float) -> None:
    """One fuzzed connection."""
    with socket.create_connection((HOST, port), timeout=5) as s:
        shape = rng.random()
        if shape < 0.05:
            return  # connect and close
        lines = []
        for k in range(rng.randrange(1, 7)):
            msg = _valid(rng, t0 + k / 120)
            lines.append(_mutate(rng, msg) if rng.random() < 0.6 else json.dumps(msg).encode() + b"\n")
        try:
            for line in lines:
                s.sendall(line)
            if shape < 0.5:
                s.settimeout(0.2)
                s.recv(1 << 16)  # the error line, if any
        except OSError:
            pass


def _probe(server: RunningServer, frames: list, hang_s: float) -> bool:
    """A good client streams a reach; True when a new ok prediction arrived within ``hang_s``."""
    before = sum(m["ok"] for _, m in server.predictions())
    try:
        with socket.create_connection((HOST, server.listen), timeout=5) as s:
            for f, t in frames:
                s.sendall(frame_message(t, landmarks=f))
                time.sleep(0.001)
            s.sendall(encode({"type": "end"}))
    except OSError as exc:  # the server closed the good client's connection: a failure of the server
        print(f"the good client was disconnected: {exc}", flush=True)
        return False
    deadline = time.monotonic() + hang_s
    while time.monotonic() < deadline:
        if sum(m["ok"] for _, m in server.predictions()) > before:
            return True
        time.sleep(0.02)
    return False


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sequences", type=int, default=10_000)
    ap.add_argument("--max-seconds", type=float, default=900.0)
    ap.add_argument("--probe-every", type=int, default=250)
    ap.add_argument("--hang-s", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(RESULTS / "stream_fuzz.json"))
    args = ap.parse_args()
    rng = random.Random(args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        model, data = quick_model(Path(tmp))
        frames = list(state_frames("wrist", data.trajectories[-1], data.fps))[:60]
        server = RunningServer(["--model", str(model), "--frame", "identity", "--quiet", "--idle-timeout", "2"],
                               Path(tmp))
        t_start = time.monotonic()
        n, hangs, probes, rss_100, hang_at = 0, 0, 0, None, []
        while n < args.sequences and time.monotonic() - t_start < args.max_seconds and server.alive():
            _sequence(rng, server.listen, rng.choice([0.0, 1e3, 1e9]))
            n += 1
            if n == 100:
                rss_100 = server.rss_mb()
            if n % args.probe_every == 0:
                probes += 1
                if not _probe(server, frames, args.hang_s):
                    hangs += 1
                    hang_at.append(n)
                print(f"{n} sequences, {hangs} hangs, RSS {server.rss_mb():.1f} MB", flush=True)
        probes += 1
        hangs += not _probe(server, frames, args.hang_s)
        alive, rss_end = server.alive(), server.rss_mb()
        rc = server.stop()
    stderr = "".join(server.stderr)
    out = {"sequences": n, "seconds": time.monotonic() - t_start, "server_exited_early": not alive,
           "exit_code_after_sigterm": rc, "tracebacks": stderr.count("Traceback"), "hangs": hangs, "probes": probes,
           "hangs_after_sequences": hang_at, "rss_mb_after_100": rss_100, "rss_mb_end": rss_end, "seed": args.seed,
           "warning_lines": stderr.count("warning:")}
    out["rss_growth_mb"] = None if rss_100 is None else rss_end - rss_100
    ok = (n >= 10_000 and alive and out["tracebacks"] == 0 and hangs == 0 and rc == 0
          and out["rss_growth_mb"] is not None and out["rss_growth_mb"] <= 20)
    out["target_met"] = ok
    print(json.dumps(out, indent=1))
    if out["tracebacks"]:
        print(stderr[stderr.index("Traceback"):][:4000], file=sys.stderr)
    write_result(out, args.out)


if __name__ == "__main__":
    main()
