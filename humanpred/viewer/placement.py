"""Where the context body stands for position-only data (wrist, arm), so that the data's arm meets it.

Mocap trajectories are in the reach frame (:mod:`humanpred.data.mocap`): its origin is the pelvis when the
source has one, else the midpoint of the two shoulders (camera data such as ICL). The drawn body (the URDF
human at its zero configuration) stands on its pelvis at the origin, so for shoulder-origin data it has to be
lowered by its pelvis-to-shoulder height, or the arm floats at hip height beside it. Heading: the reach frame's
x axis already faces the way the data says (forward from the shoulder line), as the body does.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pinocchio as pin

from humanpred.representation import joint_positions

BODY_ORIGINS = ("pelvis", "shoulders")


def body_origin_of(meta: Mapping[str, Any]) -> str:
    """``"shoulders"`` when a dataset's reach frame is the shoulder midpoint (its ``meta["frame"]``), else
    ``"pelvis"``."""
    frame = str(meta.get("frame", ""))
    return "shoulders" if "shoulder-midpoint origin" in frame and "pelvis origin" not in frame else "pelvis"


def _body_shoulders(model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    """(right, left) shoulder joint centres (3,) of the URDF human at q = 0, metres."""
    data = model.createData()
    pin.forwardKinematics(model, data, np.zeros(model.nq))
    pin.updateFramePlacements(model, data)
    return tuple(np.array(data.oMf[model.getFrameId(n)].translation) for n in ("shoulder", "shoulder_l"))


def body_offset(representation: str, past: np.ndarray, body_origin: str, model: pin.Model) -> np.ndarray:
    """(3,) translation of the drawn body (and its floor and table) for the data's reach frame.

    ``"pelvis"``: none. ``"shoulders"``: arm data puts the body's right shoulder on the data's shoulder at the
    first observed frame; wrist data puts the body's shoulder midpoint at the origin.
    """
    if body_origin == "pelvis" or representation == "joint_angles":
        return np.zeros(3)
    right, left = _body_shoulders(model)
    if representation == "arm":
        return joint_positions("arm", np.asarray(past)[:1])["shoulder"][0] - right
    return -(right + left) / 2
