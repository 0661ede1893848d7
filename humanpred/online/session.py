"""Sessions of a stream: frames through an OnlinePredictor, each prediction out to its sinks as it is made.

:class:`StreamSessions` is what ``humanpred stream`` runs for a replay and for ``--listen``: each session
(one source, from its first frame to its end) starts the predictor over (reach frame, goals, IK, buffer);
frames dropped to stay current are counted and reported with the next prediction (``skipped``: ranges of
the session's received-frame numbers, the numbering of ``received``: a client's own send order); each
prediction's line (:func:`~humanpred.online.protocol.prediction_message`, with ``lag_s`` from the frame's
arrival) goes to every sink at once (a publish server, an output file, a viewer). Everything it keeps is a
count or a bounded record, so memory does not grow with the session's length. A jump in time and landmark
names outside the canonical ones are warned about once each per session.
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

from humanpred.data.clip import CANONICAL_LANDMARKS
from humanpred.errors import HumanPredError
from humanpred.online.names import StreamNames
from humanpred.online.prediction import Prediction
from humanpred.online.predictor import OnlinePredictor
from humanpred.online.protocol import prediction_message
from humanpred.online.server import Batch, newest_frames
from humanpred.online.stats import StageTimes

#: Most [first, last] ranges of skipped frames one prediction reports (older ones merge).
MAX_SKIPPED_RANGES = 32
#: A sink gets each prediction and its protocol line.
Sink = Callable[[Prediction, bytes], None]


def _stderr(text: str) -> None:
    print(f"warning: {text}", file=sys.stderr, flush=True)


class StreamSessions:
    """Frames in, predictions out to ``sinks`` (see the module docstring).

    Args:
        online: the predictor (reset at each new session).
        sinks: callables ``sink(prediction, line)`` (the list is shared, not copied).
        warn: where warnings go (default: stderr).
        keep_backlog: push every frame in order (deterministic; predictions fall behind when frames come faster
            than they are processed). By default a turn's frames older than the model's window of history
            before its newest frame are dropped and counted.
        names: the landmark names of the frames (:class:`~humanpred.online.names.StreamNames`, ``--landmarks``);
            None: the canonical names.

    Attributes:
        counts: "frames", "skipped", "predictions", "ok", "sessions", "segments", "resets", "refused" (frames
            the predictor could not use, e.g. joint angles for a wrist model).
        lag: the lag records (s -> ms, bounded): arrival of the frame to the prediction's line.
    """

    def __init__(self, online: OnlinePredictor, sinks: list[Sink], warn: Callable[[str], None] = _stderr,
                 keep_backlog: bool = False, names: StreamNames | None = None) -> None:
        self.online, self.sinks, self.warn = online, sinks, warn  # the caller's list: sinks added later count
        self.names = names or StreamNames()
        self.keep_s = None if keep_backlog else (online.T + 0.5) / online.fps
        self.counts: Counter[str] = Counter()
        self.dropouts: Counter[str] = Counter()  # implausible frames, over all sessions
        self.rejected: Counter[str] = Counter()  # samples the buffer did not use, over all sessions
        self.lag = StageTimes()
        self.session: int | None = None
        self.last: Prediction | None = None
        self._skipped: list[list[int]] = []  # [first, last] received-frame numbers dropped since the last prediction
        self._received = 0  # frames of this session received so far, pushed or dropped
        self._warned: set[str] = set()

    def begin(self, session: int) -> None:
        """Start session ``session``: the predictor starts over."""
        self.end()
        self.online.reset()
        self.session = session
        self.counts["sessions"] += 1
        self._skipped, self._received = [], 0
        self._warned = set()

    def end(self) -> None:
        """Close the current session: its counts join the totals."""
        if self.session is not None:
            self._fold()
            self.session = None

    def _fold(self) -> None:
        """Add the predictor's counts to the totals (before a reset clears them)."""
        self.dropouts.update(self.online.frames.dropouts)
        self.rejected.update(self.online.buffer.rejected)
        self.counts["segments"] += self.online.segments

    def act(self, batch: Batch) -> None:
        """Act on one turn's messages of a :class:`~humanpred.online.server.StreamServer` (or LSL input):
        unless ``keep_backlog``, of each run of frames only the newest window is pushed (the rest counted as
        skipped), and when more than one frame came, one prediction is made, at the newest (a standing queue
        would otherwise make every prediction late)."""
        todo = newest_frames(batch, self.keep_s)
        queued = self.keep_s is not None and sum(m.message["type"] == "frame" for m, _ in todo) > 1
        for n, (inbound, skipped) in enumerate(todo):
            msg = inbound.message
            if inbound.session != self.session and msg["type"] != "end":
                self.begin(inbound.session)
            if msg["type"] == "end":
                self.end()
            elif msg["type"] == "reset":
                self.counts["resets"] += 1
                self._fold()
                self.online.reset()
            else:  # frames queued up: one prediction, at the newest
                frame = msg["landmarks"] if "landmarks" in msg else msg.get("q")
                if self.names and isinstance(frame, dict):
                    frame = self.names.rename(frame)
                self.frame(frame, msg["t"], inbound.arrival, skipped, n == len(todo) - 1 if queued else None)

    def frame(self, frame: Any, t: float, arrival: float | None = None, skipped: int = 0,
              predict: bool | None = None) -> Prediction | None:
        """Push one frame (arrived at ``arrival``, ``time.perf_counter``, default now) after ``skipped``
        dropped ones (``predict`` as :meth:`OnlinePredictor.push`); a prediction goes to the sinks and is
        returned."""
        arrival = time.perf_counter() if arrival is None else arrival
        if self.session is None:
            self.begin(1 + self.counts["sessions"])
        if len(self._skipped) >= MAX_SKIPPED_RANGES:  # bounded: the oldest ranges merge
            self._skipped[-2:] = [[self._skipped[-2][0], self._skipped[-1][1]]]
        self.counts["frames"] += 1
        self.counts["skipped"] += skipped
        if skipped and self._skipped and self._skipped[-1][1] == self._received - 1:
            self._skipped[-1][1] += skipped
        elif skipped:
            self._skipped.append([self._received, self._received + skipped - 1])
        self._received += skipped + 1
        received = self._received - 1
        segments = self.online.segments
        try:
            pred = self.online.push(frame, t, predict)
        except HumanPredError as exc:  # a frame this model cannot use (a q of a wrist model): counted, warned once
            self.counts["refused"] += 1
            self._warn_once(f"frame refused: {str(exc)[:200]}")
            return None
        self._warnings(t, segments)
        if pred is None:
            return None
        lag_s = time.perf_counter() - arrival
        line = prediction_message(pred, self.online.fps, lag_s=lag_s, skipped=self._skipped, session=self.session,
                                  received=received)
        self._skipped = []
        self.lag.record("lag", 1e3 * lag_s)
        self.counts["predictions"] += 1
        self.counts["ok"] += pred.ok
        self.last = pred
        for sink in self.sinks:
            sink(pred, line)
        return pred

    def _warnings(self, t: float, segments: int) -> None:
        if self.online.segments != segments:
            self.warn(f"session {self.session}: the time jumped to t = {t:.6g} s; a new segment starts there "
                      "(buffer and IK warm start reset)")
        unknown = self.online.frames.unknown - self._warned
        if unknown:
            self._warned |= unknown
            self.warn(f"session {self.session}: landmark(s) {', '.join(sorted(unknown))[:200]} are not canonical "
                      "names (" + ", ".join(CANONICAL_LANDMARKS) + ") and are ignored; name them with --landmarks "
                      "landmark=NAME,...")

    def _warn_once(self, text: str) -> None:
        if text not in self._warned:
            self._warned.add(text)
            self.warn(f"session {self.session}: {text}")

    def summary(self) -> dict[str, Any]:
        """Counts, dropout reasons, lag and stage latencies (ms) so far, and the last prediction's frame, time
        and goal posterior."""
        self.end()
        lag = self.lag.summary().get("lag")
        p = self.last
        last = None if p is None else {
            "frame": p.frame, "t": p.t, "ok": p.ok, "map_goal": p.map_goal,
            "goal_posterior": None if p.goal_posterior is None else p.goal_posterior.tolist()}
        return {"last_prediction": last, "counts": dict(self.counts), "dropouts": dict(self.dropouts),
                "rejected": dict(self.rejected),
                "lag_ms": None if lag is None else {"p50": lag["p50"], "p99": lag["p99"]},
                "latency_ms": {k: {"p50": v["p50"], "p99": v["p99"]} for k, v in
                               self.online.latency_summary().items()}}


class SessionPool:
    """Several :class:`StreamSessions`, one per source a server takes at once (``--sources N``), each with its own
    OnlinePredictor (reach frame, goals, IK, worker); each session's messages go to the member streaming it, a
    new session to a free member."""

    def __init__(self, members: list[StreamSessions]) -> None:
        if not members:
            raise ValueError("a SessionPool needs at least one StreamSessions")
        self.members = list(members)

    def act(self, batch: Batch) -> None:
        by_session: dict[int, Batch] = {}
        for m in batch:
            by_session.setdefault(m.session, []).append(m)
        for session, items in by_session.items():
            member = next((x for x in self.members if x.session == session), None)
            member = member or next((x for x in self.members if x.session is None), self.members[0])
            member.act(items)

    def summary(self) -> dict[str, Any]:
        """One member's summary as it is; for several, the counts summed, the first member's latencies, and
        every member's summary under ``per_source``."""
        parts = [m.summary() for m in self.members]
        if len(parts) == 1:
            return parts[0]
        total: dict[str, Counter[str]] = {k: Counter() for k in ("counts", "dropouts", "rejected")}
        for p in parts:
            for k, c in total.items():
                c.update(p[k])
        return {**parts[0], **{k: dict(c) for k, c in total.items()}, "per_source": parts}
