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
A (3, 3) matrix maps file coordinates to world ones. Default: ``"camera"`` for headerless files
(the ICL data), ``"world"`` for files with a header.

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
from humanpred.data.clip import Clip
from humanpred.data.loaders.units import Units, metres_per_unit
from humanpred.errors import InputError, ParseError

ICL_COLUMNS = ("LWrist", "RWrist", "LElbow", "RElbow", "LShoulder", "RShoulder")
CAMERA_TO_WORLD = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])

# normalised joint name -> canonical landmark
_LANDMARK_ALIASES = {
    "rwrist": "wrist",
    "rightwrist": "wrist",
    "relbow": "elbow",
    "rightelbow": "elbow",
    "rshoulder": "shoulder",
    "rightshoulder": "shoulder",
    "lshoulder": "lshoulder",
    "leftshoulder": "lshoulder",
    "pelvis": "pelvis",
    "root": "pelvis",
    "hips": "pelvis",
    "midhip": "pelvis",
    "thorax": "thorax",
    "neck": "thorax",
    "lhip": "lhip",
    "lefthip": "lhip",
    "rhip": "rhip",
    "righthip": "rhip",
}
_SUFFIX_RE = re.compile(r"^(.*?)[\s._-]*([xyzXYZ])$")


def guess_landmarks(joint_names: Sequence[str]) -> dict[str, str]:
    """Canonical landmarks for common joint names (RWrist, right_elbow, Neck, ...)."""
    out: dict[str, str] = {}
    for j in joint_names:
        key = re.sub(r"[^a-z]", "", j.lower())
        canon = _LANDMARK_ALIASES.get(key)
        if canon and canon not in out:
            out[canon] = j
    return out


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
    zero_is_missing: bool = True,
    name: str | None = None,
    actor: str | None = None,
) -> Clip:
    """Load joint positions from a text/CSV file (see the module docstring for layouts and axes).

    Args:
        path: the file.
        fps: frame rate in Hz; REQUIRED (such files do not store it).
        columns: joint names of a headerless file, three columns each (default: the ICL layout).
        axes: "camera", "world" or a (3, 3) matrix; default "camera" without a header, else "world".
        units: a unit name (``"mm"``, ...) or metres per file unit; default None: metres (text files do not
            state their unit).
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
    data = np.array(rows, dtype=np.float64).reshape(len(rows), len(joints), 3) * (1.0 if scale is None else scale)
    if zero_is_missing:
        data[np.all(data == 0.0, axis=2)] = np.nan
    data = data @ _file_to_world(axes, has_header).T
    name, actor = _labels(path, name, actor)
    return Clip(
        positions=data,
        joint_names=joints,
        fps=fps,
        name=name,
        actor=actor,
        source=str(path),
        landmarks=guess_landmarks(joints),
    )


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


def _file_to_world(axes: str | np.ndarray | None, has_header: bool) -> np.ndarray:
    """The (3, 3) file-to-world rotation of ``axes`` (default: "world" with a header, else "camera")."""
    if axes is None:
        axes = "world" if has_header else "camera"
    if isinstance(axes, str):
        if axes == "camera":
            return CAMERA_TO_WORLD
        if axes == "world":
            return np.eye(3)
        raise InputError(f"axes must be 'camera', 'world' or a (3, 3) matrix, got {axes!r}")
    rot = np.asarray(axes, dtype=np.float64)
    if rot.shape != (3, 3):
        raise InputError(f"axes matrix must be (3, 3), got {rot.shape}")
    return rot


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
