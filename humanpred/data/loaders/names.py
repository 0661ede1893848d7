"""Skeleton naming schemes: which of a file's joints are the landmarks humanpred needs.

A file's joints are matched against the published bone/segment/joint names of each scheme below (names
normalised: lower case, letters and digits only, a ``namespace:`` or ``Subject|`` prefix dropped, and for
prefixed exports such as OptiTrack's ``Skeleton1_RUArm`` the part after the first ``_`` also tried). A scheme
matches when it names the whole right arm (shoulder, elbow, wrist) and, where two schemes share arm names,
its signature joint is present. The canonical landmarks (:data:`humanpred.data.clip.CANONICAL_LANDMARKS`) are
joint *centres*: a rig's "shoulder" or "collar" bone is the clavicle, its "upper arm" bone starts at the
shoulder joint centre.

Schemes and their sources:

* **CMU/Mixamo**: the CMU BVH conversions (cgspeed) and Adobe Mixamo rigs (``mixamorig:`` prefix):
  ``Hips, Spine, Spine1, Neck, Head, RightShoulder (clavicle), RightArm, RightForeArm, RightHand, RightUpLeg``.
* **Biovision**: the BVH format's own examples (Biovision BVH, Meredith & Maddock, "Motion capture file
  formats explained", Univ. Sheffield 2001): ``Hips, Chest, Neck, RightCollar, RightUpArm, RightLowArm``.
* **3ds Max Biped**: Autodesk 3ds Max Character Studio Biped: ``Bip01 Pelvis, Bip01 R Clavicle,
  Bip01 R UpperArm, Bip01 R Forearm, Bip01 R Hand, Bip01 R Thigh``.
* **Unity humanoid**: Unity's ``HumanBodyBones`` (docs.unity3d.com/ScriptReference/HumanBodyBones.html):
  ``Hips, Spine, Chest, UpperChest, Neck, Head, RightShoulder (clavicle), RightUpperArm, RightLowerArm,
  RightHand, RightUpperLeg``; and the Mecanim avatar bone names of humanoid rigs exported with side suffixes:
  ``Shoulder_R, UpperArm_R, LowerArm_R, Hand_R, UpperLeg_R, LowerLeg_R, Foot_R``.
* **Xsens MVN**: the 23 segments of the Xsens MVN User Manual (segment labels of MVNX/BVH exports):
  ``Pelvis, L5, L3, T12, T8, Neck, Head, RightShoulder (clavicle), RightUpperArm, RightForeArm, RightHand,
  RightUpperLeg, RightLowerLeg, RightFoot, RightToe`` (and ``Left...``); a segment's origin is its proximal
  joint, so ``RightUpperArm`` is the shoulder joint centre.
* **OptiTrack Motive**: Motive skeleton bone names as NatNet streams and exports them (OptiTrack Motive
  documentation, "Skeleton Tracking"): ``Hip, Ab, Chest, Neck, Head, RShoulder (clavicle), RUArm, RFArm,
  RHand, RThigh, RShin, RFoot, RToe``, usually prefixed with the asset name (``Skeleton1_RUArm``).
* **Kinect v2**: ``JointType`` of the Kinect for Windows SDK 2.0 (learn.microsoft.com, JointType
  enumeration): ``SpineBase, SpineMid, SpineShoulder, Neck, Head, ShoulderRight, ElbowRight, WristRight,
  HandRight, HipRight`` (and ``...Left``); camera space in metres, y up.
* **Azure Kinect**: ``k4abt_joint_id_t`` of the Azure Kinect Body Tracking SDK (learn.microsoft.com,
  azure/kinect-dk/body-joints): ``PELVIS, SPINE_NAVEL, SPINE_CHEST, NECK, CLAVICLE_RIGHT, SHOULDER_RIGHT,
  ELBOW_RIGHT, WRIST_RIGHT, HAND_RIGHT, HIP_RIGHT``; depth-camera space in millimetres, y down.
* **generic**: names such as RShoulder / right_elbow / RWrist / Neck / MidHip (:func:`guess_landmarks`).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

ARM = ("shoulder", "elbow", "wrist")


@dataclass(frozen=True)
class NamingScheme:
    """One scheme: landmark -> its normalised joint names, the joints one of which must be present."""

    name: str
    landmarks: dict[str, tuple[str, ...]]
    signature: tuple[str, ...] = ()


def _sided(pelvis: str | tuple[str, ...], thorax: tuple[str, ...], upper: str, lower: str, hand: str,
           hip: str, right: str = "right", left: str = "left", suffix: bool = False) -> dict[str, tuple[str, ...]]:
    """The landmark table of a scheme whose right/left joints are ``<side><bone>`` (or ``<bone><side>``)."""

    def s(side: str, bone: str) -> tuple[str, ...]:
        return (bone + side,) if suffix else (side + bone,)

    return {"pelvis": (pelvis,) if isinstance(pelvis, str) else pelvis, "thorax": thorax,
            "shoulder": s(right, upper), "elbow": s(right, lower), "wrist": s(right, hand),
            "lshoulder": s(left, upper), "rhip": s(right, hip), "lhip": s(left, hip)}


#: Tried in order; see the module docstring for each scheme's source.
SCHEMES: tuple[NamingScheme, ...] = (
    NamingScheme("CMU/Mixamo", _sided("hips", ("neck", "neck1"), "arm", "forearm", "hand", "upleg")),
    NamingScheme("Biovision", _sided("hips", ("neck",), "uparm", "lowarm", "hand", "upleg")),
    NamingScheme("3ds Max Biped", _sided("pelvis", ("neck",), "upperarm", "forearm", "hand", "thigh", "r", "l")),
    NamingScheme("Unity humanoid", _sided("hips", ("neck",), "upperarm", "lowerarm", "hand", "upperleg")),
    NamingScheme("Unity humanoid (_R/_L)", _sided("hips", ("neck",), "upperarm", "lowerarm", "hand", "upperleg",
                                                  "r", "l", suffix=True)),
    NamingScheme("Xsens MVN", _sided("pelvis", ("neck",), "upperarm", "forearm", "hand", "upperleg"),
                 signature=("t8", "l5", "t12")),
    NamingScheme("OptiTrack Motive", _sided(("hip", "hips"), ("neck",), "uarm", "farm", "hand", "thigh", "r", "l")),
    NamingScheme("Azure Kinect", _sided("pelvis", ("neck",), "shoulder", "elbow", "wrist", "hip", suffix=True),
                 signature=("spinechest", "spinenavel", "clavicleright")),
    NamingScheme("Kinect v2", _sided("spinebase", ("spineshoulder",), "shoulder", "elbow", "wrist", "hip",
                                     suffix=True), signature=("spinebase", "spinemid", "spineshoulder")),
)

#: generic joint names (normalised) -> landmark
GENERIC_ALIASES: dict[str, str] = {
    "rwrist": "wrist", "rightwrist": "wrist", "relbow": "elbow", "rightelbow": "elbow",
    "rshoulder": "shoulder", "rightshoulder": "shoulder", "lshoulder": "lshoulder", "leftshoulder": "lshoulder",
    "pelvis": "pelvis", "root": "pelvis", "hips": "pelvis", "midhip": "pelvis", "thorax": "thorax", "neck": "thorax",
    "lhip": "lhip", "lefthip": "lhip", "rhip": "rhip", "righthip": "rhip",
}


def normalise(name: str) -> str:
    """A joint name as the schemes write it: namespace dropped, lower case, letters and digits only."""
    name = re.split(r"[:|]", name)[-1]  # mixamorig:RightArm, Subject|RightArm
    key = re.sub(r"[^a-z0-9]", "", name.lower())
    return re.sub(r"^bip0*1", "", key)  # Bip01 R UpperArm -> rupperarm


def _keys(name: str) -> list[str]:
    """The normalised forms a joint name is matched by: the whole name, and the part after an asset prefix."""
    keys = [normalise(name)]
    tail = re.split(r"[:|]", name)[-1]
    if "_" in tail:
        keys.append(normalise(tail.split("_", 1)[1]))  # Skeleton1_RUArm -> ruarm
    return keys


def guess_landmarks(joint_names: Sequence[str]) -> dict[str, str]:
    """Landmarks of generic joint names (RWrist, right_elbow, Neck, MidHip, ...): :data:`GENERIC_ALIASES`."""
    out: dict[str, str] = {}
    for j in joint_names:
        canon = GENERIC_ALIASES.get(re.sub(r"[^a-z]", "", j.lower()))
        if canon and canon not in out:
            out[canon] = j
    return out


def naming_scheme(joint_names: Sequence[str]) -> tuple[str, dict[str, str]]:
    """(scheme name, landmark -> joint name) of a file's joint names.

    The first scheme of :data:`SCHEMES` naming the whole right arm (and holding one of its signature joints,
    where it has any) wins; otherwise ``("generic", guess_landmarks(joint_names))``.
    """
    by_key: dict[str, str] = {}
    for depth in (0, 1):  # whole names first: they win over the tails of prefixed names
        for j in joint_names:
            ks = _keys(j)
            if depth < len(ks):
                by_key.setdefault(ks[depth], j)
    for scheme in SCHEMES:
        if scheme.signature and not any(k in by_key for k in scheme.signature):
            continue
        found = {lm: next(by_key[k] for k in keys if k in by_key) for lm, keys in scheme.landmarks.items()
                 if any(k in by_key for k in keys)}
        if all(a in found for a in ARM):
            return scheme.name, found
    return "generic", guess_landmarks(joint_names)


__all__ = ["ARM", "GENERIC_ALIASES", "NamingScheme", "SCHEMES", "guess_landmarks", "naming_scheme", "normalise"]
