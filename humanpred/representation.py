"""What the state of each data representation means: its goal coordinates and its joint positions.

- ``"state"``: the paper's 1-D synthetic data; the goal is the whole state; one "joint" named ``state``.
- ``"wrist"`` (3): wrist xyz; the goal is the wrist.
- ``"arm"`` (9): shoulder, elbow, wrist xyz; the goal constrains only the wrist (as in the paper).
- ``"joint_angles"`` (17): generalised coordinates of the human model; the goal is on the wrist
  position through forward kinematics (task space).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from humanpred.errors import InputError, UnknownNameError

if TYPE_CHECKING:
    from humanpred.kinematics.model import HumanModel

REPRESENTATION_DIMS = {"state": None, "wrist": 3, "arm": 9, "joint_angles": 17}
ARM_JOINTS = ("shoulder", "elbow", "wrist")


def check_representation(representation: str) -> str:
    if representation not in REPRESENTATION_DIMS:
        raise UnknownNameError("representation", representation, tuple(REPRESENTATION_DIMS))
    return representation


def goal_slice(representation: str, dim: int) -> slice | None:
    """The state coordinates a goal constrains, or None when the goal is in task space (joint angles)."""
    check_representation(representation)
    if representation == "state":
        return slice(0, dim)
    if representation == "wrist":
        return slice(0, 3)
    if representation == "arm":
        return slice(6, 9)
    return None


def joint_names(representation: str) -> tuple[str, ...]:
    """The joints whose positions an evaluation reports for this representation."""
    check_representation(representation)
    if representation == "state":
        return ("state",)
    if representation == "wrist":
        return ("wrist",)
    return ARM_JOINTS


_MODEL_CACHE: dict[str, HumanModel] = {}


def default_model() -> HumanModel:
    """The bundled human model, loaded once per process."""
    if "default" not in _MODEL_CACHE:
        from humanpred.kinematics.model import HumanModel

        _MODEL_CACHE["default"] = HumanModel.load()
    return _MODEL_CACHE["default"]


def joint_positions(
    representation: str, states: np.ndarray, model: HumanModel | None = None
) -> dict[str, np.ndarray]:
    """Positions of the reported joints for states of shape (..., d).

    Returns:
        {joint: (..., 3)} for mocap representations ((..., d) for ``"state"``), metres. Joint-angle
        states are mapped through forward kinematics of ``model`` (default: the bundled model).
    """
    check_representation(representation)
    s = np.asarray(states, dtype=np.float64)
    if representation == "state":
        return {"state": s}
    expected = REPRESENTATION_DIMS[representation]
    if representation != "joint_angles" and s.shape[-1] != expected:
        raise InputError(f"{representation} states need {expected} columns, got shape {s.shape}")
    if representation == "wrist":
        return {"wrist": s}
    if representation == "arm":
        return {j: s[..., 3 * k : 3 * k + 3] for k, j in enumerate(ARM_JOINTS)}
    model = model or default_model()
    if s.shape[-1] != model.nq:
        raise InputError(f"joint-angle states need {model.nq} columns, got shape {s.shape}")
    flat = s.reshape(-1, model.nq)
    pos = model.frame_positions(flat, ARM_JOINTS)  # (n, 3, 3)
    return {j: pos[:, k].reshape(s.shape[:-1] + (3,)) for k, j in enumerate(ARM_JOINTS)}


def goal_of(representation: str, state: np.ndarray, model: HumanModel | None = None) -> np.ndarray:
    """The goal that a state reaches: the constrained coordinates (or the wrist position via FK)."""
    s = np.asarray(state, dtype=np.float64)
    sl = goal_slice(representation, s.shape[-1])
    if sl is not None:
        return s[..., sl]
    return joint_positions(representation, s, model)["wrist"]
