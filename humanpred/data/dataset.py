"""A dataset of trajectories in one state representation, with goals, fps and actor labels.

Every representation (``"state"`` for the paper's 1-D data, ``"wrist"``, ``"arm"``, ``"joint_angles"``)
uses this one container, so that the dynamics, predictors and evaluation see the same thing.

Coordinates: mocap-derived trajectories are expressed in the *reach frame*: the pelvis frame at the
first frame of the clip (origin at the pelvis, z up, x forward as the pelvis faces, y to the left).
Joint-angle trajectories are generalised coordinates of :class:`humanpred.kinematics.HumanModel`
whose forward kinematics lands in that same frame, so positions from every representation compare.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from humanpred._io import NPZ_READ_ERRORS, atomic_savez, atomic_write_text, read_npz_header  # noqa: F401 - re-exported
from humanpred.errors import HumanPredError, InputError, ModelFileError, UnknownNameError

REPRESENTATIONS = ("state", "wrist", "arm", "joint_angles")
DATASET_FORMAT = "humanpred.dataset"
DATASET_FORMAT_VERSION = 1


@dataclass
class Dataset:
    """Trajectories of one representation.

    Attributes:
        representation: one of ``REPRESENTATIONS``.
        trajectories: list of (n_frames_i, d) float64 arrays.
        fps: frame rate in Hz, shared by all trajectories.
        state_names: d names of the state dimensions (e.g. ``wrist_x`` or URDF joint names).
        goals: per trajectory, the goal of the constrained coordinates: the wrist position (3,) in metres
            at the reach end for mocap representations, the final state (d,) for ``"state"``; or None.
        actors: per trajectory, the subject label (e.g. ``"bd"``); ``""`` where unknown.
        names: per trajectory, a name (e.g. the clip file stem).
        meta: free JSON-serialisable metadata (source, licence, IK residuals, ...).
    """

    representation: str
    trajectories: list[np.ndarray]
    fps: float
    state_names: list[str]
    goals: list[np.ndarray] | None = None
    actors: list[str] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.representation not in REPRESENTATIONS:
            raise UnknownNameError("representation", self.representation, REPRESENTATIONS)
        if not self.trajectories:
            raise InputError("a Dataset needs at least one trajectory")
        trajs = [np.asarray(t, dtype=np.float64) for t in self.trajectories]
        d = len(self.state_names)
        for i, t in enumerate(trajs):
            if t.ndim != 2 or t.shape[1] != d:
                raise InputError(f"trajectory {i} has shape {t.shape}; expected (n_frames, {d})")
            if not np.all(np.isfinite(t)):
                raise InputError(f"trajectory {i} ({self._name(i)}) contains NaN or inf")
        self.trajectories = trajs
        n = len(trajs)
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise InputError(f"fps must be a positive number, got {self.fps!r}")
        self.fps = float(self.fps)
        self.actors = list(self.actors) or [""] * n
        self.names = list(self.names) or [f"trajectory_{i:03d}" for i in range(n)]
        if len(self.actors) != n or len(self.names) != n:
            raise InputError(f"actors ({len(self.actors)}) and names ({len(self.names)}) need {n} entries")
        if self.goals is not None:
            self.goals = [np.asarray(g, dtype=np.float64).reshape(-1) for g in self.goals]
            if len(self.goals) != n:
                raise InputError(f"goals has {len(self.goals)} entries; expected {n}")

    def _name(self, i: int) -> str:
        return self.names[i] if i < len(self.names) else str(i)

    @property
    def dim(self) -> int:
        """State dimension d."""
        return len(self.state_names)

    def __len__(self) -> int:
        return len(self.trajectories)

    def subset(self, indices: Sequence[int]) -> Dataset:
        """The dataset restricted to the trajectories at ``indices`` (in that order)."""
        idx = list(indices)
        return Dataset(
            representation=self.representation,
            trajectories=[self.trajectories[i] for i in idx],
            fps=self.fps,
            state_names=list(self.state_names),
            goals=None if self.goals is None else [self.goals[i] for i in idx],
            actors=[self.actors[i] for i in idx],
            names=[self.names[i] for i in idx],
            meta=dict(self.meta),
        )

    def split_by_actor(self, test_actors: Sequence[str]) -> tuple[Dataset, Dataset]:
        """(train, test): trajectories of ``test_actors`` go to test, all others to train."""
        test_set = set(test_actors)
        unknown = test_set - set(self.actors)
        if unknown:
            raise UnknownNameError("actor", sorted(unknown)[0], sorted(set(self.actors)))
        test = [i for i, a in enumerate(self.actors) if a in test_set]
        train = [i for i, a in enumerate(self.actors) if a not in test_set]
        if not train or not test:
            raise InputError(f"split by actors {sorted(test_set)} leaves an empty side")
        return self.subset(train), self.subset(test)

    # ---- persistence: npz (arrays) + JSON (everything else), no pickle -------------------------
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write ``path`` (.npz) atomically; metadata as JSON inside the archive. Returns the path."""
        path = Path(path)
        header = {
            "format": DATASET_FORMAT,
            "format_version": DATASET_FORMAT_VERSION,
            "representation": self.representation,
            "fps": self.fps,
            "state_names": self.state_names,
            "actors": self.actors,
            "names": self.names,
            "has_goals": self.goals is not None,
            "n_trajectories": len(self),
            "meta": self.meta,
        }
        arrays: dict[str, np.ndarray] = {"header": np.array(json.dumps(header))}
        for i, t in enumerate(self.trajectories):
            arrays[f"traj_{i:05d}"] = t
            if self.goals is not None:
                arrays[f"goal_{i:05d}"] = self.goals[i]
        atomic_savez(path, arrays)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Dataset:
        """Read a file written by :meth:`save`; raises ModelFileError when it is not one."""
        path = Path(path)
        header, z = read_npz_header(path, DATASET_FORMAT, DATASET_FORMAT_VERSION)
        with z:
            try:
                n = int(header["n_trajectories"])
                trajs = [z[f"traj_{i:05d}"] for i in range(n)]
                goals = [z[f"goal_{i:05d}"] for i in range(n)] if header["has_goals"] else None
                return cls(
                    representation=header["representation"],
                    trajectories=trajs,
                    fps=header["fps"],
                    state_names=list(header["state_names"]),
                    goals=goals,
                    actors=list(header["actors"]),
                    names=list(header["names"]),
                    meta=dict(header.get("meta", {})),
                )
            except HumanPredError:
                raise
            except KeyError as exc:
                raise ModelFileError(f"{path}: missing entry {exc}; the file is incomplete") from None
            except (TypeError, AttributeError, OverflowError, *NPZ_READ_ERRORS) as exc:
                raise ModelFileError(f"{path}: inconsistent dataset file ({type(exc).__name__}: {exc}); "
                                     "re-create it with `humanpred data convert`") from None
