"""End-to-end lag of the command users run: ``humanpred stream --listen --publish`` (benchmarks/stream_harness.py),
one frame client, one publish client, on the same host.

The model users deploy: ``humanpred fit --data synthetic-reaches --representation joint_angles --max-windows
N`` (``--max-windows``, default 300; or ``--model PATH``), and 5 goals (a reach's end and 4 distractors
0.2-0.4 m away). The client sends the synthetic reaches' landmark frames (the
joint centres by FK, so that the stream IK runs) at 120 Hz for ``--seconds``, then 10x faster than real time;
the lag of each prediction is the time from the client's send of its frame to the publish client's receipt
(both ``time.perf_counter``, one monotonic clock on Linux). Reported per rate: lag p50 / p99, the fraction of
predictions ``ok``, frames skipped by the server to stay current, and the server's stage latencies (its
``--json`` summary). ``--soak-frames N`` then sends N frames as fast as the server accepts them and reports
the server's RSS growth.

    python benchmarks/stream_latency.py [--seconds 60] [--soak-frames 432000]
                                        [--out benchmarks/results/stream_latency.json]

Targets: at 120 Hz lag p99 <= 50 ms with >= 95 % ok; at 10x lag p99 <= 100 ms with >= 80 % ok; a soak of 432,000
frames grows RSS by <= 10 MB; the server's rollout p99 <= 8 ms and posterior p50 <= 100 ms.
"""

from __future__ import annotations

import argparse
import json
import socket
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # stream_harness.py
from stream_harness import HOST, RunningServer, fitted_model, write_result  # noqa: E402

from humanpred.online.goals import distractor_goals  # noqa: E402
from humanpred.online.protocol import encode, frame_message  # noqa: E402
from humanpred.online.replay import state_frames  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"


def _stream(server: RunningServer, frames: list, rate_hz: float, seconds: float) -> dict:
    """Send ``frames`` (looped, t continuing) at ``rate_hz`` for ``seconds``; the lag of each prediction."""
    sent: dict[float, float] = {}
    n0 = len(server.predictions())
    period, t_stream = 1.0 / rate_hz, 0.0
    with socket.create_connection((HOST, server.listen), timeout=10) as s:
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # a real-time client sends each frame at once
        t_start = time.perf_counter()
        k = 0
        while time.perf_counter() - t_start < seconds:
            f, _ = frames[k % len(frames)]
            t_stream = round(k / 120.0, 9)  # the stream's own 120 Hz clock, whatever the send rate
            delay = t_start + k * period - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            sent[t_stream] = time.perf_counter()
            s.sendall(frame_message(t_stream, landmarks=f))
            k += 1
        s.sendall(encode({"type": "end"}))
    time.sleep(1.0)
    preds = server.predictions()[n0:]
    lags = [1e3 * (t_rx - sent[m["t"]]) for t_rx, m in preds if m["t"] in sent]
    return {"rate_hz": rate_hz, "frames": k, "predictions": len(preds),
            "ok_fraction": float(np.mean([m["ok"] for _, m in preds])) if preds else 0.0,
            "skipped": int(sum(b - a + 1 for _, m in preds for a, b in m["skipped"])),
            "lag_ms": {"p50": float(np.percentile(lags, 50)), "p99": float(np.percentile(lags, 99))} if lags else None}


def _soak(server: RunningServer, frames: list, n: int) -> dict:
    rss0 = server.rss_mb()
    t0 = time.perf_counter()
    with socket.create_connection((HOST, server.listen), timeout=30) as s:
        for k in range(n):
            s.sendall(frame_message(k / 120.0, landmarks=frames[k % len(frames)][0]))
        s.sendall(encode({"type": "end"}))
    time.sleep(2.0)
    return {"frames": n, "seconds": time.perf_counter() - t0, "rss_mb_before": rss0, "rss_mb_after": server.rss_mb(),
            "rss_growth_mb": server.rss_mb() - rss0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--max-windows", type=int, default=300, help="GP training windows N")
    ap.add_argument("--soak-frames", type=int, default=0)
    ap.add_argument("--model", default=None, help="a joint-angle model file (default: fit one)")
    ap.add_argument("--out", default=str(RESULTS / "stream_latency.json"))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        from humanpred.data.sources import open_dataset

        data = open_dataset("synthetic-reaches", "joint_angles")
        model = Path(args.model) if args.model else fitted_model(Path(tmp), "joint_angles", args.max_windows)
        k = len(data.trajectories) - 1
        goals = distractor_goals(np.asarray(data.goals[k]), 4, np.random.default_rng(0))
        np.savetxt(Path(tmp) / "goals.csv", goals, delimiter=",")
        summary = Path(tmp) / "summary.json"
        frames = [fr for j in range(k - 5, k + 1)
                  for fr in state_frames("joint_angles", data.trajectories[j], data.fps)]
        server = RunningServer(["--model", str(model), "--goals", str(Path(tmp) / "goals.csv"), "--frame", "identity",
                                "--quiet", "--json", str(summary)], Path(tmp))
        out = {"realtime": _stream(server, frames, 120.0, args.seconds),
               "ten_times": _stream(server, frames, 1200.0, args.seconds)}
        if args.soak_frames:
            out["soak"] = _soak(server, frames, args.soak_frames)
        out["exit_code"] = server.stop()
        out["server_summary"] = json.loads(summary.read_text())
    print(json.dumps({k: v for k, v in out.items() if k != "server_summary"}, indent=1))
    print(json.dumps({k: out["server_summary"][k] for k in ("latency_ms", "lag_ms", "counts")}, indent=1))
    write_result(out, args.out)


if __name__ == "__main__":
    main()
