"""Which landmark frames of a stream are plausible human poses: the rest are dropouts, counted.

A frame is implausible when one of its landmarks is

- outside the workspace box ``|x|, |y|, |z| <= workspace_m`` (world metres: a lab's capture volume), or
- at an arm segment length (shoulder-elbow, elbow-wrist) outside :data:`SEGMENT_RANGE_M`, or more than
  ``tolerance`` (relative) from the reference lengths, the medians of the first :data:`REFERENCE_FRAMES`
  plausible frames that show the segment (a marker swap or a ghost marker changes a length at once), or
- further than :data:`REACH_RANGE_M` from the pelvis.

Landmarks with NaN are dropouts already (the state's NaN rules them out); the checks apply to finite ones.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from humanpred.errors import InputError

#: Half-width of the default workspace box around the world origin (m).
WORKSPACE_M = 10.0
#: Lengths a human upper arm or forearm can have (m): the range of adult anthropometry with wide margins.
SEGMENT_RANGE_M = (0.1, 0.6)
#: Farthest a shoulder, elbow or wrist can be from the pelvis (m): a 2.1 m adult's reach above the hip.
REACH_RANGE_M = 1.5
#: Frames whose median segment lengths become the reference.
REFERENCE_FRAMES = 12
#: Largest relative difference from the reference segment lengths.
LENGTH_TOLERANCE = 0.3
_SEGMENTS = (("shoulder", "elbow"), ("elbow", "wrist"))
_LIMBS = ("shoulder", "elbow", "wrist")


class Plausibility:
    """The plausibility test of one stream's frames (see the module docstring).

    Args:
        workspace_m: half-width of the workspace box (m).
        tolerance: relative difference from the reference segment lengths still accepted.
    """

    def __init__(self, workspace_m: float = WORKSPACE_M, tolerance: float = LENGTH_TOLERANCE) -> None:
        if not (np.isfinite(workspace_m) and workspace_m > 0):
            raise InputError(f"workspace_m must be a positive number of metres, got {workspace_m!r}")
        if not (np.isfinite(tolerance) and tolerance > 0):
            raise InputError(f"tolerance must be a positive fraction, got {tolerance!r}")
        self.workspace_m, self.tolerance = float(workspace_m), float(tolerance)
        self.reset()

    def reset(self) -> None:
        """Forget the reference segment lengths (a new person, a new session)."""
        self._seen: dict[tuple[str, str], list[float]] = {s: [] for s in _SEGMENTS}
        self.reference: dict[tuple[str, str], float] = {}

    def why_not(self, frame: Mapping[str, np.ndarray]) -> str:
        """"" when ``frame`` ({landmark: (3,) world metres}) is plausible, else the reason (for the counts)."""
        finite = {k: v for k, v in frame.items() if np.all(np.isfinite(v))}
        if any(np.any(np.abs(v) > self.workspace_m) for v in finite.values()):
            return f"a landmark outside the {self.workspace_m:g} m workspace"
        if "pelvis" in finite:
            far = [k for k in _LIMBS if k in finite and np.linalg.norm(finite[k] - finite["pelvis"]) > REACH_RANGE_M]
            if far:
                return f"{far[0]} more than {REACH_RANGE_M:g} m from the pelvis"
        lengths = {s: float(np.linalg.norm(finite[s[1]] - finite[s[0]])) for s in _SEGMENTS
                   if s[0] in finite and s[1] in finite}
        for s, length in lengths.items():
            lo, hi = SEGMENT_RANGE_M
            ref = self.reference.get(s)
            if not lo <= length <= hi or (ref is not None and abs(length - ref) > self.tolerance * ref):
                return f"{s[0]}-{s[1]} length {length:.2f} m implausible"
        for s, length in lengths.items():
            if s not in self.reference:
                self._seen[s].append(length)
                if len(self._seen[s]) >= REFERENCE_FRAMES:
                    self.reference[s] = float(np.median(self._seen[s]))
        return ""
