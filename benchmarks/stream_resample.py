"""The stream's resampling against the offline resampler: the lag it adds against the difference it leaves.

Each HDM05 reach (the wrist in the reach frame, 120 Hz) is resampled offline to the model's rate
(:func:`humanpred.data.resample.resample`, zero-phase low-pass + cubic spline over the whole clip) and pushed
sample by sample through :class:`humanpred.online.buffer.ResampledBuffer` at that rate, for several lags (model
frames of samples after a grid point before it is filled) and contexts (model frames before it). Recorded:
the RMS and largest difference between the two (mm) on the grid points away from the clip's ends (0.25 s),
and the buffer's CPU time per pushed sample. The cases: 120 Hz into 30 Hz and 60 Hz models (low-pass, lag), and
the 120 Hz clip decimated to 100 Hz (and to 30 Hz) into a 120 Hz model (spline, no lag).

    python benchmarks/stream_resample.py [--data $HUMANPRED_DATA/hdm05_reach] [--clips 20]
        [--out benchmarks/results/stream_resample.json]

The buffer's defaults (DEFAULT_LAG_PERIODS, CONTEXT_PERIODS in humanpred/online/buffer.py) are chosen from
this table: the smallest lag whose difference is well below the motion's noise (~1 mm).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from pathlib import Path
from unittest import mock

import numpy as np

from humanpred.data.resample import resample
from humanpred.online import buffer as buffer_module
from humanpred.online.buffer import ResampledBuffer

RESULTS = Path(__file__).resolve().parent / "results"
EDGE_S = 0.25


def _stream(x: np.ndarray, fps_in: float, fps_out: float, lag: float, context: int) -> tuple[np.ndarray, float]:
    """x (n, 3) at fps_in through the buffer at fps_out: its grid states (m, 3) and seconds per push."""
    with mock.patch.object(buffer_module, "CONTEXT_PERIODS", context):
        buf = ResampledBuffer(fps_out, x.shape[1], capacity=100_000, lag_s=lag / fps_out)
    buf.push(0.0, x[0])  # the first sample (and scipy's import) apart
    t0 = time.process_time()  # CPU time: what the push costs, not what other processes take
    for i in range(1, len(x)):
        buf.push(i / fps_in, x[i])
    per_push = (time.process_time() - t0) / max(len(x) - 1, 1)
    return np.stack([s for s in buf.states if s is not None]), per_push


def _compare(clips: list[np.ndarray], fps_in: float, fps_out: float, lag: float, context: int) -> dict:
    diffs, pushes = [], []
    for x in clips:
        offline = resample(x, fps_in, fps_out)
        online, per_push = _stream(x, fps_in, fps_out, lag, context)
        m = min(len(online), len(offline))
        edge = int(EDGE_S * fps_out)
        if m <= 2 * edge:
            continue
        diffs.append(np.linalg.norm(online[edge:m - edge] - offline[edge:m - edge], axis=1))
        pushes.append(per_push)
    d = np.concatenate(diffs) * 1e3
    return {"fps_in": fps_in, "fps_model": fps_out, "lag_frames": lag, "lag_ms": 1e3 * lag / fps_out,
            "context_frames": context, "rms_mm": float(np.sqrt(np.mean(d**2))), "max_mm": float(d.max()),
            "us_per_push": 1e6 * float(np.mean(pushes)), "n_points": int(d.size)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=os.path.join(os.environ.get("HUMANPRED_DATA", "/work/shared/data"),
                                                   "hdm05_reach"))
    ap.add_argument("--clips", type=int, default=20)
    ap.add_argument("--out", default=str(RESULTS / "stream_resample.json"))
    args = ap.parse_args()
    from humanpred.data.sources import open_dataset

    data = open_dataset(args.data, "wrist")
    clips = [np.asarray(x) for x in data.trajectories[: args.clips]]
    rows = []
    for fps_out in (30.0, 60.0):
        for lag in (0, 1, 2, 3, 4):
            rows.append(_compare(clips, data.fps, fps_out, lag, 8))
    for context in (4, 16):
        rows.append(_compare(clips, data.fps, 30.0, 2, context))
    for fps_in in (100.0, 30.0):  # slower inputs into a 120 Hz model: the spline, no lag
        slow = [resample(x, data.fps, fps_in) for x in clips]
        rows.append(_compare(slow, fps_in, data.fps, 0, 8))
    print(f"{'in Hz':>6} {'model Hz':>8} {'lag fr':>6} {'lag ms':>6} {'ctx fr':>6} {'rms mm':>7} {'max mm':>7} "
          f"{'cpu us/push':>11}")
    for r in rows:
        print(f"{r['fps_in']:6.0f} {r['fps_model']:8.0f} {r['lag_frames']:6g} {r['lag_ms']:6.1f} "
              f"{r['context_frames']:6d} {r['rms_mm']:7.3f} {r['max_mm']:7.3f} {r['us_per_push']:11.1f}")
    out = {"command": " ".join(["python", *map(shlex.quote, sys.argv)]), "data": str(args.data),
           "clips": len(clips), "edge_s": EDGE_S, "rows": rows,
           "defaults": {"lag_frames": buffer_module.DEFAULT_LAG_PERIODS,
                        "context_frames": buffer_module.CONTEXT_PERIODS}}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")

if __name__ == "__main__":
    main()
