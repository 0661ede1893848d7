"""BVH joint-naming schemes -> landmarks, and the file's length unit from the body's size.

BVH files do not say which joint is the shoulder, nor their unit. Naming schemes in wide use:

* **CMU / Mixamo** (the CMU BVH conversions, Mixamo rigs, often ``mixamorig:`` prefixed): ``Hips``,
  ``Spine``, ``Neck``, ``Head``, ``RightShoulder``, ``RightArm``, ``RightForeArm``, ``RightHand``,
  ``RightUpLeg``. The trap: ``RightShoulder`` / ``LeftShoulder`` are the *clavicles* (at the base of the
  neck); the shoulder joint centre is ``RightArm``, the elbow ``RightForeArm``, the wrist ``RightHand``.
* **Biovision** (the original BVH examples): ``Hips``, ``Chest``, ``Neck``, ``RightCollar`` (clavicle),
  ``RightUpArm``, ``RightLowArm``, ``RightHand``, ``RightUpLeg``.
* **3ds Max Biped** (``Bip01 R UpperArm`` ...): ``Bip01 Pelvis``, ``Bip01 Neck``, ``Bip01 R Clavicle``,
  ``Bip01 R UpperArm``, ``Bip01 R Forearm``, ``Bip01 R Hand``, ``Bip01 R Thigh``.
* **generic**: joint names such as RShoulder / RightElbow / RWrist
  (:func:`humanpred.data.loaders.text.guess_landmarks`), used when none of the above matches.

Units: :func:`detect_unit` measures the arm (shoulder to elbow to wrist, from the rest-pose OFFSETs) in
file units and keeps the one of :data:`~humanpred.data.loaders.units.UNITS` that makes it an adult's arm
(:data:`ARM_RANGE_M`).
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

from humanpred.data.loaders.text import guess_landmarks
from humanpred.data.loaders.units import UNITS

# scheme -> landmark -> joint names (normalised: lower case, letters and digits only, namespace dropped)
SCHEMES: dict[str, dict[str, tuple[str, ...]]] = {
    "CMU/Mixamo": {
        "pelvis": ("hips",), "thorax": ("neck", "neck1"), "shoulder": ("rightarm",), "elbow": ("rightforearm",),
        "wrist": ("righthand",), "lshoulder": ("leftarm",), "rhip": ("rightupleg",), "lhip": ("leftupleg",),
    },
    "Biovision": {
        "pelvis": ("hips",), "thorax": ("neck",), "shoulder": ("rightuparm",), "elbow": ("rightlowarm",),
        "wrist": ("righthand",), "lshoulder": ("leftuparm",), "rhip": ("rightupleg",), "lhip": ("leftupleg",),
    },
    "3ds Max Biped": {
        "pelvis": ("pelvis",), "thorax": ("neck",), "shoulder": ("rupperarm",), "elbow": ("rforearm",),
        "wrist": ("rhand",), "lshoulder": ("lupperarm",), "rhip": ("rthigh",), "lhip": ("lthigh",),
    },
}
ARM = ("shoulder", "elbow", "wrist")
#: the unit preferred when it gives a plausible arm: BVH's usual centimetres
PREFERRED_UNIT = "cm"
ARM_RANGE_M = (0.35, 0.9)  # upper arm + forearm of a person (child to tall adult), metres
TYPICAL_ARM_M = 0.6


def _norm(name: str) -> str:
    name = name.rsplit(":", 1)[-1]  # mixamorig:RightArm
    key = re.sub(r"[^a-z0-9]", "", name.lower())
    return re.sub(r"^bip0*1", "", key)  # Bip01 R UpperArm -> rupperarm


def naming_scheme(joint_names: Sequence[str]) -> tuple[str, dict[str, str]]:
    """(scheme name, landmark -> joint name) for BVH joint names; the first scheme naming the whole arm wins."""
    by_key: dict[str, str] = {}
    for j in joint_names:
        by_key.setdefault(_norm(j), j)
    for scheme, table in SCHEMES.items():
        found = {lm: next(by_key[k] for k in keys if k in by_key) for lm, keys in table.items()
                 if any(k in by_key for k in keys)}
        if all(a in found for a in ARM):
            return scheme, found
    return "generic", guess_landmarks(joint_names)


def arm_length(rest: dict[str, np.ndarray], landmarks: dict[str, str]) -> float | None:
    """Upper arm + forearm in file units: ``|elbow - shoulder| + |wrist - elbow|`` of the rest pose (``rest``:
    joint -> (3,) position, the sum of OFFSETs from the root); None without the three landmarks."""
    if not all(a in landmarks and landmarks[a] in rest for a in ARM):
        return None
    s, e, w = (rest[landmarks[a]] for a in ARM)
    return float(np.linalg.norm(e - s) + np.linalg.norm(w - e))


def detect_unit(arm_units: float) -> tuple[str, float] | None:
    """(unit name of UNITS, metres per unit) of the one unit giving a plausible arm, preferring centimetres
    when it is plausible; None when no unit (or, centimetres aside, more than one) fits."""
    fits = {key: m for key, (_, m) in UNITS.items() if ARM_RANGE_M[0] <= arm_units * m <= ARM_RANGE_M[1]}
    if PREFERRED_UNIT in fits:
        return PREFERRED_UNIT, fits[PREFERRED_UNIT]
    return next(iter(fits.items())) if len(fits) == 1 else None


#: An adult skeleton in CMU/Mixamo names: (joint, parent, OFFSET in metres; Y up, facing +Z, +X to the left).
#: Used to write example BVH files (tests, the fuzzing harness).
CMU_EXAMPLE_BONES: tuple[tuple[str, str | None, tuple[float, float, float]], ...] = (
    ("Hips", None, (0, 0.95, 0)), ("LeftUpLeg", "Hips", (0.09, 0, 0)), ("RightUpLeg", "Hips", (-0.09, 0, 0)),
    ("Spine", "Hips", (0, 0.12, 0)), ("Spine1", "Spine", (0, 0.2, 0)), ("Neck", "Spine1", (0, 0.12, 0)),
    ("Head", "Neck", (0, 0.1, 0)), ("LeftShoulder", "Spine1", (0.02, 0.1, 0)),
    ("LeftArm", "LeftShoulder", (0.16, 0, 0)), ("LeftForeArm", "LeftArm", (0.3, 0, 0)),
    ("LeftHand", "LeftForeArm", (0.26, 0, 0)), ("RightShoulder", "Spine1", (-0.02, 0.1, 0)),
    ("RightArm", "RightShoulder", (-0.16, 0, 0)), ("RightForeArm", "RightArm", (-0.3, 0, 0)),
    ("RightHand", "RightForeArm", (-0.26, 0, 0)),
)
