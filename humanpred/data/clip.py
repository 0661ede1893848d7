"""A motion-capture clip: named joint-centre (or marker) positions over time, in one world convention.

World convention of every :class:`Clip` (each loader converts its source's axes on load):

* metres, float64;
* **z up, x forward, y left** (right-handed). "Forward" is the source's nominal forward axis
  (e.g. +Z of an ASF skeleton, whose rest pose faces +Z with +X to its left); an actor who turns
  faces elsewhere, which is why datasets are expressed in the *reach frame* (see :mod:`.mocap`).

Landmarks: ``Clip.landmarks`` maps canonical names to this clip's joint names, so that code above the
loaders never needs to know a source's naming. Canonical names (all RIGHT arm):
``"pelvis"``, ``"thorax"`` (base of the neck), ``"shoulder"``, ``"elbow"``, ``"wrist"``;
optionally ``"lhip"``, ``"rhip"``, ``"lshoulder"`` (used for the body heading).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field, replace

import numpy as np

from humanpred._validation import check_positive
from humanpred.errors import InputError, ParseError, UnknownNameError

CANONICAL_LANDMARKS = ("pelvis", "thorax", "shoulder", "elbow", "wrist", "lhip", "rhip", "lshoulder")


@dataclass
class Clip:
    """One take of motion capture.

    Attributes:
        positions: (n_frames, n_joints, 3) float64, metres, world convention above. May hold NaN
            where the source has dropouts (see :func:`humanpred.data.fill_nan_gaps`).
        joint_names: n_joints names (the source's names, or its parser's, e.g. HDM05's).
        fps: frame rate in Hz.
        name: clip name (usually the file stem).
        actor: subject label ("" where unknown).
        source: path of the file the clip came from.
        channels: the source's own channels (e.g. AMC joint angles in degrees, humoro joint values),
            (n_frames, n_channels), or None.
        channel_names: n_channels names, or None.
        landmarks: canonical landmark name -> joint name (see module docstring).
        segments: labelled frame ranges ``(label, start, stop)`` (stop exclusive) from the source,
            e.g. humoro's ``("reaching", 120, 260)``; empty when the source has none.
        start_frame: index of this clip's first frame in the source (non-zero after ``slice``).
        props: labelled objects that are not the body (a box, a tool: markers with another subject prefix),
            name -> (n_frames, 3) centroid in metres, world convention; goal candidates.
        provenance: how the loader read the source (naming scheme, landmarks, unit, axes), for ``data info``.
    """

    positions: np.ndarray
    joint_names: list[str]
    fps: float
    name: str = ""
    actor: str = ""
    source: str = ""
    channels: np.ndarray | None = None
    channel_names: list[str] | None = None
    landmarks: dict[str, str] = field(default_factory=dict)
    segments: list[tuple[str, int, int]] = field(default_factory=list)
    start_frame: int = 0
    props: dict[str, np.ndarray] = field(default_factory=dict)
    provenance: dict[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        pos = np.asarray(self.positions, dtype=np.float64)
        if pos.ndim != 3 or pos.shape[2] != 3:
            raise InputError(f"clip {self.name!r}: positions have shape {pos.shape}; expected (n_frames, n_joints, 3)")
        self.positions = pos
        self.joint_names = [str(n) for n in self.joint_names]
        if len(self.joint_names) != pos.shape[1]:
            raise InputError(f"clip {self.name!r}: {len(self.joint_names)} joint names for {pos.shape[1]} joints")
        self.fps = check_positive(f"clip {self.name!r}: fps", self.fps, "Hz")
        if self.channels is not None:
            self.channels = np.asarray(self.channels, dtype=np.float64)
            if self.channels.ndim != 2 or self.channels.shape[0] != pos.shape[0]:
                raise InputError(
                    f"clip {self.name!r}: channels have shape {self.channels.shape}; "
                    f"expected ({pos.shape[0]}, n_channels)"
                )
        for canon, joint in self.landmarks.items():
            if joint not in self.joint_names:
                raise UnknownNameError("joint", joint, self.joint_names)
            if canon not in CANONICAL_LANDMARKS:
                raise UnknownNameError("landmark", canon, CANONICAL_LANDMARKS)
        self.segments = [(str(lbl), int(a), int(b)) for lbl, a, b in self.segments]

    # ---- shape -----------------------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_joints(self) -> int:
        return int(self.positions.shape[1])

    @property
    def duration_s(self) -> float:
        """Duration in seconds, n_frames / fps."""
        return self.n_frames / self.fps

    # ---- access ----------------------------------------------------------------------------
    def joint(self, name: str) -> np.ndarray:
        """(n_frames, 3) positions of joint ``name``; UnknownNameError lists the valid names."""
        try:
            i = self.joint_names.index(name)
        except ValueError:
            raise UnknownNameError("joint", name, self.joint_names) from None
        return self.positions[:, i, :]

    def has_landmark(self, canonical: str) -> bool:
        return canonical in self.landmarks

    def landmark(self, canonical: str) -> np.ndarray:
        """(n_frames, 3) positions of a canonical landmark ("wrist", "pelvis", ...)."""
        if canonical not in self.landmarks:
            raise UnknownNameError(f"landmark of clip {self.name!r}", canonical, sorted(self.landmarks))
        return self.joint(self.landmarks[canonical])

    def slice(self, start: int, stop: int) -> Clip:
        """Frames ``start:stop`` as a new clip (segments clipped and shifted; ``start_frame`` updated)."""
        n = self.n_frames
        start, stop, _ = slice(start, stop).indices(n)
        if stop <= start:
            raise InputError(f"clip {self.name!r}: empty slice {start}:{stop} of {n} frames")
        segs = []
        for lbl, a, b in self.segments:
            a2, b2 = max(a, start) - start, min(b, stop) - start
            if b2 > a2:
                segs.append((lbl, a2, b2))
        return replace(
            self,
            positions=self.positions[start:stop].copy(),
            channels=None if self.channels is None else self.channels[start:stop].copy(),
            channel_names=None if self.channel_names is None else list(self.channel_names),
            landmarks=dict(self.landmarks),
            segments=segs,
            start_frame=self.start_frame + start,
            props={k: v[start:stop].copy() for k, v in self.props.items()},
        )

    def __repr__(self) -> str:
        return (
            f"Clip(name={self.name!r}, actor={self.actor!r}, n_frames={self.n_frames}, "
            f"n_joints={self.n_joints}, fps={self.fps:g})"
        )


#: Y-up source axes (ASF, BVH, most game/animation formats) to the world (z up, x forward, y left):
#: world = (source z, source x, source y).
Y_UP_TO_WORLD = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def axes_rotation(axes: str | np.ndarray, path: str | os.PathLike[str]) -> np.ndarray:
    """(3, 3) rotation from a source's axes to the world: ``"y_up"``, ``"z_up"`` (identity) or a matrix."""
    if isinstance(axes, str):
        rot = {"y_up": Y_UP_TO_WORLD, "z_up": np.eye(3)}.get(axes)
        if rot is None:
            raise ParseError(path, f"axes must be 'y_up', 'z_up' or a (3, 3) matrix, got {axes!r}")
        return rot
    return np.asarray(axes, dtype=np.float64)


# HDM05 file stems: HDM_<actor>_<class>_<nnn>_<fps>, e.g. HDM_bd_grabHighR_001_120
_HDM05_CLASS_RE = re.compile(r"^HDM_[A-Za-z]+_([A-Za-z0-9]+)_\d+", re.IGNORECASE)


def motion_class_from_name(name: str) -> str:
    """The HDM05 motion class in a clip or trajectory name ('HDM_bd_grabHighR_001_120' -> 'grabHighR'), else ''."""
    m = _HDM05_CLASS_RE.match(str(name))
    return m.group(1) if m else ""


def source_class(path: str | os.PathLike[str]) -> str:
    """The motion class of a non-HDM05 source: its folder's name (a file's parent folder, a folder's own)."""
    p = os.path.abspath(os.fspath(path))
    return os.path.basename(p if os.path.isdir(p) else os.path.dirname(p))
