"""One stream frame -> the model's state (d,) in the reach frame, with the dropout rules of the stream.

The rules (the same for ``--listen``, LSL and replayed files):

- a landmark name outside :data:`~humanpred.data.clip.CANONICAL_LANDMARKS` is ignored (``unknown`` collects
  the names, so that the caller can warn once per session);
- a landmark the model needs but the frame lacks, or one with NaN, is a dropout: the state is NaN and the
  buffer counts it;
- a frame that is not a plausible pose (:mod:`humanpred.online.plausibility`) is a dropout too, counted in
  ``dropouts`` by reason; the reach frame is fixed from the first plausible frame.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Mapping
from typing import Any

import numpy as np

from humanpred.data.clip import CANONICAL_LANDMARKS
from humanpred.errors import InputError
from humanpred.online.plausibility import Plausibility
from humanpred.online.reach_frame import IK_LANDMARKS, ReachFrame, StreamIK
from humanpred.representation import ARM_JOINTS

#: The landmarks each representation's state is made of.
NEEDED = {"wrist": ("wrist",), "arm": ARM_JOINTS, "joint_angles": IK_LANDMARKS}


class FrameState:
    """Frames -> states for one stream (see the module docstring).

    Args:
        representation: "wrist", "arm" or "joint_angles"; dim: d.
        frame_tf: the reach frame (fixed at the first plausible frame unless given).
        ik: the stream IK (joint_angles only).
        plausibility: the plausibility test.
    """

    def __init__(self, representation: str, dim: int, frame_tf: ReachFrame, ik: StreamIK | None,
                 plausibility: Plausibility) -> None:
        self.representation, self.dim = representation, int(dim)
        self.frame_tf, self.ik, self.plausibility = frame_tf, ik, plausibility
        self.reset()

    def reset(self) -> None:
        """A new session: counts, unknown names and the plausibility reference start over."""
        self.dropouts: Counter[str] = Counter()
        self.unknown: set[str] = set()
        self.plausibility.reset()

    def _vector(self, frame: Any) -> np.ndarray:
        q = np.asarray(frame, dtype=np.float64).reshape(-1)
        if self.representation != "joint_angles" or q.size != self.dim:
            raise InputError(f"a frame is a dict {{landmark: (3,) position}}; a vector of {self.dim} joint "
                             f"angles is accepted by a joint_angles model only (got {q.size} values for a "
                             f"{self.representation} model)")
        return q

    def _points(self, frame: Mapping[str, Any]) -> dict[str, np.ndarray]:
        pts = {}
        for k, v in frame.items():
            if k not in CANONICAL_LANDMARKS:
                self.unknown.add(str(k))
                continue
            a = np.asarray(v, dtype=np.float64).reshape(-1)
            if a.size != 3:
                raise InputError(f"frame landmark {k!r} has {a.size} values; expected x, y, z in metres")
            pts[k] = a
        return pts

    def __call__(self, frame: Any, lat: dict[str, float]) -> np.ndarray:
        """The state (d,) of one frame ({landmark: (3,) world metres}, or a joint-angle vector); NaN where
        the frame cannot give one. ``lat`` receives the IK's milliseconds."""
        if not isinstance(frame, Mapping):
            return self._vector(frame)
        nan = np.full(self.dim, np.nan)
        pts = self._points(frame)
        if any(k not in pts for k in NEEDED[self.representation]):
            self.dropouts["a needed landmark missing"] += 1
            return nan
        why = self.plausibility.why_not(pts)
        if why:
            self.dropouts[why] += 1
            return nan
        if not self.frame_tf.observe(pts):
            return nan
        local = {k: self.frame_tf.apply(v) for k, v in pts.items()}
        if self.representation == "wrist":
            return local["wrist"]
        if self.representation == "arm":
            return np.concatenate([local[j] for j in ARM_JOINTS])
        assert self.ik is not None
        t0 = time.perf_counter()
        q, _ = self.ik.solve(local)
        lat["ik"] = 1e3 * (time.perf_counter() - t0)
        return nan if q is None else q
