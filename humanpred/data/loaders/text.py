"""Joint positions as text: whitespace-separated (the ICL assembly data) or CSV with a header line.

Layouts:

* **No header** (default ``columns``: the ICL "Human_Assembly_Data" layout): 18 numbers a line,
  ``LWrist RWrist LElbow RElbow LShoulder RShoulder`` x y z each, metres, camera frame. Pass
  ``columns=[...]`` (joint names, 3 columns each) for another headerless layout.
* **Header**: a first line of column names separated by commas (or whitespace), three a joint,
  named ``<joint>_x``/``<joint>.x``/``<joint> x`` (any of x y z suffix styles), or bare joint names
  repeated three times. Lines starting with ``#`` are comments.

Axes (``axes``): ``"camera"`` — an optical camera frame (x right, y down, z depth away from the
camera, as OpenCV/RealSense/OpenPose use), mapped to the world (z up, x forward, y left) by
``world = (cam_z, -cam_x, -cam_y)``: a proper rotation that assumes a level camera; "forward" is
the camera's viewing direction. ``"world"`` — the file is already z up, x forward, y left.
``"auto"`` — found from the body (:func:`humanpred.data.loaders.axes.detect_axes`). A (3, 3) matrix maps
file coordinates to world ones. Default: ``"camera"`` for headerless files (the ICL data); for files with a
header, ``"auto"`` when the joints follow a Kinect scheme (Kinect v2 camera space is y up, Azure Kinect's is
y down: the body tells which), else ``"world"``.

Joint names follow a naming scheme (:mod:`humanpred.data.loaders.names`: Kinect v2, Azure Kinect, generic
RWrist/RElbow ...); ``landmarks`` puts a user's map over it. Units: ``units``, else the unit that makes the
arm a person's (:func:`~humanpred.data.loaders.bvh_names.detect_unit`, preferring metres, millimetres for
Azure Kinect, whose SDK writes them), else metres.

Missing values: ``nan`` tokens, and (``zero_is_missing=True``) joints given as exactly (0, 0, 0),
which is how OpenPose-based pipelines write an undetected joint (the ICL file
Task3/Human2/trial2 has RShoulder at 0 0 0 on every frame), become NaN; see
:func:`humanpred.data.fill_nan_gaps`.

The frame rate is not in such files: ``fps`` is required.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from humanpred._validation import check_positive
from humanpred.data.clip import Y_UP_TO_WORLD, Clip
from humanpred.data.loaders.axes import describe_matrix, detect_axes
from humanpred.data.loaders.bvh_names import detect_unit
from humanpred.data.loaders.landmark_map import LandmarkMap, apply_landmarks
from humanpred.data.loaders.names import ARM, naming_scheme
from humanpred.data.loaders.units import UNITS, Units, metres_per_unit
from humanpred.errors import InputError, ParseError

ICL_COLUMNS = ("LWrist", "RWrist", "LElbow", "RElbow", "LShoulder", "RShoulder")
CAMERA_TO_WORLD = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])

_SUFFIX_RE = re.compile(r"^(.*?)[\s._-]*([xyzXYZ])$")


def _is_number(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def _joints_from_header(path: Path, names: list[str], lineno: int) -> list[str]:
    if len(names) % 3:
        raise ParseError(path, f"header has {len(names)} columns; expected x y z for each joint", lineno)
    joints = []
    for k in range(0, len(names), 3):
        triple = names[k : k + 3]
        m = [_SUFFIX_RE.match(t) for t in triple]
        if all(m) and [g.group(2).lower() for g in m] == ["x", "y", "z"] and len({g.group(1) for g in m}) == 1:
            joints.append(m[0].group(1))
        elif len(set(triple)) == 1:
            joints.append(triple[0])
        else:
            raise ParseError(
                path, f"columns {triple} do not name one joint's x, y, z (use e.g. RWrist_x,RWrist_y,RWrist_z)", lineno
            )
    if len(set(joints)) != len(joints):
        raise ParseError(path, "header names a joint twice", lineno)
    return joints


def load_joint_text(
    path: str | os.PathLike[str],
    fps: float | None = None,
    columns: Sequence[str] | None = None,
    *,
    axes: str | np.ndarray | None = None,
    units: Units = None,
    landmarks: LandmarkMap = None,
    zero_is_missing: bool = True,
    name: str | None = None,
    actor: str | None = None,
) -> Clip:
    """Load joint positions from a text/CSV file (see the module docstring for layouts and axes).

    Args:
        path: the file.
        fps: frame rate in Hz; REQUIRED (such files do not store it).
        columns: joint names of a headerless file, three columns each (default: the ICL layout).
        axes: "camera", "world", "auto" or a (3, 3) matrix; default: see the module docstring.
        units: a unit name (``"mm"``, ...) or metres per file unit; default None: detected (module docstring).
        landmarks: landmark -> joint entries put over the naming scheme's (a dict, ``"wrist=RHand"`` or a file).
        zero_is_missing: a joint at exactly (0, 0, 0) is a dropout (NaN).
        name, actor: default the file stem, and for the ICL layout ``Human<k>`` from the path.

    Raises InputError without fps; ParseError (file, line) for an empty file, a non-numeric
    value or a line with the wrong number of columns.
    """
    scale = metres_per_unit(units)
    path = Path(path)
    if fps is None:
        raise InputError(
            f"{path}: the frame rate is not stored in text files; pass fps=... (Hz), "
            "or --fps on the command line (the ICL camera data runs at about 15-30 Hz)"
        )
    fps = check_positive("fps", fps, "Hz")
    if not path.is_file():
        raise ParseError(path, "no such file")
    joints, rows, has_header = _read_rows(path, columns)
    scheme, found = naming_scheme(joints)
    lms = apply_landmarks(joints, found, landmarks, path)
    data = np.array(rows, dtype=np.float64).reshape(len(rows), len(joints), 3)
    if zero_is_missing:
        data[np.all(data == 0.0, axis=2)] = np.nan
    scale, unit_how = (scale, "given") if scale is not None else _detect_units(data, joints, lms, scheme)
    data = data * scale
    rot, axes_how = _file_to_world(axes, has_header, scheme, data, joints, lms)
    data = data @ rot.T
    name, actor = _labels(path, name, actor)
    return Clip(
        positions=data,
        joint_names=joints,
        fps=fps,
        name=name,
        actor=actor,
        source=str(path),
        landmarks=lms,
        provenance={"format": "text", "scheme": scheme, "landmarks": dict(lms),
                    "landmarks_given": sorted(set(lms.items()) - set(found.items())),
                    "metres_per_unit": scale, "unit": unit_how, "axes": axes_how, "fps": float(fps)},
    )


def _detect_units(data: np.ndarray, joints: list[str], lms: dict[str, str], scheme: str) -> tuple[float, str]:
    """(metres per unit, how) from the median arm length over frames (module docstring); metres without one."""
    preferred = "mm" if scheme == "Azure Kinect" else "m"
    if all(a in lms for a in ARM):
        s, e, w = (data[:, joints.index(lms[a])] for a in ARM)
        lengths = np.linalg.norm(e - s, axis=1) + np.linalg.norm(w - e, axis=1)
        arm = float(np.median(lengths[np.isfinite(lengths)])) if np.isfinite(lengths).any() else float("nan")
        found = detect_unit(arm, preferred) if np.isfinite(arm) else None
        if found is not None:
            return found[1], f"{UNITS[found[0]][0]} (detected: a {arm * found[1]:.2f} m arm)"
    return UNITS[preferred][1], f"{UNITS[preferred][0]} (the default of {scheme} text files)"


def _read_rows(path: Path, columns: Sequence[str] | None) -> tuple[list[str], list[list[float]], bool]:
    """(joint names, rows of 3 x n_joints numbers, whether the file has a header line); ParseError naming the
    line of a non-numeric value or a wrong column count."""
    lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    rows: list[list[float]] = []
    joints: list[str] | None = list(columns) if columns is not None else None
    has_header = False
    delim: str | None = None
    for lineno, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if delim is None:
            delim = "," if "," in line else ""
        tokens = [t.strip() for t in (line.split(",") if delim == "," else line.split())]
        if not rows and not has_header and not all(_is_number(t) for t in tokens):
            if columns is not None:
                raise ParseError(path, f"non-numeric value in {line[:60]!r} (columns were given, so no header)", lineno)
            joints = _joints_from_header(path, tokens, lineno)
            has_header = True
            continue
        if joints is None:
            joints = list(ICL_COLUMNS)
        if len(tokens) != 3 * len(joints):
            raise ParseError(
                path, f"{len(tokens)} values; expected {3 * len(joints)} (x y z for {', '.join(joints)})", lineno
            )
        try:
            rows.append([float(t) for t in tokens])
        except ValueError:
            bad = next(t for t in tokens if not _is_number(t))
            raise ParseError(path, f"non-numeric value {bad!r}", lineno) from None
    if not rows or joints is None:
        raise ParseError(path, "no data rows (empty file?)", max(1, len(lines)))
    return joints, rows, has_header


def _file_to_world(axes: str | np.ndarray | None, has_header: bool, scheme: str, data: np.ndarray,
                   joints: list[str], lms: dict[str, str]) -> tuple[np.ndarray, str]:
    """(the (3, 3) file-to-world rotation of ``axes``, how it was found); see the module docstring."""
    if axes is None:
        axes = "camera" if not has_header else "auto" if scheme.startswith(("Kinect", "Azure")) else "world"
    if isinstance(axes, str):
        if axes == "camera":
            return CAMERA_TO_WORLD, f"{describe_matrix(CAMERA_TO_WORLD)} (axes=camera)"
        if axes == "world":
            return np.eye(3), f"{describe_matrix(np.eye(3))} (axes=world)"
        if axes == "auto":
            return _auto_axes(data, joints, lms, scheme)
        raise InputError(f"axes must be 'camera', 'world', 'auto' or a (3, 3) matrix, got {axes!r}")
    rot = np.asarray(axes, dtype=np.float64)
    if rot.shape != (3, 3):
        raise InputError(f"axes matrix must be (3, 3), got {rot.shape}")
    return rot, f"{describe_matrix(rot)} (axes=matrix)"


def _auto_axes(data: np.ndarray, joints: list[str], lms: dict[str, str], scheme: str) -> tuple[np.ndarray, str]:
    """The axes of the body's median pose; a Kinect foot in front of its ankle tells the handedness."""
    finite = np.all(np.isfinite(data), axis=(1, 2))
    pose = np.median(data[finite], axis=0) if finite.any() else data[0]  # frames with every joint seen
    points = {lm: pose[joints.index(j)] for lm, j in lms.items()}
    low = {j.lower().replace("_", ""): i for i, j in enumerate(joints)}
    front = (pose[low["footright"]], pose[low["ankleright"]]) if "footright" in low and "ankleright" in low else None
    found = detect_axes(points, front)
    if found is not None:
        return found[0], f"{found[1]} (from the body)"
    rot = CAMERA_TO_WORLD if scheme == "Azure Kinect" else Y_UP_TO_WORLD
    return rot, f"{describe_matrix(rot)} ({scheme} camera space; the body does not show the axes)"


def _labels(path: Path, name: str | None, actor: str | None) -> tuple[str, str]:
    """(name, actor) of the clip: given, else the ICL layout's ``Task<k>_Human<k>_<stem>`` and ``Human<k>``."""
    if actor is None:
        m = re.search(r"(Human\d+)", str(path))
        actor = m.group(1) if m else ""
    if name is None:
        parts = path.parts[-3:]
        name = "_".join(p for p in parts[:-1] if p.startswith(("Task", "Human"))) + ("_" if len(parts) > 1 else "")
        name = (name + path.stem) if name.strip("_") else path.stem
    return name, actor
