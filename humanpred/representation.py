"""The one registry of data representations: what each state means, its goal, its joint positions.

Every representation is a frozen :class:`Representation`; :data:`REGISTRY` maps names to them, and
everything else (the Dataset's list of names, the mocap loaders' landmarks and state names, the
trajectory-optimisation terms' joint slices, the evaluation's joint positions) reads it from here.

- ``"state"``: the paper's 1-D synthetic data (any d); the goal is the whole state; one "joint" ``state``.
- ``"wrist"`` (3): wrist xyz (m, reach frame); the goal is the wrist.
- ``"arm"`` (9): shoulder, elbow, wrist xyz (m); the goal constrains only the wrist (as in the paper).
- ``"joint_angles"`` (17): generalised coordinates of the human model (rad, and m for the 5 prismatic
  joints); the goal is on the wrist position through forward kinematics (task space).

This module imports only :mod:`humanpred.errors` and (lazily, for forward kinematics) :mod:`humanpred.kinematics`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np

from humanpred.errors import InputError, UnknownNameError

if TYPE_CHECKING:
    from humanpred.kinematics.model import HumanModel

#: The joint centres of the paper's arm representation, in the order of its state.
ARM_JOINTS = ("shoulder", "elbow", "wrist")
#: The joint-angle dimension: the human model's nq (kinematics.model.EXPECTED_NQ; pinocchio is not imported here).
JOINT_ANGLES_DIM = 17


@dataclass(frozen=True, eq=False)
class Representation:
    """One state space.

    Attributes:
        name: the registry key (``"wrist"``, ...).
        dim: state dimension d, or None when any d is allowed (``"state"``).
        joints: the joints whose positions an evaluation reports, in order.
        joint_slices: where each joint's xyz (metres) sits in the state; empty when positions need forward
            kinematics (``"joint_angles"``) or the state is not a position (``"state"``).
        goal_joint: the joint a goal constrains (``"wrist"``), or None when the goal is the whole state.
        needs_fk: True when joint positions come from forward kinematics of the human model.
        landmarks: the mocap landmarks a clip needs for this representation (empty: not built from mocap).
        state_names: the names of the d state coordinates, or None when they come from elsewhere
            (``"state"``: one per dimension; ``"joint_angles"``: the URDF joint names).
        description: one line for help texts.
    """

    name: str
    dim: int | None
    joints: tuple[str, ...]
    joint_slices: Mapping[str, slice]
    goal_joint: str | None
    needs_fk: bool
    landmarks: tuple[str, ...]
    state_names: tuple[str, ...] | None
    description: str

    @property
    def from_mocap(self) -> bool:
        """True when datasets of this representation are built from mocap clips."""
        return bool(self.landmarks)

    def goal_slice(self, dim: int) -> slice | None:
        """The state coordinates a goal constrains, or None when the goal is in task space (joint angles)."""
        if self.goal_joint is None:
            return slice(0, dim)
        return self.joint_slices.get(self.goal_joint)

    def joint_slice(self, joint: str) -> slice | None:
        """Where ``joint``'s xyz sits in the state, or None when it is not stored there."""
        return self.joint_slices.get(joint)

    @property
    def upper_arm_slices(self) -> tuple[slice, slice] | None:
        """(shoulder, elbow) slices of the state when both are stored (``"arm"``), else None."""
        sh, el = self.joint_slices.get("shoulder"), self.joint_slices.get("elbow")
        return (sh, el) if sh is not None and el is not None else None

    def check_dim(self, d: int) -> None:
        """InputError unless ``d`` columns fit this representation."""
        if self.dim is not None and d != self.dim:
            raise InputError(f"{self.name} states need {self.dim} columns, got {d}")

    def joint_positions(self, states: np.ndarray, model: HumanModel | None = None) -> dict[str, np.ndarray]:
        """{joint: (..., 3)} positions (metres) of the reported joints for states (..., d).

        ``"state"`` returns {"state": (..., d)}. Joint-angle states go through forward kinematics of
        ``model`` (default: the bundled model).
        """
        s = np.asarray(states, dtype=np.float64)
        if not self.joints or self.name == "state":
            return {"state": s}
        if not self.needs_fk:
            if s.shape[-1] != self.dim:
                raise InputError(f"{self.name} states need {self.dim} columns, got shape {s.shape}")
            return {j: s[..., self.joint_slices[j]] for j in self.joints}
        model = model or default_model()
        if s.shape[-1] != model.nq:
            raise InputError(f"joint-angle states need {model.nq} columns, got shape {s.shape}")
        pos = model.frame_positions(s.reshape(-1, model.nq), self.joints)  # (n, k, 3)
        return {j: pos[:, k].reshape(s.shape[:-1] + (3,)) for k, j in enumerate(self.joints)}

    def goal_of(self, state: np.ndarray, model: HumanModel | None = None) -> np.ndarray:
        """The goal a state (..., d) reaches: the constrained coordinates, or the wrist position via FK."""
        s = np.asarray(state, dtype=np.float64)
        sl = self.goal_slice(s.shape[-1])
        if sl is not None:
            return s[..., sl]
        return self.joint_positions(s, model)[self.goal_joint or "wrist"]


def _xyz(joints: tuple[str, ...]) -> tuple[MappingProxyType, tuple[str, ...]]:
    slices = {j: slice(3 * k, 3 * k + 3) for k, j in enumerate(joints)}
    return MappingProxyType(slices), tuple(f"{j}_{a}" for j in joints for a in "xyz")


_WRIST_SLICES, _WRIST_NAMES = _xyz(("wrist",))
_ARM_SLICES, _ARM_NAMES = _xyz(ARM_JOINTS)

#: name -> Representation, in the order help texts list them.
REGISTRY: Mapping[str, Representation] = MappingProxyType(
    {
        "state": Representation(
            "state", None, ("state",), MappingProxyType({}), None, False, (), None,
            "the paper's 1-D synthetic data; the goal is the whole state",
        ),
        "wrist": Representation(
            "wrist", 3, ("wrist",), _WRIST_SLICES, "wrist", False, ("wrist",), _WRIST_NAMES,
            "wrist xyz (m, reach frame)",
        ),
        "arm": Representation(
            "arm", 9, ARM_JOINTS, _ARM_SLICES, "wrist", False, ARM_JOINTS, _ARM_NAMES,
            "shoulder, elbow, wrist xyz (m, reach frame); the goal is the wrist",
        ),
        "joint_angles": Representation(
            "joint_angles", JOINT_ANGLES_DIM, ARM_JOINTS, MappingProxyType({}), "wrist", True,
            ("pelvis", "thorax", "shoulder", "elbow", "wrist"), None,
            "the human model's 17 coordinates (IK fit); the goal is the wrist through FK",
        ),
    }
)
#: All representation names; and those built from mocap clips.
REPRESENTATION_NAMES = tuple(REGISTRY)
MOCAP_REPRESENTATIONS = tuple(n for n, r in REGISTRY.items() if r.from_mocap)


def get_representation(name: str) -> Representation:
    """The registered representation ``name``; UnknownNameError lists the valid names."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise UnknownNameError("representation", str(name), REPRESENTATION_NAMES) from None


def check_representation(representation: str) -> str:
    """``representation`` when it is a registered name, else UnknownNameError."""
    return get_representation(representation).name


def goal_slice(representation: str, dim: int) -> slice | None:
    """The state coordinates a goal constrains, or None when the goal is in task space (joint angles)."""
    return get_representation(representation).goal_slice(dim)


def joint_names(representation: str) -> tuple[str, ...]:
    """The joints whose positions an evaluation reports for this representation."""
    return get_representation(representation).joints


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
    return get_representation(representation).joint_positions(states, model)


def goal_of(representation: str, state: np.ndarray, model: HumanModel | None = None) -> np.ndarray:
    """The goal that a state reaches: the constrained coordinates (or the wrist position via FK)."""
    return get_representation(representation).goal_of(state, model)


__all__ = [
    "ARM_JOINTS", "MOCAP_REPRESENTATIONS", "REGISTRY", "REPRESENTATION_NAMES",
    "Representation", "check_representation", "default_model", "get_representation", "goal_of", "goal_slice",
    "joint_names", "joint_positions",
]
