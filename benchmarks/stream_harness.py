"""The running ``humanpred stream --listen/--publish`` server that benchmarks/stream_fuzz.py and
benchmarks/stream_latency.py talk to: a subprocess (the command users run), its ports, a publish reader
that timestamps each line on receipt, and the server's resident memory. Loopback only.
"""

from __future__ import annotations

import json
import os
import queue
import shlex
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from humanpred.online.protocol import decode

ROOT = Path(__file__).resolve().parents[1]
HOST = "127.0.0.1"


def quick_model(folder: Path, representation: str = "wrist", max_windows: int = 300) -> tuple[Path, Any]:
    """A GP of ``representation`` fitted on the synthetic reaches (fixed hyperparameters), saved as `humanpred
    fit` does; returns (path, dataset)."""
    from humanpred.data.sources import open_dataset
    from humanpred.dynamics.gp import GPDynamics

    data = open_dataset("synthetic-reaches", representation)
    dyn = GPDynamics(history=10, window_encoding="relative", max_windows=max_windows, optimize=False)
    dyn.fit(data.trajectories[: len(data.trajectories) // 2])
    path = folder / f"{representation}.npz"
    dyn.save(path, extra={"representation": representation, "fps": data.fps, "state_names": data.state_names})
    return path, data


def fitted_model(folder: Path, representation: str = "joint_angles", max_windows: int = 300) -> Path:
    """The model users deploy: ``humanpred fit --data synthetic-reaches --representation R --max-windows N``
    (the library's defaults otherwise), written to ``folder``."""
    path = folder / f"{representation}_fit.npz"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}
    subprocess.run([sys.executable, "-m", "humanpred.cli", "fit", "--data", "synthetic-reaches", "--representation",
                    representation, "--max-windows", str(max_windows), "--out", str(path), "--quiet"], env=env,
                   check=True, cwd=folder)
    return path


def command_line() -> str:
    """The command line that runs this benchmark, as typed (``python benchmarks/x.py --flag value``)."""
    return " ".join(["python", *map(shlex.quote, sys.argv)])


def write_result(out: dict, path: str | Path) -> None:
    """The benchmark's JSON result (its command line first), written atomically."""
    from humanpred._io import atomic_write_text

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(Path(path), json.dumps({"command": command_line(), **out}, indent=1) + "\n")
    print(f"wrote {path}")


def rss_mb(pid: int) -> float:
    """Resident memory of process ``pid`` (MB, from /proc)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


class RunningServer:
    """``humanpred stream`` with ``args`` in a subprocess; ``listen`` / ``publish`` its ports once started."""

    def __init__(self, args: list[str], cwd: Path) -> None:
        env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}
        cmd = [sys.executable, "-m", "humanpred.cli", "stream", "--listen", f"{HOST}:0", "--publish", f"{HOST}:0",
               *args]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                                     cwd=cwd)
        self.stderr: list[str] = []
        out: queue.Queue = queue.Queue()
        threading.Thread(target=lambda: [out.put(x) for x in self.proc.stdout], daemon=True).start()
        threading.Thread(target=lambda: self.stderr.extend(self.proc.stderr), daemon=True).start()
        ports: dict[str, int] = {}
        deadline = time.monotonic() + 180
        while len(ports) < 2:
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the server did not start: {''.join(self.stderr)[-2000:]}")
            try:
                line = out.get(timeout=0.5)
            except queue.Empty:
                continue
            for key, word in (("listen", "listening for frames on "), ("publish", "publishing predictions on ")):
                if line.startswith(word):
                    ports[key] = int(line.strip().rpartition(":")[2])
        self.listen, self.publish = ports["listen"], ports["publish"]
        self.received: list[tuple[float, dict]] = []  # (perf_counter at receipt, message)
        self._sub = socket.create_connection((HOST, self.publish), timeout=30)
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        with self._sub.makefile("rb") as f:
            for line in f:
                self.received.append((time.perf_counter(), decode(line)))

    def predictions(self) -> list[tuple[float, dict]]:
        return [(t, m) for t, m in list(self.received) if m["type"] == "prediction"]

    def alive(self) -> bool:
        return self.proc.poll() is None

    def rss_mb(self) -> float:
        return rss_mb(self.proc.pid)

    def stop(self, timeout_s: float = 60) -> int:
        """SIGTERM, then the exit code (killed after ``timeout_s``)."""
        if self.alive():
            self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait(timeout=10)
        finally:
            self._sub.close()
