"""A file's up axis and handedness from the body it holds, so that the body stands in humanpred's world.

The world is z up, x forward, y left (right-handed, :mod:`humanpred.data.clip`). From landmarks of one
pose in file coordinates:

* up = thorax - pelvis (else the shoulders' midpoint - pelvis), snapped to the nearest signed file axis;
* left = left shoulder - right shoulder (else left hip - right hip), snapped likewise;
* forward = left x up (so that x = y x z). A file whose axes are left-handed (mirrored) shows it when a cue
  that points forward (toe - foot; sternum - C7) points backwards: forward is then flipped, and the
  file-to-world matrix has determinant -1, which maps the mirrored file onto the right-handed world.

Axes snap to the file's own axes, so a pose a few tens of degrees off (a turned body, bent arms) gives the
same answer as an upright T-pose; a pose whose up and left snap to one axis is refused (None).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

_AXIS_NAMES = ("x", "y", "z")


def _snap(v: np.ndarray) -> np.ndarray | None:
    """The signed unit file axis nearest ``v`` (3,), or None for a zero / non-finite vector."""
    if not np.all(np.isfinite(v)) or np.linalg.norm(v) < 1e-9:
        return None
    out = np.zeros(3)
    k = int(np.argmax(np.abs(v)))
    out[k] = np.sign(v[k])
    return out


def _axis_text(v: np.ndarray) -> str:
    k = int(np.argmax(np.abs(v)))
    return ("+" if v[k] > 0 else "-") + _AXIS_NAMES[k]


def _pick(points: Mapping[str, np.ndarray], *pairs: tuple[str, str]) -> np.ndarray | None:
    for a, b in pairs:
        if a in points and b in points:
            d = np.asarray(points[a], dtype=np.float64) - np.asarray(points[b], dtype=np.float64)
            if np.all(np.isfinite(d)) and np.linalg.norm(d) > 1e-9:
                return d
    return None


def detect_axes(points: Mapping[str, np.ndarray],
                front: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, str] | None:
    """(file-to-world (3, 3) matrix, a description such as ``"up +y, left +x, forward +z"``), or None.

    Args:
        points: landmark name (``pelvis``, ``thorax``, ``shoulder``, ``lshoulder``, ``rhip``, ``lhip``) ->
            (3,) position in file coordinates, of one pose (a rest pose, a first frame).
        front: (a point in front, a point behind it) of the same pose, e.g. (toe, foot): its difference
            points forward in a right-handed file; opposite, the file is mirrored.

    None when up or left cannot be found or they snap to the same axis.
    """
    pts = dict(points)
    if "shoulder" in pts and "lshoulder" in pts:
        pts["mid_shoulders"] = 0.5 * (np.asarray(pts["shoulder"]) + np.asarray(pts["lshoulder"]))
    up_vec = _pick(pts, ("thorax", "pelvis"), ("mid_shoulders", "pelvis"))
    up = None if up_vec is None else _snap(up_vec)
    left = _pick(pts, ("lshoulder", "shoulder"), ("lhip", "rhip"))
    left = None if left is None else _snap(left)
    if up is None or left is None or abs(float(up @ left)) > 0.5:
        return None
    forward = np.cross(left, up)
    mirrored = False
    if front is not None:
        cue = np.asarray(front[0], dtype=np.float64) - np.asarray(front[1], dtype=np.float64)
        if np.all(np.isfinite(cue)) and float(cue @ forward) < -1e-9:
            forward, mirrored = -forward, True
    rot = np.vstack([forward, left, up])  # rows: world x, y, z in file coordinates
    text = f"up {_axis_text(up)}, left {_axis_text(left)}, forward {_axis_text(forward)}"
    return rot, text + (" (left-handed file, mirrored into the world)" if mirrored else "")


#: ``up=`` / ``--up`` values -> the ``axes=`` of the BVH and C3D loaders
UP_CHOICES: dict[str, str] = {"auto": "auto", "y": "y_up", "z": "z_up"}


def axes_for_up(up: str | None) -> str:
    """The loaders' ``axes`` value for ``up`` (``"auto"``, ``"y"``, ``"z"``; None: ``"auto"``)."""
    from humanpred.errors import InputError

    key = "auto" if up is None else str(up).strip().lower()
    if key not in UP_CHOICES:
        raise InputError(f"up={up!r}: give one of {', '.join(UP_CHOICES)} (the file axis that points up; auto "
                         "detects it from the body)")
    return UP_CHOICES[key]


def describe_matrix(rot: np.ndarray) -> str:
    """``"up +y, left +x, forward +z"`` for a file-to-world matrix whose rows are signed file axes."""
    rot = np.asarray(rot, dtype=np.float64)
    return f"up {_axis_text(rot[2])}, left {_axis_text(rot[1])}, forward {_axis_text(rot[0])}"


__all__ = ["UP_CHOICES", "axes_for_up", "describe_matrix", "detect_axes"]
