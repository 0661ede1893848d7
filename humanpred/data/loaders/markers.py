"""Joint centres from labelled skin markers: the Vicon Plug-in Gait set and the ISB upper-limb sets.

Marker labels are matched after normalisation (lower case, letters and digits; a ``Subject:`` prefix is
the marker's owner): a base name of :data:`MARKERS`, with the side as a ``R``/``L``/``Right``/``Left``
prefix or suffix (``RELB``, ``EL_R``), or unsided (``EPICl``: one measured arm, the right one unless the
thorax markers show it is the left, which is refused: humanpred models the right arm).

Sources of the marker names: ISB recommendation on the upper limb, Wu et al., "ISB recommendation on
definitions of joint coordinate systems of various joints for the reporting of human joint motion - Part II:
shoulder, elbow, wrist and hand", J Biomech 38 (2005) 981-992 (IJ, PX, C7, T8, AC, EL, EM, RS, US); the
labels of the Delft/Leiden shoulder group (EPICl, EPICm); Vicon Plug-in Gait Reference Guide (CLAV, STRN,
C7, T10, SHO, ELB, WRA, WRB, ASI, PSI).

Joint centres (each an approximation; ``tests/test_markers.py`` measures it on a synthetic marker set built
around known joint centres):

* wrist = midpoint of the radial and ulnar styloids (Wu et al. 2005, the wrist's origin); with one styloid
  marker, that marker (off by half the wrist's width, about 2.5 cm);
* elbow = midpoint of the lateral and medial epicondyles (Wu et al. 2005, the elbow's origin); with the
  lateral one only (Plug-in Gait's ELB), that marker (off by half the elbow's width, about 3.5 cm);
* shoulder (glenohumeral centre) = the acromion marker moved down the thorax's long axis by 17 % of the
  acromion-to-lateral-epicondyle distance (Rab, Petuskey & Bagley, "A method for determination of upper
  extremity kinematics", Gait & Posture 15 (2002) 113-119); the thorax's axis runs from the midpoint of
  PX and T8 to the midpoint of IJ and C7 (Wu et al. 2005), else the world's up;
* thorax = midpoint of IJ and C7 (the base of the neck); pelvis = the mean of the ASIS and PSIS markers;
  rhip / lhip = the ASIS markers (used for the body's heading only).

Markers with a prefix other than the body's (``Box:Corner1``) belong to props: each prop is the mean of
its markers (:attr:`humanpred.data.clip.Clip.props`), kept out of the body's joints.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from humanpred.data.loaders.axes import detect_axes
from humanpred.errors import InputError

#: anatomical marker -> its normalised base names (ISB, the Delft labels, Plug-in Gait)
MARKERS: dict[str, tuple[str, ...]] = {
    "IJ": ("ij", "incisurajugularis", "clav"),
    "PX": ("px", "xiphoid", "strn"),
    "C7": ("c7",),
    "T8": ("t8", "t10"),
    "AC": ("ac", "acr", "acromion", "sho"),
    "EL": ("el", "epicl", "elb", "latepicondyle"),
    "EM": ("em", "epicm", "medepicondyle"),
    "RS": ("rs", "rsty", "radialstyloid", "wra"),
    "US": ("us", "usty", "ulnarstyloid", "wrb"),
    "ASIS": ("asis", "asi"),
    "PSIS": ("psis", "psi"),
}
MIDLINE = ("IJ", "PX", "C7", "T8")
#: Rab et al. 2002: the glenohumeral centre lies this fraction of the distance ``|AC - EL|`` below the acromion marker
GH_BELOW_ACROMION = 0.17
_SIDES = (("right", "R"), ("left", "L"), ("r", "R"), ("l", "L"))
_BASE_TO_MARKER = {b: m for m, bases in MARKERS.items() for b in bases}


def parse_marker(label: str) -> tuple[str, str | None, str | None]:
    """(owner prefix ("" when none), anatomical marker of :data:`MARKERS` or None, side "R"/"L"/"" or None)."""
    owner, _, tail = label.rpartition(":")
    n = re.sub(r"[^a-z0-9]", "", tail.lower())
    if n in _BASE_TO_MARKER:
        return owner, _BASE_TO_MARKER[n], ""
    for word, side in _SIDES:
        for base in (n[len(word):] if n.startswith(word) else None, n[: -len(word)] if n.endswith(word) else None):
            if base and base in _BASE_TO_MARKER and _BASE_TO_MARKER[base] not in MIDLINE:
                return owner, _BASE_TO_MARKER[base], side
    return owner, None, None


@dataclass
class MarkerBody:
    """The joint centres computed from a marker set (see the module docstring)."""

    names: list[str]  #: the joint names: the body's markers, then the joint centres
    positions: np.ndarray  #: (n_frames, n_names, 3) metres, world
    landmarks: dict[str, str]
    props: dict[str, np.ndarray] = field(default_factory=dict)
    marker_set: str = ""
    notes: list[str] = field(default_factory=list)


def is_marker_set(labels: Sequence[str]) -> bool:
    """True when ``labels`` hold an arm of :data:`MARKERS` (an elbow and a wrist marker)."""
    found = {parse_marker(lb)[1] for lb in labels}
    return bool(found & {"EL", "EM"}) and bool(found & {"RS", "US"})


def _body_owner(labels: Sequence[str]) -> str:
    """The prefix most of the recognised markers share (the subject's)."""
    counts: dict[str, int] = {}
    for lb in labels:
        owner, marker, _ = parse_marker(lb)
        if marker is not None:
            counts[owner] = counts.get(owner, 0) + 1
    return max(counts, key=lambda k: counts[k]) if counts else ""


def _mean(points: list[np.ndarray]) -> np.ndarray | None:
    return None if not points else np.mean(np.stack(points), axis=0)


def split_props(pos: np.ndarray, labels: Sequence[str]) -> tuple[np.ndarray, list[str], dict[str, np.ndarray]]:
    """(the body's markers (n_frames, k, 3), their labels, prop name -> (n_frames, 3) mean of its markers)."""
    owner = _body_owner(labels)
    keep = [i for i, lb in enumerate(labels) if lb.rpartition(":")[0] == owner]
    groups: dict[str, list[int]] = {}
    for i, lb in enumerate(labels):
        if i not in keep:
            groups.setdefault(lb.rpartition(":")[0], []).append(i)
    with np.errstate(invalid="ignore"):
        props = {name: np.nanmean(pos[:, idx, :], axis=1) if len(idx) > 1 else pos[:, idx[0], :].copy()
                 for name, idx in groups.items()}
    return pos[:, keep, :], [labels[i] for i in keep], props


def _by_marker(pos: np.ndarray, labels: Sequence[str]) -> dict[tuple[str, str], np.ndarray]:
    """(anatomical marker, side) -> (n_frames, 3) of the body's recognised markers (first label wins)."""
    out: dict[tuple[str, str], np.ndarray] = {}
    for i, lb in enumerate(labels):
        _, marker, side = parse_marker(lb)
        if marker is not None:
            out.setdefault((marker, side or ""), pos[:, i, :])
    return out


def _arm_side(m: dict[tuple[str, str], np.ndarray]) -> str:
    """Which arm unsided arm markers are on: "R", or "L" when the thorax markers place them on the left."""
    need = [("IJ", ""), ("C7", ""), ("EL", "")]
    if not all(k in m for k in need):
        return "R"
    up = (_mean([m[("IJ", "")], m[("C7", "")]]) - _mean([m[k] for k in (("PX", ""), ("T8", "")) if k in m])
          if any(k in m for k in (("PX", ""), ("T8", ""))) else np.array([[0.0, 0.0, 1.0]]))
    forward = m[("IJ", "")] - m[("C7", "")]
    left = np.cross(up, forward)
    side = np.nanmedian(np.einsum("ij,ij->i", m[("EL", "")] - m[("IJ", "")], left))
    return "L" if side > 0 else "R"


def _thorax_up(m: dict[tuple[str, str], np.ndarray], n: int) -> np.ndarray:
    """(n_frames, 3) unit long axis of the thorax (Wu et al. 2005), else the world's z."""
    top = [m[k] for k in (("IJ", ""), ("C7", "")) if k in m]
    low = [m[k] for k in (("PX", ""), ("T8", "")) if k in m]
    if len(top) == 2 and low:
        axis = _mean(top) - _mean(low)
        return axis / np.linalg.norm(axis, axis=1, keepdims=True)
    return np.tile([0.0, 0.0, 1.0], (n, 1))


def joint_centres(m: dict[tuple[str, str], np.ndarray], side: str, n: int) -> dict[str, np.ndarray]:
    """Landmark -> (n_frames, 3) joint centres of the arm of ``side`` and the trunk (module docstring)."""
    def get(marker: str, s: str) -> np.ndarray | None:
        return m.get((marker, s))

    out: dict[str, np.ndarray] = {}
    up = _thorax_up(m, n)
    wrist = _mean([p for p in (get("RS", side), get("US", side)) if p is not None])
    elbow = _mean([p for p in (get("EL", side), get("EM", side)) if p is not None])
    if wrist is not None:
        out["wrist"] = wrist
    if elbow is not None:
        out["elbow"] = elbow
    length = None  # |AC - EL| of the measured arm, also used for the other shoulder when it has no EL
    for s, key in ((side, "shoulder"), ("L" if side == "R" else "R", "lshoulder")):
        ac, el = get("AC", s), get("EL", s)
        if ac is None:
            continue
        if el is not None:
            length = np.linalg.norm(ac - el, axis=1, keepdims=True)
        out[key] = ac - GH_BELOW_ACROMION * length * up if length is not None else ac
    top = [p for p in (get("IJ", ""), get("C7", "")) if p is not None]
    if top:
        out["thorax"] = _mean(top)
    pelvis = [p for p in (get("ASIS", "R"), get("ASIS", "L"), get("PSIS", "R"), get("PSIS", "L")) if p is not None]
    if pelvis:
        out["pelvis"] = _mean(pelvis)
    return out


def _axes_points(m: dict[tuple[str, str], np.ndarray], centres: dict[str, np.ndarray], frame: int) -> dict:
    """One frame's landmarks for :func:`~humanpred.data.loaders.axes.detect_axes` (the thorax's lower markers
    stand in for a missing pelvis)."""
    pts = {k: v[frame] for k, v in centres.items()}
    low = [m[k][frame] for k in (("PX", ""), ("T8", "")) if k in m]
    if "pelvis" not in pts and low:
        pts["pelvis"] = np.mean(low, axis=0)
    for lm, key in (("rhip", ("ASIS", "R")), ("lhip", ("ASIS", "L"))):
        if key in m:
            pts[lm] = m[key][frame]
    return pts


def _first_full_frame(pos: np.ndarray) -> int:
    finite = np.all(np.isfinite(pos), axis=(1, 2))
    return int(np.argmax(finite)) if finite.any() else 0


def body_from_markers(path: Path, pos: np.ndarray, labels: Sequence[str],
                      axes_rot: np.ndarray | None) -> tuple[MarkerBody, np.ndarray, str]:
    """The body of a marker file: (MarkerBody, the file-to-world matrix used, how it was found).

    Args:
        pos: (n_frames, n_markers, 3) metres, file axes.
        labels: the n_markers labels.
        axes_rot: a given file-to-world matrix, or None to detect it from the body (else keep the file's axes).

    Raises:
        InputError: the arm markers are on the left arm.
    """
    body, names, props = split_props(pos, list(labels))
    m = _by_marker(body, names)
    unsided = any(s == "" for (mk, s) in m if mk not in MIDLINE)
    side = _arm_side(m) if unsided else ("R" if any(s == "R" for (mk, s) in m if mk in ("EL", "EM", "RS", "US"))
                                         else "L")
    if side == "L":
        arm = [lb for lb in names if parse_marker(lb)[1] in ("EL", "EM", "RS", "US")]
        raise InputError(f"{path}: the arm markers ({', '.join(arm)}) are on the LEFT arm; humanpred models the "
                         "right arm and does not mirror a left-arm recording: record or relabel the right arm")
    if unsided:  # unsided markers are the measured (right) arm
        m = {(mk, "R" if s == "" and mk not in MIDLINE else s): v for (mk, s), v in m.items()}
    n = body.shape[0]
    centres = joint_centres(m, "R", n)
    how = "axes given"
    if axes_rot is None:
        found = detect_axes(_axes_points(m, centres, _first_full_frame(body)),
                            (m[("IJ", "")][0], m[("C7", "")][0]) if ("IJ", "") in m and ("C7", "") in m else None)
        axes_rot, how = (found[0], f"{found[1]} (from the markers)") if found else \
            (np.eye(3), "the file's axes (z up; the markers do not show the axes)")
    rot = axes_rot.T
    centre_names = {lm: f"{lm}_centre" for lm in centres}
    landmarks = dict(centre_names)
    for lm, key in (("rhip", ("ASIS", "R")), ("lhip", ("ASIS", "L"))):
        if key in m:
            landmarks[lm] = next(lb for lb in names if parse_marker(lb)[1:] in ((key[0], key[1]), (key[0], "")))
    all_pos = np.concatenate([body, np.stack(list(centres.values()), axis=1)], axis=1) if centres else body
    marker_set = "Plug-in Gait" if any(parse_marker(lb)[1] and re.search(r"(elb|wra|wrb|sho)$", lb.lower())
                                       for lb in names) else "ISB upper limb"
    return MarkerBody(names=[*names, *centre_names.values()], positions=all_pos @ rot,
                      landmarks=landmarks, props={k: v @ rot for k, v in props.items()},
                      marker_set=marker_set), axes_rot, how


__all__ = ["GH_BELOW_ACROMION", "MARKERS", "MarkerBody", "body_from_markers", "is_marker_set", "joint_centres",
           "parse_marker", "split_props"]
