"""Positions and Jacobians of named frames (joint centres) for decision states: by forward kinematics for
joint angles, read from the state for the ``wrist`` and ``arm`` representations."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from humanpred.errors import InputError, UnknownNameError
from humanpred.representation import check_representation

if TYPE_CHECKING:
    from humanpred.kinematics.model import HumanModel

__all__ = ["FramePositions", "frame_coords"]


def frame_coords(representation: str) -> dict[str, slice]:
    """Where the joint-centre positions sit in a state-space representation's state.

    ``wrist``: {"wrist": 0:3}; ``arm``: shoulder 0:3, elbow 3:6, wrist 6:9; ``state`` and ``joint_angles``
    have none (joint angles go through FK: give the model instead).
    """
    check_representation(representation)
    if representation == "wrist":
        return {"wrist": slice(0, 3)}
    if representation == "arm":
        return {"shoulder": slice(0, 3), "elbow": slice(3, 6), "wrist": slice(6, 9)}
    return {}


class FramePositions:
    """Positions (D, nf, 3) and Jacobians (D, nf, 3, d) of named frames for states X (D, d)."""

    def __init__(self, frames: Sequence[str], model: HumanModel | None, coords: Mapping[str, slice] | None):
        self.frames = tuple(frames)
        self.model = model
        self.coords = dict(coords or {})
        if model is not None:
            for f in self.frames:
                model.frame_id(f)  # UnknownNameError lists the frames
        else:
            missing = [f for f in self.frames if f not in self.coords]
            if missing:
                raise UnknownNameError("frame", missing[0], list(self.coords) or ["(none: give a model)"])

    def positions_and_jacobians(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        D, d = X.shape
        nf = len(self.frames)
        if self.model is not None:
            if d != self.model.nq:
                raise InputError(f"states have {d} columns; the human model needs {self.model.nq}")
            P, J = np.empty((D, nf, 3)), np.empty((D, nf, 3, d))
            for k in range(D):  # one kinematics pass per state (Pinocchio, ~10 us)
                P[k], J[k] = self.model.positions_and_jacobians(self.frames, X[k])
            return P, J
        P = np.stack([X[:, self.coords[f]] for f in self.frames], axis=1)
        J = np.zeros((D, nf, 3, d))
        for i, f in enumerate(self.frames):
            cols = np.arange(d)[self.coords[f]]
            J[:, i, np.arange(3), cols] = 1.0
        return P, J
