"""C3D marker files through ezc3d (the optional extra ``humanpred[c3d]``).

A C3D file holds marker positions, not joint centres: the Clip's joints are the markers (named by
``POINT:LABELS``). Files labelled with the Vicon Plug-in Gait or an ISB upper-limb marker set get joint
centres computed from the markers (:mod:`humanpred.data.loaders.markers`: ``<landmark>_centre`` joints),
and markers of other subjects (props: ``Box:Corner1``) go to ``Clip.props``. Otherwise the labels follow a
skeleton naming scheme (:mod:`humanpred.data.loaders.names`). ``landmarks`` (landmark -> label) puts a
user's map over either; ``virtual`` adds joints that average markers (e.g. the two wrist markers).

Units: from ``POINT:UNITS`` ("mm" -> 0.001, "cm" -> 0.01, "m" -> 1), C3D's default millimetres
when empty; override with ``units`` (:mod:`humanpred.data.loaders.units`). Axes: ``"auto"`` (default)
finds up and the handedness from a marker set's body (:func:`humanpred.data.loaders.axes.detect_axes`) and
otherwise keeps the file's axes (most labs record Z up); ``"z_up"`` keeps the file's axes as the world (z up;
x, y as the lab defined them), ``"y_up"`` maps Y-up files by ``world = (z, x, y)``, or pass a (3, 3) matrix.
Missing markers (ezc3d gives NaN) stay NaN: use :func:`humanpred.data.fill_nan_gaps`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from humanpred.data.clip import Clip, axes_rotation
from humanpred.data.loaders.axes import describe_matrix
from humanpred.data.loaders.isolated import run_isolated
from humanpred.data.loaders.landmark_map import LandmarkMap, apply_landmarks
from humanpred.data.loaders.markers import body_from_markers, is_marker_set
from humanpred.data.loaders.names import naming_scheme
from humanpred.data.loaders.units import CLI_OPTION, UNITS, Units, metres_per_unit
from humanpred.errors import MissingDependencyError, ParseError

#: POINT:UNITS spellings -> metres per unit
_POINT_UNITS = {"mm": 0.001, "cm": 0.01, "m": 1.0, "dm": 0.1, "in": UNITS["inch"][1]}


def _read_c3d(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """ezc3d's read (in a child, by run_isolated): {"points": (4, n_markers, n_frames)}, labels, rate, unit."""
    import ezc3d

    try:
        c = ezc3d.c3d(str(path))
        pt = c["parameters"]["POINT"]
        labels = [str(s).strip() for s in pt["LABELS"]["value"]]
        pts = np.asarray(c["data"]["points"], dtype=np.float64)
        rate = float(np.atleast_1d(pt["RATE"]["value"])[0])
        units = pt.get("UNITS", {}).get("value", [])
    except Exception as exc:  # noqa: BLE001 - ezc3d raises plain RuntimeError/IOError, a damaged file KeyError
        raise ParseError(path, f"not a readable C3D file ({type(exc).__name__}: {exc})") from None
    unit = str(units[0]).strip().lower() if len(units) else "mm"
    return {"points": pts}, {"labels": labels, "rate": rate, "unit": unit}


def load_c3d(
    path: str | os.PathLike[str],
    *,
    units: Units = None,
    axes: str | np.ndarray = "auto",
    landmarks: LandmarkMap = None,
    virtual: dict[str, list[str]] | None = None,
    name: str | None = None,
    actor: str = "",
    read_timeout_s: float = 120.0,
) -> Clip:
    """Load the markers of a C3D file as a Clip (see module docstring for units and axes).

    Args:
        units: a unit name (``"mm"``, ...) or metres per file unit; default None: ``POINT:UNITS``.
        virtual: new joints as the mean of markers, e.g. ``{"RWrist": ["RWRA", "RWRB"]}``.
        landmarks: landmark -> joint/marker name entries put over the detected ones (a dict,
            ``"wrist=RWRA"`` or a file, :mod:`~humanpred.data.loaders.landmark_map`).
        read_timeout_s: ezc3d reads the file in a forked child stopped after this many seconds (damaged
            files made it loop or crash, benchmarks/fuzz.py); either is a ParseError.
    """
    try:
        import ezc3d  # noqa: F401 - checked here; read in a child by _read_c3d
    except ImportError:
        raise MissingDependencyError("load_c3d needs ezc3d: pip install 'humanpred[c3d]'") from None
    scale = metres_per_unit(units)
    path = Path(path)
    if not path.is_file():
        raise ParseError(path, "no such file")
    with open(path, "rb") as fh:
        head = fh.read(2)
    if len(head) < 2 or head[1] != 0x50:  # C3D header word 1: parameter block, then the key 0x50
        raise ParseError(path, "not a C3D file (its second byte is not the C3D key 0x50)")
    arrays, meta = run_isolated(_read_c3d, path, read_timeout_s, library="ezc3d", kind="C3D")
    pts, labels, rate = arrays["points"], meta["labels"], meta["rate"]
    if pts.ndim != 3 or pts.shape[1] != len(labels):
        raise ParseError(path, f"points of shape {pts.shape} for {len(labels)} labels")
    if pts.shape[2] == 0 or not labels:
        raise ParseError(path, "no markers or no frames")
    if not rate > 0:
        raise ParseError(path, f"POINT:RATE must be positive, got {rate}")
    unit_how = "given"
    if scale is None:
        unit = meta["unit"]
        if unit not in _POINT_UNITS:
            raise ParseError(path, f"unknown POINT:UNITS {unit!r}; pass units= ({CLI_OPTION} on the command "
                             "line): a unit name or metres per unit")
        scale, unit_how = _POINT_UNITS[unit], f"{unit} (POINT:UNITS)"
    pos = np.transpose(pts[:3], (2, 1, 0)) * scale  # (n_frames, n_markers, 3)
    names = list(labels)
    if virtual:
        pos, names = _with_virtual_joints(path, pos, names, virtual)
    given_rot = None if isinstance(axes, str) and axes == "auto" else axes_rotation(axes, path)
    props: dict[str, np.ndarray] = {}
    if is_marker_set(names):
        body, _, axes_how = body_from_markers(path, pos, names, given_rot)
        pos, names, found, props, scheme = body.positions, body.names, body.landmarks, body.props, body.marker_set
    else:
        rot = np.eye(3) if given_rot is None else given_rot
        pos, axes_how = pos @ rot.T, describe_matrix(rot) + (" (the file's axes)" if given_rot is None else "")
        scheme, found = naming_scheme(names)
    lms = apply_landmarks(names, found, landmarks, path)
    return Clip(
        positions=pos,
        joint_names=names,
        fps=rate,
        name=name or path.stem,
        actor=actor,
        source=str(path),
        landmarks=lms,
        props=props,
        provenance={"format": "C3D", "scheme": scheme, "landmarks": dict(lms),
                    "landmarks_given": sorted(set(lms.items()) - set(found.items())), "metres_per_unit": scale,
                    "unit": unit_how, "axes": axes_how, "fps": rate, "props": sorted(props)},
    )


def _with_virtual_joints(path: Path, pos: np.ndarray, labels: list[str],
                         virtual: dict[str, list[str]]) -> tuple[np.ndarray, list[str]]:
    """``pos`` (n_frames, n_markers, 3) and ``labels`` with one more joint per entry of ``virtual``: the mean
    of its markers; ParseError naming a marker that is not in the file."""
    names, extra = list(labels), []
    for vname, members in virtual.items():
        missing = [m for m in members if m not in labels]
        if missing:
            raise ParseError(path, f"virtual joint {vname!r}: no markers {missing}; markers are {labels}")
        extra.append(pos[:, [labels.index(m) for m in members], :].mean(axis=1))
        names.append(vname)
    return np.concatenate([pos, np.stack(extra, axis=1)], axis=1), names


def write_c3d(path: str | os.PathLike[str], positions: np.ndarray, labels: list[str], fps: float) -> Path:
    """Write markers as a C3D file (millimetres, ``POINT:UNITS`` "mm") through ezc3d: fixtures and fuzz seeds.

    Args:
        positions: (n_frames, n_markers, 3) marker positions in metres.
        labels: n_markers marker names (``POINT:LABELS``).
        fps: frames per second (``POINT:RATE``).
    """
    try:
        import ezc3d
    except ImportError:
        raise MissingDependencyError("write_c3d needs ezc3d: pip install 'humanpred[c3d]'") from None
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[1] != len(labels):
        raise ValueError(f"positions of shape {pos.shape} for {len(labels)} labels; expected (n_frames, n, 3)")
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [float(fps)]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    pts = np.ones((4, pos.shape[1], pos.shape[0]))
    pts[:3] = np.transpose(pos, (2, 1, 0)) * 1000.0
    c["data"]["points"] = pts
    path = Path(path)
    c.write(str(path))
    return path
