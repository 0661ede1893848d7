"""The paper authors' HDF5 layout (``mocap.hdf5`` + ``segment.hdf5``), as read by their tool humoro.

Layout, established from the public humoro code (github.com/PhilippJKratzer/humoro:
``humoro/trajectory.py`` ``Trajectory.storeTrajHDF5/loadTrajHDF5``, ``humoro/segment_manager.py``
``SegmentManager``, and ``examples/play_reaching.py``, which loads
``datasets/upper-body/mocap.hdf5`` and ``segment.hdf5`` for the Humanoids 2018 paper):

* ``mocap.hdf5``: dataset ``"data"``, float, (n_frames, n_dims): per frame the *joint values* of
  humoro's human URDF (``human_upper_body.urdf``: joints such as ``baseTransX``, ``baseRotZ``,
  ``rShoulderRotX``, ``rElbowRotY``; radians / metres). Attributes on the dataset:
  ``"description"`` (n_dims joint names, the column order), ``"startframe"`` (int), and
  optionally ``"keys_fixed"`` / ``"values_fixed"`` (joints held constant, e.g. segment lengths).
* ``segment.hdf5``: dataset ``"segments"``, a 1-D compound array with fields ``start`` (int64),
  ``end`` (int64), ``label`` (bytes, ``S32``), optionally an attribute ``"labels"``. A segment is
  ``data[start:end]`` (end exclusive, as ``Trajectory.subTraj``); the reaching labels used in
  ``play_reaching.py`` are ``"reaching"``, ``"reachingL"``, ``"reachingR"``.
* Frame rate: not stored; humoro's player and the paper use 120 Hz (default ``fps=120``).

How sure: high for the field names, shapes, dtypes and the segment semantics (read directly in
the code that writes and reads them); medium that the released upper-body files have nothing
else in them (the files themselves, on Dropbox, were not available here). The data are joint
values, not positions, so a Clip from this layout has ``channels`` but no joint positions unless
``urdf_path`` (humoro's URDF) is given, in which case joint origins are computed by Pinocchio FK.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from humanpred._validation import nonfinite_problem
from humanpred.data.clip import Clip
from humanpred.data.loaders.isolated import run_isolated
from humanpred.data.loaders.landmark_map import LandmarkMap, apply_landmarks
from humanpred.errors import MissingDependencyError, ParseError

REACHING_LABELS = ("reaching", "reachingR", "reachingL")
SEGMENT_DTYPE = np.dtype([("start", np.int64), ("end", np.int64), ("label", "S32")])
# humoro URDF joint (origin) -> canonical landmark; a best guess from the joint names
HUMORO_LANDMARKS = {
    "pelvis": "baseRotX",
    "thorax": "neckRotX",
    "shoulder": "rShoulderRotX",
    "elbow": "rElbowRotX",
    "wrist": "rWristRotX",
    "lshoulder": "lShoulderRotX",
}


def _text(v) -> str:
    return v.decode("utf-8", errors="replace") if isinstance(v, bytes | np.bytes_) else str(v)


MAX_VALUES = 200_000_000  # refuse a 'data' larger than this (1.6 GB as float64) before reading it
_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def _check_signature(path: Path) -> None:
    """Refuse a file without the HDF5 signature (at offset 0, 512, 1024, ...) before libhdf5 reads it."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
            offset = 512
            while head != _HDF5_SIGNATURE and offset <= min(path.stat().st_size, 1 << 20):
                fh.seek(offset)
                head = fh.read(8)
                offset *= 2
    except OSError as exc:
        raise ParseError(path, f"cannot read the file ({exc})") from None
    if head != _HDF5_SIGNATURE:
        raise ParseError(path, "not an HDF5 file (no HDF5 signature); humoro's layout is mocap.hdf5")


def _h5py():
    try:
        import h5py
    except ImportError:  # pragma: no cover - h5py is a core dependency
        raise MissingDependencyError("the humoro HDF5 loader needs h5py: pip install h5py") from None
    return h5py


def read_segments(path: str | os.PathLike[str]) -> list[tuple[str, int, int]]:
    """(label, start, stop) of a humoro ``segment.hdf5`` (stop exclusive)."""
    h5py = _h5py()
    path = Path(path)
    _check_signature(path)
    try:
        with h5py.File(path, "r") as f:
            if "segments" not in f:
                raise ParseError(path, f"no 'segments' dataset (has: {', '.join(f.keys()) or 'nothing'})")
            seg = f["segments"]
            if not isinstance(seg, h5py.Dataset) or seg.ndim != 1 or seg.size > MAX_VALUES:
                raise ParseError(path, "'segments' must be a 1-D dataset of (start, end, label) rows")
            seg = seg[()]
    except ParseError:
        raise
    except OSError as exc:
        raise ParseError(path, f"not a readable HDF5 file ({exc})") from None
    except (ValueError, TypeError, KeyError, RuntimeError) as exc:
        raise ParseError(path, f"unreadable 'segments' ({type(exc).__name__}: {exc})") from None
    names = seg.dtype.names or ()
    if not {"start", "end", "label"} <= set(names):
        raise ParseError(path, f"'segments' needs fields start, end, label; has {names}")
    out = []
    for k, row in enumerate(seg):
        try:
            a, b = int(row["start"]), int(row["end"])
        except (ValueError, TypeError, OverflowError):
            raise ParseError(path, f"segment {k}: start/end are not integers") from None
        if b < a:
            raise ParseError(path, f"segment {k} ends ({b}) before it starts ({a})")
        out.append((_text(row["label"]), a, b))
    return out


def write_humoro_hdf5(
    path: str | os.PathLike[str],
    data: np.ndarray,
    description: list[str],
    *,
    startframe: int = 0,
    fixed: dict[str, float] | None = None,
    segments: list[tuple[str, int, int]] | None = None,
    segment_path: str | os.PathLike[str] | None = None,
) -> None:
    """Write the humoro layout (for tests and conversions): ``path`` and optionally ``segment_path``."""
    h5py = _h5py()
    with h5py.File(path, "w") as f:
        d = f.create_dataset("data", data=np.asarray(data, dtype=np.float64))
        d.attrs["description"] = [s.encode() for s in description]
        d.attrs["startframe"] = int(startframe)
        if fixed:
            d.attrs["keys_fixed"] = [k.encode() for k in fixed]
            d.attrs["values_fixed"] = np.array(list(fixed.values()), dtype=np.float64)
    if segments is not None:
        if segment_path is None:
            raise ValueError("segments given without segment_path")
        arr = np.array([(a, b, lbl.encode()) for lbl, a, b in segments], dtype=SEGMENT_DTYPE)
        with h5py.File(segment_path, "w") as f:
            s = f.create_dataset("segments", data=arr, maxshape=(None,), chunks=True)
            s.attrs["labels"] = sorted({lbl for lbl, _, _ in segments})


def _read_mocap(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    """The 'data' array and its attributes (run in a child by run_isolated: libhdf5 may loop on damage)."""
    h5py = _h5py()
    try:
        with h5py.File(path, "r") as f:
            if "data" not in f:
                raise ParseError(
                    path, f"no 'data' dataset (has: {', '.join(f.keys()) or 'nothing'}); not humoro's layout"
                )
            dset = f["data"]
            if not isinstance(dset, h5py.Dataset):
                raise ParseError(path, "'data' is a group, not a dataset; not humoro's layout")
            if dset.dtype.kind not in "biuf" or dset.dtype.fields is not None:
                raise ParseError(path, f"'data' holds {dset.dtype} values; humoro's layout has numbers (joint "
                                 "values, float)")
            if dset.ndim != 2 or dset.size > MAX_VALUES:
                raise ParseError(path, f"'data' has shape {dset.shape}; expected (n_frames, n_dims) with at most "
                                 f"{MAX_VALUES:,} values")
            data = np.asarray(dset[()], dtype=np.float64)
            if "description" not in dset.attrs:
                raise ParseError(path, "'data' has no 'description' attribute (the joint names)")
            desc = [_text(x) for x in np.atleast_1d(dset.attrs["description"])]
            startframe = int(dset.attrs.get("startframe", 0))
            fixed = {}
            if "keys_fixed" in dset.attrs:
                keys = [_text(x) for x in np.atleast_1d(dset.attrs["keys_fixed"])]
                vals = np.atleast_1d(dset.attrs["values_fixed"]).astype(np.float64)
                fixed = dict(zip(keys, vals.tolist(), strict=True))
    except ParseError:
        raise
    except OSError as exc:
        raise ParseError(path, f"not a readable HDF5 file ({exc})") from None
    except (ValueError, TypeError, KeyError, OverflowError, UnicodeDecodeError, RuntimeError) as exc:
        raise ParseError(path, f"humoro layout with bad values ({type(exc).__name__}: {exc})") from None
    return {"data": data}, {"desc": desc, "startframe": startframe, "fixed": fixed}


def load_humoro_hdf5(
    path: str | os.PathLike[str],
    segment_path: str | os.PathLike[str] | None = None,
    *,
    fps: float = 120.0,
    urdf_path: str | os.PathLike[str] | None = None,
    landmarks: LandmarkMap = None,
    actor: str = "",
    read_timeout_s: float = 120.0,
) -> Clip:
    """Load a humoro ``mocap.hdf5`` (and its ``segment.hdf5``) as one Clip.

    Args:
        path: the mocap file.
        segment_path: the segment file; default ``segment.hdf5`` beside ``path`` if it exists.
        fps: frame rate in Hz (not stored in the files; humoro uses 120).
        urdf_path: humoro's human URDF; with it, ``positions`` are the joint origins (Pinocchio
            FK, named by joint) and ``landmarks`` are guessed (HUMORO_LANDMARKS). Without it the
            clip has no positions (n_joints = 0), only ``channels`` (the joint values).
        landmarks: landmark -> URDF joint entries put over the guessed ones (a dict, ``"wrist=..."`` or a
            file, :mod:`~humanpred.data.loaders.landmark_map`); needs ``urdf_path``.

    The file is read in a forked child stopped after ``read_timeout_s`` seconds (a damaged file can make
    libhdf5 loop: :mod:`humanpred.data.loaders.isolated`).
    The clip's ``segments`` are the labelled ranges; use the ``"reaching*"`` ones as reaches.
    """
    _h5py()  # MissingDependencyError here, not in the child
    path = Path(path)
    if not path.is_file():
        raise ParseError(path, "no such file")
    _check_signature(path)
    arrays, meta = run_isolated(_read_mocap, path, read_timeout_s)
    data, desc, startframe, fixed = arrays["data"], meta["desc"], meta["startframe"], meta["fixed"]
    problem = nonfinite_problem("'data'", data)
    if problem is not None:
        raise ParseError(path, f"{problem}: the file is damaged or was not written by humoro")
    if data.ndim != 2 or data.shape[1] != len(desc):
        raise ParseError(path, f"'data' has shape {data.shape} but 'description' names {len(desc)} columns")
    if segment_path is None:
        cand = path.with_name("segment.hdf5")
        segment_path = cand if cand.is_file() else None
    segments = read_segments(segment_path) if segment_path is not None else []
    n = data.shape[0]
    positions = np.zeros((n, 0, 3))
    names: list[str] = []
    found: dict[str, str] = {}
    if urdf_path is not None:
        positions, names = _urdf_joint_origins(urdf_path, data, desc, fixed)
        found = {k: v for k, v in HUMORO_LANDMARKS.items() if v in names}
    lms = apply_landmarks(names, found, landmarks, path)
    return Clip(
        positions=positions,
        joint_names=names,
        fps=fps,
        name=path.stem,
        actor=actor,
        source=str(path),
        channels=data,
        channel_names=desc,
        landmarks=lms,
        segments=[(lbl, a, min(b, n)) for lbl, a, b in segments if a < n],
        start_frame=startframe,
    )


def _urdf_joint_origins(urdf_path, data: np.ndarray, desc: list[str], fixed: dict[str, float]):
    """World positions (n, n_joints, 3) of every 1-dof joint origin of the URDF, by Pinocchio FK."""
    try:
        import pinocchio as pin
    except ImportError:
        raise MissingDependencyError("FK of a humoro URDF needs pinocchio: pip install pin") from None
    model = pin.buildModelFromUrdf(str(urdf_path))
    pdata = model.createData()
    names = [model.names[i] for i in range(1, model.njoints)]
    col_of = {}
    for i in range(1, model.njoints):
        if model.nqs[i] == 1:
            col_of[i] = model.idx_qs[i]
    q0 = pin.neutral(model)
    for k, v in fixed.items():
        if model.existJointName(k):
            q0[model.idx_qs[model.getJointId(k)]] = v
    cols = [(model.idx_qs[model.getJointId(d)], c) for c, d in enumerate(desc) if model.existJointName(d)]
    out = np.empty((data.shape[0], len(names), 3))
    for t in range(data.shape[0]):
        q = q0.copy()
        for qi, c in cols:
            q[qi] = data[t, c]
        pin.forwardKinematics(model, pdata, q)
        for j in range(1, model.njoints):
            out[t, j - 1] = pdata.oMi[j].translation
    return out, names
