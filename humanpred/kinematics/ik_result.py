"""What :func:`humanpred.kinematics.ik.fit_ik` returns: the joint trajectory, per-frame residuals, a summary."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class IKResult:
    """The outcome of :func:`fit_ik`.

    Attributes:
        q: (n, nq) joint trajectory (columns in ``model.joint_names`` order).
        residual_mm: frame name -> (n,) Euclidean fit residual per frame in millimetres (NaN where the
            target was NaN).
        success: True when every frame converged.
        n_failed: frames where the solver did not converge or no target was finite.
        failed_frames: (n_failed,) their indices.
        segment_lengths: {"upper_arm": m, "forearm": m} used for the whole trajectory.
        time_s: wall time of the fit.
        free_joints: names of the joints fitted per frame.
        nfev: total residual evaluations.
        message: notes (e.g. a segment length clipped to its joint limit).
    """

    q: np.ndarray
    residual_mm: dict[str, np.ndarray]
    success: bool
    n_failed: int
    segment_lengths: dict[str, float]
    time_s: float
    failed_frames: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    free_joints: list[str] = field(default_factory=list)
    nfev: int = 0
    message: str = ""

    @property
    def n_frames(self) -> int:
        return int(self.q.shape[0])

    @property
    def ms_per_frame(self) -> float:
        return 1e3 * self.time_s / max(self.n_frames, 1)

    def median_residual_mm(self) -> dict[str, float]:
        """Frame name -> median residual (mm) over the frames with a finite residual."""
        out = {}
        for k, r in self.residual_mm.items():
            r = r[np.isfinite(r)]
            out[k] = float(np.median(r)) if r.size else float("nan")
        return out

    def summary(self) -> str:
        """A few lines for logs: frames, failures, time, lengths, median/95th-percentile residuals."""
        lines = [
            f"IK fit: {self.n_frames} frames, {self.n_failed} failed, {self.time_s:.2f} s "
            f"({self.ms_per_frame:.2f} ms/frame), success={self.success}",
            "segment lengths: " + ", ".join(f"{k} {v:.4f} m" for k, v in self.segment_lengths.items()),
        ]
        for k, r in self.residual_mm.items():
            rf = r[np.isfinite(r)]
            if rf.size:
                lines.append(f"  {k:>10}: median {np.median(rf):7.3f} mm, "
                             f"p95 {np.percentile(rf, 95):7.3f} mm, max {rf.max():7.3f} mm")
            else:
                lines.append(f"  {k:>10}: no finite residual")
        if self.message:
            lines.append(self.message)
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        """JSON-serialisable digest (no per-frame arrays)."""
        return {
            "n_frames": self.n_frames, "n_failed": self.n_failed, "success": self.success,
            "time_s": self.time_s, "ms_per_frame": self.ms_per_frame,
            "segment_lengths": dict(self.segment_lengths),
            "median_residual_mm": self.median_residual_mm(), "free_joints": list(self.free_joints),
            "message": self.message,
        }
