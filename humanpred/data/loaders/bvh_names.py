"""A skeleton file's length unit from the body's size, its axes from the rest pose, and an example skeleton.

Skeleton files (BVH, text exports) do not say their unit. The naming schemes that find the arm are in
:mod:`humanpred.data.loaders.names`.

Units: :func:`detect_unit` measures the arm (shoulder to elbow to wrist, from the rest-pose OFFSETs) in
file units and keeps the one of :data:`~humanpred.data.loaders.units.UNITS` that makes it an adult's arm
(:data:`ARM_RANGE_M`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from humanpred.data.clip import axes_rotation
from humanpred.data.loaders.axes import describe_matrix, detect_axes
from humanpred.data.loaders.names import ARM, normalise
from humanpred.data.loaders.units import CLI_OPTION, UNITS, warn_detected_unit
from humanpred.errors import ParseError

#: one joint of a skeleton: name, parent index (-1: the root), OFFSET (3,) in file units, channels
Joint = tuple[str, int, np.ndarray, list[str]]

#: the unit preferred when it gives a plausible arm: BVH's usual centimetres
PREFERRED_UNIT = "cm"
ARM_RANGE_M = (0.35, 0.9)  # upper arm + forearm of a person (child to tall adult), metres
TYPICAL_ARM_M = 0.6


def arm_length(rest: dict[str, np.ndarray], landmarks: dict[str, str]) -> float | None:
    """Upper arm + forearm in file units: ``|elbow - shoulder| + |wrist - elbow|`` of the rest pose (``rest``:
    joint -> (3,) position, the sum of OFFSETs from the root); None without the three landmarks."""
    if not all(a in landmarks and landmarks[a] in rest for a in ARM):
        return None
    s, e, w = (rest[landmarks[a]] for a in ARM)
    return float(np.linalg.norm(e - s) + np.linalg.norm(w - e))


def detect_unit(arm_units: float, preferred: str = PREFERRED_UNIT) -> tuple[str, float] | None:
    """(unit name of UNITS, metres per unit) of the one unit giving a plausible arm, preferring ``preferred``
    when it is plausible; None when no unit (or, ``preferred`` aside, more than one) fits."""
    fits = {key: m for key, (_, m) in UNITS.items() if ARM_RANGE_M[0] <= arm_units * m <= ARM_RANGE_M[1]}
    if preferred in fits:
        return preferred, fits[preferred]
    return next(iter(fits.items())) if len(fits) == 1 else None


def rest_pose(joints: Sequence[Joint]) -> dict[str, np.ndarray]:
    """Joint -> (3,) rest-pose position in file units: the sum of OFFSETs from the root."""
    rest: dict[str, np.ndarray] = {}
    for name_j, parent, offset, _ in joints:
        rest[name_j] = offset if parent < 0 else rest[joints[parent][0]] + offset
    return rest


def skeleton_axes(path: Path, axes: str | np.ndarray, joints: Sequence[Joint],
          landmarks: Mapping[str, str]) -> tuple[np.ndarray, str]:
    """(file-to-world matrix, how it was found) for ``axes``: "auto" detects them from the rest pose (a toe in
    front of its foot gives the handedness), falling back to the BVH convention "y_up"."""
    if not (isinstance(axes, str) and axes == "auto"):
        rot = axes_rotation(axes, path)
        return rot, f"{describe_matrix(rot)} (axes={axes if isinstance(axes, str) else 'matrix'})"
    rest = rest_pose(joints)
    points = {lm: rest[j] for lm, j in landmarks.items() if j in rest}
    toe = next((j for j in joints if "toe" in normalise(j[0]) and j[1] >= 0), None)
    front = None if toe is None else (rest[toe[0]], rest[joints[toe[1]][0]])
    found = detect_axes(points, front)
    if found is None:
        rot = axes_rotation("y_up", path)
        return rot, f"{describe_matrix(rot)} (the BVH convention; the rest pose does not show the axes)"
    return found[0], f"{found[1]} (from the rest pose)"


def skeleton_units(path: Path, joints: Sequence[Joint], landmarks: Mapping[str, str],
                   scheme: str) -> tuple[float, str]:
    """(metres per file unit, how it was found) from the rest-pose arm (:func:`humanpred.data.loaders.bvh.load_bvh`);
    centimetres when the file has no arm."""
    arm = arm_length(rest_pose(joints), landmarks)
    if arm is None:
        return UNITS["cm"][1], "centimetres (no arm to measure)"
    found = detect_unit(arm)
    lo, hi = ARM_RANGE_M
    if found is None:
        fit = TYPICAL_ARM_M / arm if arm > 0 else float("nan")
        raise ParseError(path, f"the arm ({landmarks['shoulder']} to {landmarks['wrist']}, {scheme} names) is "
                         f"{arm:.4g} file units long; no usual unit makes that a person's arm ({lo}-{hi} m; "
                         f"centimetres give {arm * 0.01:.3g} m): pass units=<metres per unit> ({CLI_OPTION} on the "
                         f"command line), e.g. units={fit:.3g} for a {TYPICAL_ARM_M} m arm")
    unit, metres = found
    how = f"{UNITS[unit][0]} (detected: a {arm * metres:.2f} m arm)"
    if unit != PREFERRED_UNIT:
        warn_detected_unit(path, unit, metres, f"in centimetres the arm would be {arm * 0.01:.3g} m, in "
                           f"{UNITS[unit][0]} {arm * metres:.2f} m")
    return metres, how


#: An adult skeleton in CMU/Mixamo names: (joint, parent, OFFSET in metres; Y up, facing +Z, +X to the left).
#: Used to write example BVH files (tests, the fuzzing harness).
CMU_EXAMPLE_BONES: tuple[tuple[str, str | None, tuple[float, float, float]], ...] = (
    ("Hips", None, (0, 0.95, 0)), ("LeftUpLeg", "Hips", (0.09, 0, 0)), ("RightUpLeg", "Hips", (-0.09, 0, 0)),
    ("LeftLeg", "LeftUpLeg", (0, -0.45, 0)), ("LeftFoot", "LeftLeg", (0, -0.42, 0)),
    ("LeftToeBase", "LeftFoot", (0, -0.05, 0.13)), ("RightLeg", "RightUpLeg", (0, -0.45, 0)),
    ("RightFoot", "RightLeg", (0, -0.42, 0)), ("RightToeBase", "RightFoot", (0, -0.05, 0.13)),
    ("Spine", "Hips", (0, 0.12, 0)), ("Spine1", "Spine", (0, 0.2, 0)), ("Neck", "Spine1", (0, 0.12, 0)),
    ("Head", "Neck", (0, 0.1, 0)), ("LeftShoulder", "Spine1", (0.02, 0.1, 0)),
    ("LeftArm", "LeftShoulder", (0.16, 0, 0)), ("LeftForeArm", "LeftArm", (0.3, 0, 0)),
    ("LeftHand", "LeftForeArm", (0.26, 0, 0)), ("RightShoulder", "Spine1", (-0.02, 0.1, 0)),
    ("RightArm", "RightShoulder", (-0.16, 0, 0)), ("RightForeArm", "RightArm", (-0.3, 0, 0)),
    ("RightHand", "RightForeArm", (-0.26, 0, 0)),
)
