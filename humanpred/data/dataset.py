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
from humanpred._validation import check_finite, check_positive
from humanpred.data.clip import motion_class_from_name
from humanpred.data.rates import format_rate, same_rate
from humanpred.errors import HumanPredError, InputError, ModelFileError, UnknownNameError
from humanpred.representation import REPRESENTATION_NAMES

#: The representation names (from the one registry, :mod:`humanpred.representation`).
REPRESENTATIONS = REPRESENTATION_NAMES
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
        classes: per trajectory, its motion class (HDM05: ``grabHighR``, ``squat1Reps``, ... from the name
            ``HDM_<actor>_<class>_...``; other sources: the source's folder name); ``""`` where unknown.
            Default: the HDM05 class of each name.
        meta: free JSON-serialisable metadata (source, licence, IK residuals, ...).
    """

    representation: str
    trajectories: list[np.ndarray]
    fps: float
    state_names: list[str]
    goals: list[np.ndarray] | None = None
    actors: list[str] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    classes: list[str] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.representation not in REPRESENTATIONS:
            raise UnknownNameError("representation", self.representation, REPRESENTATIONS)
        if not self.trajectories:
            raise InputError("a Dataset needs at least one trajectory")
        d = len(self.state_names)
        trajs = [check_finite(f"trajectory {i} ({self._name(i)})", t, shape=(None, d), hint=f"(n_frames, {d})")
                 for i, t in enumerate(self.trajectories)]
        self.trajectories = trajs
        n = len(trajs)
        self.fps = check_positive("fps", self.fps, "Hz")
        self.actors = list(self.actors) or [""] * n
        self.names = list(self.names) or [f"trajectory_{i:03d}" for i in range(n)]
        self.classes = [str(c) for c in self.classes] or [motion_class_from_name(nm) for nm in self.names]
        if len(self.actors) != n or len(self.names) != n or len(self.classes) != n:
            raise InputError(
                f"actors ({len(self.actors)}), names ({len(self.names)}) and classes ({len(self.classes)}) "
                f"need {n} entries, one per trajectory"
            )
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
            classes=[self.classes[i] for i in idx],
            meta=dict(self.meta),
        )

    def select_classes(self, include: Sequence[str] | None = None, exclude: Sequence[str] = ()) -> Dataset:
        """The trajectories whose motion class is in ``include`` (all when None) and not in ``exclude``.

        E.g. ``ds.select_classes(exclude=["squat1Reps"])`` for a leave-one-class-out experiment.
        """
        known = sorted(set(self.classes))
        for c in list(include or []) + list(exclude):
            if c not in known:
                raise UnknownNameError("motion class", c, known)
        inc, exc = (set(include) if include is not None else None), set(exclude)
        idx = [i for i, c in enumerate(self.classes) if (inc is None or c in inc) and c not in exc]
        if not idx:
            raise InputError(f"no trajectory left after selecting classes include={include}, exclude={list(exclude)}")
        return self.subset(idx)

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
            "classes": self.classes,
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
                    classes=list(header.get("classes") or []),  # none stored: derived from the names
                    meta=dict(header.get("meta", {})),
                )
            except HumanPredError:
                raise
            except KeyError as exc:
                raise ModelFileError(f"{path}: missing entry {exc}; the file is incomplete") from None
            except (TypeError, AttributeError, OverflowError, *NPZ_READ_ERRORS) as exc:
                raise ModelFileError(f"{path}: inconsistent dataset file ({type(exc).__name__}: {exc}); "
                                     "re-create it with `humanpred data convert`") from None


def standard_test_indices(ds: Dataset, seed: int = 0) -> tuple[list[int], dict[str, Any]]:
    """The test side of ``ds``'s standard split: (sorted trajectory indices, description).

    By actor when ``meta["test_actors"]`` is set (HDM05: mm, tr), by name when ``meta["test_names"]`` is,
    else a seeded 70/30 split by trajectory (:func:`humanpred.data.windows.split_indices`; none for a
    single trajectory). The description is {"kind": "actor" | "names" | "random", "test": [...]}.
    """
    if ds.meta.get("test_actors"):
        actors = list(ds.meta["test_actors"])
        return [i for i, a in enumerate(ds.actors) if a in set(actors)], {"kind": "actor", "test": actors}
    if ds.meta.get("test_names"):
        names = set(ds.meta["test_names"])
        return [i for i, n in enumerate(ds.names) if n in names], {"kind": "names", "test": sorted(names)}
    if len(ds) < 2:
        return [], {"kind": "random", "seed": seed, "test": []}
    from humanpred.data.windows import split_indices

    test = [int(i) for i in split_indices(len(ds), 0.3, seed)[1]]
    return test, {"kind": "random", "seed": seed, "test": [ds.names[i] for i in test]}


def _check_compatible(datasets: Sequence[Dataset], labels: Sequence[str]) -> None:
    """InputError naming the first dataset whose representation, frame rate (:func:`~humanpred.data.rates.same_rate`)
    or state names differ from the first's."""
    ref, ref_label = datasets[0], labels[0]
    for ds, label in zip(datasets[1:], labels[1:], strict=True):
        if not same_rate(ds.fps, ref.fps):
            raise InputError(
                f"{label} is at {format_rate(ds.fps)} but {ref_label} is at {format_rate(ref.fps)}; all data sources "
                f"must share the frame rate: resample them to one (--rate {ref.fps:g}, or rate= in Python)"
            )
        for what, a, b in (("representation", ds.representation, ref.representation),
                           ("state names", ds.state_names, ref.state_names)):
            if a != b:
                raise InputError(
                    f"{label} has {what} {a!r} but {ref_label} has {b!r}; all data sources must share the "
                    "representation (pass --representation)"
                )


def _merged_names(datasets: Sequence[Dataset], labels: Sequence[str], seed: int) -> tuple[list[str], list[str]]:
    """(every trajectory's name, those on each source's standard test side); a name already taken by an earlier
    source is prefixed with its source's label (``label/name``)."""
    seen: set[str] = set()
    names: list[str] = []
    test_names: list[str] = []
    for ds, label in zip(datasets, labels, strict=True):
        test = {ds.names[i] for i in standard_test_indices(ds, seed)[0]}
        for nm in ds.names:
            new = nm if nm not in seen else f"{label}/{nm}"
            seen.add(new)
            names.append(new)
            if nm in test:
                test_names.append(new)
    return names, test_names


def concatenate_datasets(datasets: Sequence[Dataset], labels: Sequence[str] | None = None, seed: int = 0) -> Dataset:
    """One Dataset holding the trajectories of ``datasets`` (several sources), in order.

    All must share representation, fps (one rate within 1e-3 relative: the result has the first's) and state
    names (InputError names the first that differs).
    The standard split of each source is kept: when every source splits by the same test actors, the result
    does too (``meta["test_actors"]``); otherwise ``meta["test_names"]`` lists each source's test side
    (names clashing between sources are prefixed with the source's label). Goals missing in a source are
    its trajectories' final goal coordinates. ``meta["sources"]`` keeps each source's own metadata.

    Args:
        datasets: the per-source datasets (one: returned unchanged).
        labels: per dataset, a label for messages and ``meta`` (default ``source i``).
        seed: seed of the 70/30 split of a source without a standard split.
    """
    from humanpred.representation import goal_of

    datasets = list(datasets)
    labels = list(labels) if labels is not None else [f"source {i}" for i in range(len(datasets))]
    if not datasets:
        raise InputError("no data sources given")
    if len(labels) != len(datasets):
        raise InputError(f"{len(labels)} labels for {len(datasets)} datasets")
    if len(datasets) == 1:
        return datasets[0]
    _check_compatible(datasets, labels)
    ref = datasets[0]
    test_actor_sets = [tuple(sorted(ds.meta.get("test_actors") or ())) for ds in datasets]
    by_actor = all(test_actor_sets) and len(set(test_actor_sets)) == 1
    names, test_names = _merged_names(datasets, labels, seed)
    goals = [
        g
        for ds in datasets
        for g in (ds.goals if ds.goals is not None else [goal_of(ds.representation, t[-1]) for t in ds.trajectories])
    ]
    meta: dict[str, Any] = {
        "source": " + ".join(str(ds.meta.get("source", label)) for ds, label in zip(datasets, labels, strict=True)),
        "sources": [
            {"label": label, "n_trajectories": len(ds),
             **{k: v for k, v in ds.meta.items() if k not in ("trajectories", "ik", "test_names")}}
            for ds, label in zip(datasets, labels, strict=True)
        ],
    }
    licences = list(dict.fromkeys(str(ds.meta["licence"]) for ds in datasets if ds.meta.get("licence")))
    if licences:
        meta["licence"] = "; ".join(licences)
    if by_actor:
        meta["test_actors"] = list(test_actor_sets[0])
    else:
        meta["test_names"] = test_names
    return Dataset(
        representation=ref.representation,
        trajectories=[t for ds in datasets for t in ds.trajectories],
        fps=ref.fps,
        state_names=list(ref.state_names),
        goals=goals,
        actors=[a for ds in datasets for a in ds.actors],
        names=names,
        classes=[c for ds in datasets for c in ds.classes],
        meta=meta,
    )
