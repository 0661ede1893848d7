"""The human model in Pinocchio (FK, Jacobians), the IK fit to joint centres, differential-IK tracking."""

from __future__ import annotations

from humanpred.kinematics.ik import (  # noqa: F401
    PELVIS_TRANSLATION,
    TRUNK_JOINTS,
    fit_ik,
    fit_segment_lengths,
)
from humanpred.kinematics.ik_result import IKResult  # noqa: F401
from humanpred.kinematics.model import (  # noqa: F401
    ARM_FRAMES,
    EXPECTED_NQ,
    EXPECTED_PRISMATIC,
    EXPECTED_REVOLUTE,
    LENGTH_JOINTS,
    REQUIRED_FRAMES,
    HumanModel,
    default_urdf_path,
)
from humanpred.kinematics.tracking import track_frame  # noqa: F401

__all__ = [
    "ARM_FRAMES",
    "EXPECTED_NQ",
    "EXPECTED_PRISMATIC",
    "EXPECTED_REVOLUTE",
    "HumanModel",
    "IKResult",
    "LENGTH_JOINTS",
    "PELVIS_TRANSLATION",
    "REQUIRED_FRAMES",
    "TRUNK_JOINTS",
    "default_urdf_path",
    "fit_ik",
    "fit_segment_lengths",
    "track_frame",
]
