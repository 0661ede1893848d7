"""Spherical obstacles that frames (wrist, elbow) must stay out of: an inequality constraint per state."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from humanpred._validation import check_finite_vector
from humanpred.errors import InputError
from humanpred.trajopt.terms.base import InequalityConstraint
from humanpred.trajopt.terms.frames import FramePositions

if TYPE_CHECKING:
    from humanpred.kinematics.model import HumanModel

__all__ = ["SphereObstacles"]


class SphereObstacles(InequalityConstraint):
    """Spheres that frames must stay out of: ||p_f(s_k) - c_o||^2 - r_o^2 >= 0 for all k, f, o.

    Args:
        centers: (n, 3) sphere centres, metres (reach frame for joint angles; state coordinates otherwise).
        radii: (n,) radii, metres.
        frames: the frames kept out (default wrist and elbow).
        model: HumanModel for joint-angle states (positions by FK); None for wrist/arm states.
        coords: {frame: slice} for state-space states (:func:`frame_coords`); ignored with a model.
    """

    def __init__(
        self,
        centers: Any,
        radii: Any,
        frames: Sequence[str] = ("wrist", "elbow"),
        model: HumanModel | None = None,
        coords: Mapping[str, slice] | None = None,
    ):
        c = np.asarray(centers, dtype=np.float64)
        c = c.reshape(1, 3) if c.shape == (3,) else c
        r = check_finite_vector("radii", radii)
        if c.ndim != 2 or c.shape[1] != 3 or len(c) != r.size or not np.all(np.isfinite(c)):
            raise InputError(f"centers must be finite (n, 3) with n = len(radii) = {r.size}, got {c.shape}")
        if np.any(r <= 0):
            raise InputError(f"radii must be positive, got {r}")
        self.centers, self.radii = c, r
        self.model = model
        self._frames = FramePositions(frames, model, coords)
        self.frames = self._frames.frames

    def validate(self, d: int) -> None:
        if self.model is not None and d != self.model.nq:
            raise InputError(f"obstacles with a model need joint-angle states ({self.model.nq}), got {d}")

    def residual(self, X: np.ndarray) -> np.ndarray:
        """(D * nf * n,) values, >= 0 outside."""
        P, _ = self._frames.positions_and_jacobians(X)
        diff = P[:, :, None, :] - self.centers  # (D, nf, n, 3)
        return (np.sum(diff * diff, axis=-1) - self.radii**2).reshape(-1)

    def jacobian(self, X: np.ndarray) -> np.ndarray:
        """(D * nf * n, D, d)."""
        P, J = self._frames.positions_and_jacobians(X)
        D, d = X.shape
        diff = P[:, :, None, :] - self.centers  # (D, nf, n, 3)
        rows = 2.0 * np.einsum("kfoc,kfcj->kfoj", diff, J)  # (D, nf, n, d)
        out = np.zeros(rows.shape[:3] + (D, d))
        k = np.arange(D)
        out[k, :, :, k, :] = rows
        return out.reshape(-1, D, d)

    def distances(self, X: np.ndarray) -> np.ndarray:
        """(D, nf, n) distance from each frame to each sphere surface (negative inside), metres."""
        P, _ = self._frames.positions_and_jacobians(X)
        return np.linalg.norm(P[:, :, None, :] - self.centers, axis=-1) - self.radii
