"""Clips from any supported source, and datasets in the paper's representations built from them.

``load_clips(path)`` dispatches on what ``path`` is (see its docstring). ``build_dataset`` turns
clips into a :class:`~humanpred.data.dataset.Dataset`:

* one trajectory per reach (onset to reach end, ``margin_frames`` either side; the first reach of
  each clip by default) or, with ``reaches=False``, per clip; clips from humoro's layout use their
  labelled ``"reaching*"`` segments instead of the speed-based segmentation;
* NaN gaps of the landmarks needed are interpolated up to ``max_gap_frames`` and the clip split at
  longer ones (:func:`~humanpred.data.gaps.fill_nan_gaps`), so every trajectory is finite;
* each trajectory is expressed in its **reach frame**: origin at the pelvis at the trajectory's
  first frame, z up, x forward as the pelvis faces, y left. The heading is horizontal:
  ``left = lhip - rhip`` projected on the ground, ``forward = left x z_up``. Clips without a pelvis
  (camera data such as ICL: shoulders, elbows, wrists only) use the midpoint of the two shoulders
  as the origin and ``lshoulder - shoulder`` as the left direction; with neither pair, the clip's
  world axes are kept and the right shoulder (or the wrist) is the origin.

Representations: ``"wrist"`` (3: wrist_x/y/z), ``"arm"`` (9: shoulder, elbow, wrist xyz),
``"joint_angles"`` (17: the IK fit of :class:`humanpred.kinematics.HumanModel` to pelvis, thorax,
shoulder, elbow and wrist, one fit per trajectory; the residual per joint is in ``meta``).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from humanpred.data.clip import Clip, motion_class_from_name, source_class
from humanpred.data.clip_files import load_clips
from humanpred.data.dataset import Dataset
from humanpred.data.gaps import DEFAULT_MAX_GAP_FRAMES, fill_nan_gaps
from humanpred.data.loaders.landmark_map import LandmarkMap, parse_landmarks, require_landmarks
from humanpred.data.loaders.units import Units
from humanpred.data.rates import format_rate, same_rate
from humanpred.data.segmentation import Reach, segment_reaches
from humanpred.errors import InputError, UnknownNameError
from humanpred.representation import MOCAP_REPRESENTATIONS, Representation, get_representation

HDM05_TEST_ACTORS = ["mm", "tr"]
HDM05_LICENCE = (
    "HDM05, CC BY-SA 3.0. The data used in this project was obtained from HDM05 (M. Mueller et al., "
    "Documentation Mocap Database HDM05, Tech. Rep. CG-2007-2, Universitaet Bonn, 2007)."
)
ICL_LICENCE = "MIT, Copyright (c) 2020 Intelligent Control Lab (Human_Assembly_Data)"


# ---- reach frame --------------------------------------------------------------------------------
def reach_frame(clip: Clip, frame: int) -> tuple[np.ndarray, np.ndarray, str]:
    """(origin (3,), R (3, 3) whose columns are forward, left, up in world coordinates, how)."""
    up = np.array([0.0, 0.0, 1.0])

    def ok(*keys: str) -> bool:  # landmarks present and finite at this frame
        return all(k in clip.landmarks and np.all(np.isfinite(clip.landmark(k)[frame])) for k in keys)

    pair = (
        ("lhip", "rhip") if ok("lhip", "rhip") else ("lshoulder", "shoulder") if ok("lshoulder", "shoulder") else None
    )
    if ok("pelvis"):
        origin = clip.landmark("pelvis")[frame]
        how = "pelvis origin"
    elif ok("lshoulder", "shoulder"):
        origin = 0.5 * (clip.landmark("lshoulder")[frame] + clip.landmark("shoulder")[frame])
        how = "shoulder-midpoint origin"
    else:
        key = next((k for k in ("shoulder", "lshoulder", "wrist") if ok(k)), None)
        if key is None:
            raise InputError(
                f"clip {clip.name!r}: no finite pelvis, shoulder or wrist at frame {frame} for the reach frame"
            )
        origin = clip.landmark(key)[frame]
        how = f"{key} origin"
    if pair is not None:
        left = clip.landmark(pair[0])[frame] - clip.landmark(pair[1])[frame]
        left = left - up * left[2]
        norm = np.linalg.norm(left)
        if not np.isfinite(norm) or norm < 1e-6:
            raise InputError(f"clip {clip.name!r}: {pair[0]} and {pair[1]} coincide at frame {frame}; no heading")
        left = left / norm
        forward = np.cross(left, up)
        how += f", heading from {pair[0]}-{pair[1]}"
    else:
        forward, left = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
        how += ", world axes (no left/right pair)"
    return origin, np.column_stack([forward, left, up]), how


def to_reach_frame(points: np.ndarray, origin: np.ndarray, R: np.ndarray) -> np.ndarray:
    """World points (..., 3) into the frame (origin, R)."""
    return (np.asarray(points) - origin) @ R


# ---- build_dataset ------------------------------------------------------------------------------
def _source_meta(clips: Sequence[Clip]) -> dict[str, Any]:
    meta: dict[str, Any] = {}
    srcs = [c.source for c in clips]
    try:
        meta["source"] = os.path.commonpath(srcs) if srcs else ""
    except ValueError:
        meta["source"] = srcs[0] if srcs else ""
    hdm = [c for c in clips if c.name.upper().startswith("HDM_") or "hdm05" in c.source.lower()]
    if hdm:
        meta["licence"] = HDM05_LICENCE
        actors = {c.actor for c in clips}
        if set(HDM05_TEST_ACTORS) <= actors and actors - set(HDM05_TEST_ACTORS):
            meta["test_actors"] = list(HDM05_TEST_ACTORS)
    elif any("icl_human_assembly" in c.source.lower() or "human_assembly" in c.source.lower() for c in clips):
        meta["licence"] = ICL_LICENCE
    return meta


def _windows(clip: Clip, reaches: bool, max_reaches: int | None, margin: int, seg_kw: dict):
    """(start, stop, Reach | None) ranges of ``clip`` to turn into trajectories."""
    if not reaches:
        return [(0, clip.n_frames, None)]
    labelled = [(a, b) for lbl, a, b in clip.segments if lbl.lower().startswith("reaching")]
    if labelled:
        out = [(a, b, None) for a, b in labelled]
        return out[:max_reaches] if max_reaches else out
    found = segment_reaches(clip, max_reaches=max_reaches, **seg_kw)
    return [(max(0, r.start - margin), min(clip.n_frames, r.end + 1 + margin), r) for r in found]


@dataclass
class _Collected:
    """The trajectories build_dataset has made so far, with their labels and what was skipped."""

    trajs: list[np.ndarray] = field(default_factory=list)
    goals: list[np.ndarray] = field(default_factory=list)
    actors: list[str] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    classes: list[str] = field(default_factory=list)
    info: list[dict[str, Any]] = field(default_factory=list)
    skipped: list[dict[str, str]] = field(default_factory=list)
    frames_how: set[str] = field(default_factory=set)
    ik_res: dict[str, list[np.ndarray]] = field(default_factory=dict)
    ik_info: list[dict[str, Any]] = field(default_factory=list)

    def skip(self, clip: str, reason: str) -> None:
        self.skipped.append({"clip": clip, "reason": reason})


def build_dataset(
    clips: Sequence[Clip],
    representation: str,
    *,
    reaches: bool = True,
    max_reaches: int | None = 1,
    margin_frames: int = 0,
    max_gap_frames: int = DEFAULT_MAX_GAP_FRAMES,
    min_frames: int = 12,
    segmentation: dict[str, float] | None = None,
    model=None,
    progress: bool = False,
) -> Dataset:
    """A Dataset of ``representation`` ("wrist", "arm", "joint_angles") from ``clips``.

    Args:
        clips: the clips (one frame rate for all).
        representation: the state space (see module docstring).
        reaches: one trajectory per reach (True) or per clip (False).
        max_reaches: reaches used per clip (default 1: HDM05 grabHighR clips hold one reach and a
            retraction); None for all (camera data with many reaches a trial).
        margin_frames: frames added before the onset and after the reach end.
        max_gap_frames: longest NaN gap that is interpolated (longer ones split the clip).
        min_frames: shorter trajectories are dropped.
        segmentation: keyword arguments of :func:`~humanpred.data.segmentation.segment_reaches`.
        model: the HumanModel for "joint_angles" (default ``HumanModel.load()``).
        progress: show IK progress.

    Each trajectory's motion class is the HDM05 class of its clip name (``HDM_<actor>_<class>_...``), else
    ``""`` (:func:`load_dataset` puts the source's folder name there).
    Goals are the wrist position at the trajectory's last frame (the reach end) in its reach frame.
    ``meta`` has source, licence, test_actors (HDM05), per-trajectory clip frames and reach data,
    skipped clips with the reason, and for joint angles the IK residuals (median mm per joint).
    """
    clips = list(clips)
    fps = _common_fps(clips, representation)
    rep = get_representation(representation)
    ik_model = None
    if rep.needs_fk:
        from humanpred.kinematics.model import HumanModel

        ik_model = model if model is not None else HumanModel.load()
    require_landmarks(clips, rep.landmarks, f"the {representation!r} representation needs")
    out = _Collected()
    seg_kw = dict(segmentation or {})
    for clip in clips:
        missing = [k for k in rep.landmarks if k not in clip.landmarks]
        if missing:
            out.skip(clip.name, f"no landmark(s) {', '.join(missing)}")
            continue
        pieces = fill_nan_gaps(clip, max_gap_frames, joints=[clip.landmarks[k] for k in rep.landmarks])
        if not pieces:
            out.skip(clip.name, f"no finite {'/'.join(rep.landmarks)} frames after gap filling")
            continue
        found_any = False
        for piece in pieces:
            windows = _windows(piece, reaches, max_reaches, margin_frames, seg_kw)
            for k, (a, b, reach) in enumerate(windows):
                if b - a >= min_frames:
                    nm = None if len(windows) == 1 else f"_reach{k}"
                    found_any |= _add_trajectory(out, clip, piece, piece.slice(a, b), reach, nm, rep, ik_model,
                                                 progress)
        if not found_any:
            out.skip(clip.name, "no reach found" if reaches else "too short")
    _report_skipped(out, len(clips))
    state_names = list(rep.state_names) if rep.state_names is not None else list(ik_model.joint_names)
    return Dataset(
        representation=representation,
        trajectories=out.trajs,
        fps=fps,
        state_names=state_names,
        goals=out.goals,
        actors=out.actors,
        names=out.names,
        classes=out.classes,
        meta=_dataset_meta(clips, out, reaches, ik=rep.needs_fk),
    )


def _report_skipped(out: _Collected, n_clips: int) -> None:
    """InputError when no clip gave a trajectory (with the first reasons), else a warning listing the skipped."""
    if not out.trajs:
        raise InputError(
            f"no trajectories from {n_clips} clip(s); skipped: "
            + "; ".join(f"{s['clip']}: {s['reason']}" for s in out.skipped[:5])
        )
    if out.skipped:  # stacklevel 3: the caller of build_dataset
        warnings.warn(f"build_dataset skipped {len(out.skipped)} clip(s)/piece(s): {out.skipped[:3]}", stacklevel=3)


def _common_fps(clips: Sequence[Clip], representation: str) -> float:
    """The one frame rate of ``clips`` (the first's; rates within 1e-3 relative are one rate); InputError for an
    unknown representation, no clips or mixed rates."""
    if representation not in MOCAP_REPRESENTATIONS:
        raise UnknownNameError("representation", representation, MOCAP_REPRESENTATIONS)
    if not clips:
        raise InputError("build_dataset needs at least one clip")
    other = next((c for c in clips if not same_rate(c.fps, clips[0].fps)), None)
    if other is not None:
        raise InputError(f"clip {other.name!r} is at {format_rate(other.fps)} but {clips[0].name!r} is at "
                         f"{format_rate(clips[0].fps)}; load them separately and resample to one rate (rate=, --rate)")
    return clips[0].fps


def _add_trajectory(out: _Collected, clip: Clip, piece: Clip, sub: Clip, reach: Reach | None, suffix: str | None,
                    rep: Representation, ik_model: Any, progress: bool) -> bool:
    """Append ``sub`` (a slice of ``piece``, a gap-free part of ``clip``) in its reach frame and in ``rep``'s
    coordinates to ``out``; False (and a skipped entry) when the conversion gives non-finite values."""
    origin, R, how = reach_frame(sub, 0)
    out.frames_how.add(how)
    pts = {key: to_reach_frame(sub.landmark(key), origin, R) for key in rep.landmarks}
    if not rep.needs_fk:  # the joints' xyz side by side, in the registry's order
        X = np.concatenate([pts[j] for j in rep.joints], axis=1)
    else:
        from humanpred.kinematics.ik import fit_ik

        res = fit_ik(ik_model, pts, fit_lengths=True, progress=progress)
        X = res.q
        for jn, r in res.residual_mm.items():
            out.ik_res.setdefault(jn, []).append(np.asarray(r))
        out.ik_info.append({"name": sub.name, **res.to_json()})
    if not np.all(np.isfinite(X)):
        out.skip(sub.name, "non-finite values after conversion")
        return False
    nm = sub.name if suffix is None else sub.name + suffix
    out.trajs.append(np.asarray(X, dtype=np.float64))
    out.goals.append(pts["wrist"][-1].copy())
    out.actors.append(clip.actor)
    out.classes.append(motion_class_from_name(clip.name))
    out.names.append(nm)
    entry: dict[str, Any] = {"name": nm, "clip": clip.name, "start": int(sub.start_frame),
                             "stop": int(sub.start_frame + sub.n_frames)}
    if reach is not None:
        entry.update(peak=int(piece.start_frame + reach.peak), plateau=bool(reach.plateau),
                     peak_speed_mps=float(reach.peak_speed))
    out.info.append(entry)
    return True


def _dataset_meta(clips: Sequence[Clip], out: _Collected, reaches: bool, ik: bool) -> dict[str, Any]:
    """The Dataset's ``meta``: the source's (licence, split), the frames used, what was skipped, IK residuals."""
    meta = _source_meta(clips)
    meta.update(
        {
            "frame": "reach frame: " + "; ".join(sorted(out.frames_how)),
            "reaches": bool(reaches),
            "trajectories": out.info,
            "skipped": out.skipped,
        }
    )
    if ik:
        meta["ik_median_residual_mm"] = {
            k: float(np.nanmedian(np.concatenate(v))) for k, v in out.ik_res.items()
            if np.isfinite(np.concatenate(v)).any()
        }
        meta["ik"] = out.ik_info
    return meta


def load_dataset(
    path: str | os.PathLike[str],
    representation: str | None = None,
    fps: float | None = None,
    *,
    units: Units = None,
    landmarks: LandmarkMap = None,
    up: str | None = None,
    cache: bool = True,
    **build_kwargs,
) -> Dataset:
    """A Dataset from a saved ``.npz`` (returned as is) or any clip source (``load_clips`` + ``build_dataset``).

    ``representation`` defaults to "wrist" for clip sources (a saved file keeps its own).
    Datasets built from clips are cached under ``$HUMANPRED_CACHE`` (default ``~/.cache/humanpred``; never
    in the data folder, which may be read-only): the IK of joint angles and the parsing of many clips
    (all of hdm05_more: minutes) are the slow parts. The key is the source path, its files' names, sizes
    and mtimes, the options, and the text of the code that builds datasets (humanpred/data, kinematics),
    so an edited file or a changed loader rebuilds; ``cache=False`` rebuilds always. ``units`` overrides the
    files' length unit, ``landmarks`` names joints for landmarks, ``up`` gives the up axis
    (:func:`~humanpred.data.clip_files.load_clips`).
    """
    path = Path(path)
    if path.is_file() and path.suffix.lower() == ".npz":
        ds = Dataset.load(path)
        if representation and ds.representation != representation and ds.representation != "state":
            warnings.warn(
                f"{path} holds a {ds.representation!r} dataset; representation={representation!r} ignored",
                stacklevel=2,
            )
        return ds
    representation = representation or "wrist"
    if representation not in MOCAP_REPRESENTATIONS:
        raise UnknownNameError("representation", representation, MOCAP_REPRESENTATIONS)
    slow = representation == "joint_angles" or path.is_dir()  # a single clip in wrist/arm loads in a blink
    landmarks = parse_landmarks(landmarks)
    key = (units, landmarks, up)
    cache_file = _cache_path(path, representation, fps, key, build_kwargs) if cache and slow else None
    ds = None
    if cache_file is not None and cache_file.is_file():
        try:
            ds = Dataset.load(cache_file)
        except Exception:  # noqa: BLE001 - a stale or broken cache is rebuilt
            ds = None
    if ds is None:
        ds = build_dataset(load_clips(path, fps=fps, units=units, landmarks=landmarks, up=up), representation,
                           **build_kwargs)
        if cache_file is not None:
            try:
                ds.save(cache_file)
            except OSError:
                pass
    # motion classes: HDM05's from the clip names (build_dataset), otherwise the source's folder name
    ds.classes = [c or source_class(path) for c in ds.classes]
    return ds


def _cache_path(path: Path, representation: str, fps: float | None, units: object,
                build_kwargs: dict[str, Any]) -> Path | None:
    """The cache file of a dataset built from ``path`` with these options (None: not cacheable)."""
    import hashlib
    import json

    if build_kwargs.get("model") is not None:
        return None
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    h = hashlib.sha256()
    h.update(
        json.dumps(
            [str(path.resolve()), representation, fps, repr(units),
             sorted((k, repr(v)) for k, v in build_kwargs.items())]
        ).encode()
    )
    for f in files:
        st = f.stat()
        h.update(f"{f.relative_to(path) if f != path else f.name}:{st.st_size}:{st.st_mtime_ns}".encode())
    code = Path(__file__).resolve().parents[1]  # the humanpred package: what builds a dataset
    for f in sorted((*code.glob("data/**/*.py"), *code.glob("kinematics/*.py"), code / "representation.py")):
        h.update(f.read_bytes())
    root = Path(os.environ.get("HUMANPRED_CACHE", Path.home() / ".cache" / "humanpred"))
    return root / f"dataset_{representation}_{h.hexdigest()[:16]}.npz"


__all__ = ["build_dataset", "load_dataset", "reach_frame", "to_reach_frame"]
