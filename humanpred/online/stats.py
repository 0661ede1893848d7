"""Bounded latency records: the newest samples of each stage in a ring buffer, and the count of all."""

from __future__ import annotations

from collections import deque

import numpy as np

#: Samples kept per stage: percentiles are over the newest this many (a minute at 120 Hz).
STAGE_SAMPLES = 8192


class StageTimes:
    """Stage -> milliseconds, the newest ``size`` samples each (memory bounded for a session of any length).

    ``times[stage]`` is the ring buffer (a deque, oldest first); ``counts[stage]`` every sample recorded.
    """

    def __init__(self, size: int = STAGE_SAMPLES) -> None:
        self.size = int(size)
        self.times: dict[str, deque[float]] = {}
        self.counts: dict[str, int] = {}

    def record(self, stage: str, ms: float) -> None:
        self.times.setdefault(stage, deque(maxlen=self.size)).append(float(ms))
        self.counts[stage] = self.counts.get(stage, 0) + 1

    def get(self, stage: str, default: list[float] | None = None) -> list[float]:
        """The kept samples of ``stage`` (oldest first), or ``default``."""
        return list(self.times[stage]) if stage in self.times else ([] if default is None else default)

    def items(self):
        return ((k, list(v)) for k, v in self.times.items())

    def summary(self) -> dict[str, dict[str, float]]:
        """Stage -> {"p50", "p99" (ms, over the kept samples), "n" (all recorded)}."""
        return {k: {"p50": float(np.percentile(v, 50)), "p99": float(np.percentile(v, 99)), "n": self.counts[k]}
                for k, v in self.times.items() if v}
