"""Acclaim ASF (skeleton) / AMC (motion) files, e.g. HDM05 and CMU mocap, with forward kinematics.

FK (the Acclaim convention): every bone b has a rest direction ``d_b`` (unit, global at rest), a
length ``l_b`` and an ``axis`` (Euler angles, degrees, in the stated order) giving its local frame
``C_b``. With the AMC rotation ``M_b`` (the bone's dofs applied in the order listed by ``dof``), its
global rotation is ``G_b = G_parent C_b M_b C_b^-1`` and its tip is ``start_b + G_b d_b l_b``; a
bone starts at its parent's tip, the root's children at the root position. Euler angles of order
"XYZ" rotate about x first (``R = Rz Ry Rx``).

Joint names follow the HDM05 MATLAB parser, so the 31 joints compare one to one with its
``jointTrajectories``: ``"root"`` and, for every bone in depth-first order, its **tip** named
``"<parent>_@_<bone>"`` (e.g. the wrist centre, tip of bone ``rwrist``, is ``"rradius_@_rwrist"``).

Units and axes: ASF ``:units length L`` means file values / L are inches (the Acclaim / HDM05 / CMU
convention), so metres = value / L * 0.0254 (override with ``units``, :mod:`humanpred.data.loaders.units`).
ASF skeletons are Y up, facing +Z, with +X to the actor's left; the clip's world (z up, x forward, y left) is
``world = (asf_z, asf_x, asf_y)``, a cyclic permutation (a proper rotation, handedness kept).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from humanpred.data.clip import Y_UP_TO_WORLD, Clip
from humanpred.data.loaders.amc import parse_amc
from humanpred.data.loaders.asf import parse_asf
from humanpred.data.loaders.asf_fk import forward_kinematics
from humanpred.data.loaders.landmark_map import LandmarkMap, apply_landmarks
from humanpred.data.loaders.units import Units, metres_per_unit
from humanpred.errors import ParseError

INCH_M = 0.0254
DEFAULT_FPS = 120.0

# ASF (x, y, z) -> world (x forward, y left, z up) = (asf_z, asf_x, asf_y)
ASF_TO_WORLD = Y_UP_TO_WORLD

# HDM05 / CMU skeleton: canonical landmark -> joint name (bone tips, see module docstring)
HDM05_LANDMARKS = {
    "pelvis": "root",
    "thorax": "upperback_@_thorax",  # tip of thorax = start of lowerneck = base of the neck
    "shoulder": "thorax_@_rclavicle",  # tip of rclavicle = start of rhumerus
    "elbow": "rclavicle_@_rhumerus",  # tip of rhumerus
    "wrist": "rradius_@_rwrist",  # tip of rwrist = start of rhand
    "lhip": "root_@_lhipjoint",  # tip of lhipjoint = start of lfemur
    "rhip": "root_@_rhipjoint",
    "lshoulder": "thorax_@_lclavicle",
}


# ---- the loader ----------------------------------------------------------------------------------
_HDM05_RE = re.compile(r"^HDM_([a-z]+)_", re.IGNORECASE)
_FPS_RE = re.compile(r"_(\d+(?:\.\d+)?)$")


def actor_from_name(stem: str) -> str:
    """HDM05 actor code from a file stem: 'HDM_bd_grabHighR_001_120' -> 'bd' ('' if none)."""
    m = _HDM05_RE.match(stem)
    return m.group(1).lower() if m else ""


def fps_from_name(stem: str) -> float | None:
    """Frame rate from a trailing '_<fps>' in the stem ('..._120' -> 120.0), else None."""
    m = _FPS_RE.search(stem)
    if m:
        v = float(m.group(1))
        if 10 <= v <= 2000:
            return v
    return None


def _check_same_actor(asf_path: Path, amc_path: Path) -> None:
    """Refuse an HDM05 AMC of one actor with the skeleton of another (``HDM_bd.asf`` for ``HDM_mm_...``)."""
    motion_actor = actor_from_name(amc_path.stem)
    skeleton_actor = actor_from_name(asf_path.stem + "_")  # HDM_bd.asf -> bd
    if motion_actor and skeleton_actor and skeleton_actor != motion_actor:
        raise ParseError(amc_path, f"is a motion of actor {motion_actor!r} but the skeleton found is {asf_path.name} "
                         f"(actor {skeleton_actor!r}): bone lengths differ between actors; put HDM_{motion_actor}.asf "
                         "beside the AMC file (or in ../asf)")


def load_asf_amc(
    asf_path: str | os.PathLike[str],
    amc_path: str | os.PathLike[str],
    fps: float | None = None,
    *,
    units: Units = None,
    landmarks: LandmarkMap = None,
    actor: str | None = None,
) -> Clip:
    """Load an ASF skeleton + AMC motion as a :class:`Clip` of the skeleton's joint positions.

    Args:
        asf_path, amc_path: the files (read as latin-1).
        fps: frame rate in Hz; default: from a ``_<fps>`` suffix of the AMC name (HDM05
            ``*_120.amc``), else 120 Hz (HDM05 and CMU). An explicit value always wins.
        units: a unit name (``"cm"``, ...) or metres per file length unit
            (:func:`~humanpred.data.loaders.units.metres_per_unit`); default None: ``0.0254 / units_length``
            from the ASF (Acclaim inches).
        landmarks: landmark -> joint entries put over the HDM05/CMU ones (a dict, ``"wrist=rwrist"`` or a
            file, :mod:`~humanpred.data.loaders.landmark_map`).
        actor: subject label; default from an HDM05 name ``HDM_<actor>_...``, else the ASF stem.

    Returns a Clip with 1 + n_bones joints named as the HDM05 parser names them (see module
    docstring), ``channels`` the AMC values (degrees as in the file) named ``<segment>_<dof>``, and
    HDM05/CMU ``landmarks`` where the skeleton has those bones.
    """
    metres = metres_per_unit(units)
    _check_same_actor(Path(asf_path), Path(amc_path))
    skel = parse_asf(asf_path)
    motion = parse_amc(amc_path, skel)
    pos, names = forward_kinematics(skel, motion)
    scale = metres if metres is not None else INCH_M / skel.length_unit
    pos = (pos * scale) @ ASF_TO_WORLD.T
    stem = Path(amc_path).stem
    if fps is None:
        fps = fps_from_name(stem) or DEFAULT_FPS
    if actor is None:
        actor = actor_from_name(stem) or actor_from_name(Path(asf_path).stem) or Path(asf_path).stem
    layout = skel.dof_layout()
    channels = np.concatenate([motion.values[s] for s in layout], axis=1)
    channel_names = [f"{s}_{d}" for s, dofs in layout.items() for d in dofs]
    found = {k: v for k, v in HDM05_LANDMARKS.items() if v in names}
    lms = apply_landmarks(names, found, landmarks, amc_path)
    return Clip(
        positions=pos,
        joint_names=names,
        fps=fps,
        name=stem,
        actor=actor,
        source=str(amc_path),
        channels=channels,
        channel_names=channel_names,
        landmarks=lms,
        provenance={"format": "ASF/AMC", "scheme": "HDM05/CMU ASF", "landmarks": dict(lms),
                    "landmarks_given": sorted(set(lms.items()) - set(found.items())), "metres_per_unit": scale,
                    "unit": "given" if metres is not None else f"ASF :units length {skel.length_unit:g} (inches)",
                    "axes": "up +y, left +x, forward +z (the ASF convention)", "fps": float(fps)},
    )
