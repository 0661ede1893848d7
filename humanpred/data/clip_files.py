"""Clips from a file or a folder of any supported format: :func:`load_clips` picks the loader by suffix."""

from __future__ import annotations

import os
from pathlib import Path

from humanpred.data.clip import Clip
from humanpred.data.loaders.axes import axes_for_up
from humanpred.data.loaders.landmark_map import LandmarkMap, parse_landmarks
from humanpred.data.loaders.units import Units, metres_per_unit, units_reported_once
from humanpred.errors import InputError, ParseError

_FILE_SUFFIXES = (".amc", ".bvh", ".c3d", ".hdf5", ".h5", ".txt", ".csv")
_KIND_PRIORITY = ((".amc",), (".bvh",), (".c3d",), (".hdf5", ".h5"), (".txt", ".csv"))
_NOT_MOTION = ("README", "MANIFEST", "LICENSE", "LICENCE", "CLIPS_SUMMARY")


def _asf_for(amc: Path, asf_files: list[Path]) -> Path:
    """The skeleton of ``amc`` among ``asf_files``: the only one, the actor's (HDM05), or the subject's (CMU)."""
    from humanpred.data.loaders.asf_amc import actor_from_name

    if len(asf_files) == 1:
        return asf_files[0]
    actor = actor_from_name(amc.stem)
    for a in asf_files:
        if actor and (a.stem.lower() == f"hdm_{actor}" or a.stem.lower() == actor):
            return a
    for a in asf_files:  # CMU: 01.asf beside 01_01.amc
        if amc.stem.split("_")[0] == a.stem:
            return a
    raise ParseError(amc, f"no ASF skeleton found for this AMC among {[a.name for a in asf_files]}")


def load_clips(path: str | os.PathLike[str], fps: float | None = None, *, units: Units = None,
               landmarks: LandmarkMap = None, up: str | None = None) -> list[Clip]:
    """All clips at ``path``.

    ``path`` may be: an HDM05-style folder (``asf/*.asf`` plus AMC files in subfolders, or ASF and
    AMC files side by side, or one class folder whose skeletons sit in ``../asf``); a single ``.amc``
    (its ASF is looked up beside it or in ``../asf``), ``.bvh``, ``.c3d``, ``.hdf5`` (humoro layout),
    ``.txt`` / ``.csv`` (joint positions; ``fps`` required) file; or a folder of such files (searched
    recursively, sorted by path). A folder gives one kind of file, the first present in the order amc,
    bvh, c3d, hdf5, txt/csv, and README/MANIFEST/LICENSE files are ignored.
    ``fps`` overrides the frame rate of sources that store one; ``units`` (a unit name or metres per file
    unit, :mod:`humanpred.data.loaders.units`) overrides every file's detected length unit, and a detected
    unit is reported once for the whole source; ``landmarks`` (:mod:`humanpred.data.loaders.landmark_map`)
    is put over every file's naming scheme; ``up`` (``auto``, ``y``, ``z``) gives the up axis of BVH and C3D
    files (default: detected from the body).
    """
    metres_per_unit(units)  # bad values fail before any file is read
    opts = {"units": units, "landmarks": parse_landmarks(landmarks), "axes": axes_for_up(up)}
    with units_reported_once(path):
        return _load_source(Path(path), fps, opts)


def _load_source(path: Path, fps: float | None, opts: dict) -> list[Clip]:
    """The clips of a file or folder (see load_clips)."""
    if not path.exists():
        raise InputError(f"{path}: no such file or folder")
    if path.is_file():
        return _load_file(path, fps, opts, asf_files=None)
    # ASF skeletons inside the folder; with none there, each AMC looks beside itself and in ../asf
    # (the HDM05 layout <root>/asf/*.asf + <root>/<class>/*.amc, loaded by class folder)
    asf_files: list[Path] | None = sorted(path.rglob("*.asf")) or None
    files = sorted(p for p in path.rglob("*") if p.is_file() and p.suffix.lower() in _FILE_SUFFIXES)
    # humoro's segment files are read with their mocap file
    files = [p for p in files if not (p.suffix.lower() in (".hdf5", ".h5") and p.stem.startswith("segment"))]
    files = [p for p in files if not p.stem.upper().startswith(_NOT_MOTION)]
    # one kind per folder: the first of _FILE_SUFFIXES present (an HDM05 folder's .csv/.txt are notes)
    for kind in _KIND_PRIORITY:
        chosen = [p for p in files if p.suffix.lower() in kind]
        if chosen:
            files = chosen
            break
    if not files:
        raise InputError(f"{path}: no motion files ({', '.join(_FILE_SUFFIXES)}) found")
    clips: list[Clip] = []
    for f in files:
        clips.extend(_load_file(f, fps, opts, asf_files=asf_files))
    return clips


def _load_file(path: Path, fps: float | None, opts: dict, asf_files: list[Path] | None) -> list[Clip]:
    """The clips of one file, by its suffix (humoro's layout at 120 Hz unless ``fps`` says otherwise)."""
    suffix = path.suffix.lower()
    units, landmarks, axes = opts["units"], opts["landmarks"], opts["axes"]
    if suffix == ".amc":
        from humanpred.data.loaders.asf_amc import load_asf_amc

        if not asf_files:
            asf_files = sorted(path.parent.glob("*.asf")) or sorted((path.parent.parent / "asf").glob("*.asf"))
        if not asf_files:
            raise ParseError(path, "no ASF skeleton beside this AMC file (or in ../asf)")
        return [load_asf_amc(_asf_for(path, asf_files), path, fps=fps, units=units, landmarks=landmarks)]
    if suffix == ".bvh":
        from humanpred.data.loaders.bvh import load_bvh

        return [load_bvh(path, fps=fps, units=units, landmarks=landmarks, axes=axes)]
    if suffix == ".c3d":
        from humanpred.data.loaders.c3d import load_c3d

        clip = load_c3d(path, units=units, landmarks=landmarks, axes=axes)
        if fps is not None:
            clip.fps = float(fps)
        return [clip]
    if suffix in (".hdf5", ".h5"):
        from humanpred.data.loaders.humoro import load_humoro_hdf5

        return [load_humoro_hdf5(path, fps=fps or 120.0, landmarks=landmarks)]
    if suffix in (".txt", ".csv"):
        from humanpred.data.loaders.text import load_joint_text

        return [load_joint_text(path, fps=fps, units=units, landmarks=landmarks)]
    raise InputError(f"{path}: unsupported file type {suffix!r}; supported: {', '.join(_FILE_SUFFIXES)}")


__all__ = ["load_clips"]
