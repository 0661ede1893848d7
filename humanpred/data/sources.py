"""Data sources: resolve one or several data arguments (built-in names or paths) to one :class:`Dataset`.

A source is either *reaching* data (clips segmented into reaches, one trajectory per reach: ``--data``)
or *whole clips* (one trajectory per clip, windows over all of it: ``--clips``), chosen per source, not
by the segmenter: jogs, hops and arm circles have speed peaks that the reach segmenter would take for
reaches. Several sources make one dataset (:func:`~humanpred.data.dataset.concatenate_datasets`): they
must share the frame rate (or be resampled to one: ``rate=``, :mod:`humanpred.data.resample`) and the
representation, each keeps its standard split (HDM05: test actors
mm, tr), and every trajectory carries its motion class (``Dataset.classes``).

Example:
    >>> ds = open_dataset([Source("hdm05_reach/grabHighR"), Source("hdm05_more", whole_clips=True)], "wrist")
    >>> train = ds.select_classes(exclude=["squat1Reps"])
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from humanpred._validation import check_positive
from humanpred.data.dataset import Dataset, concatenate_datasets
from humanpred.data.loaders.landmark_map import LandmarkMap
from humanpred.data.loaders.units import Units, metres_per_unit
from humanpred.data.rates import fps_for_source
from humanpred.errors import InputError

BUILTIN = ("synthetic", "synthetic-reaches")

SourceSpec = str | os.PathLike[str]


@dataclass(frozen=True)
class Source:
    """One data source.

    Attributes:
        spec: a built-in name (``synthetic``, ``synthetic-reaches``) or a path (a saved Dataset .npz, an
            HDM05/ASF-AMC folder or class folder, a BVH/HDF5/CSV/C3D file or folder).
        whole_clips: True for whole clips (one trajectory per clip), False for reaches (segmented).
        units: the length unit of the source's mocap files, a name or metres per unit
            (:mod:`humanpred.data.loaders.units`); None: each loader detects it.
        rate: resample the source to this frame rate (Hz) before windowing
            (:func:`~humanpred.data.resample.resample_dataset`); None: its own rate.
        override_fps: let ``fps=`` relabel the frames of a source that stores its own rate
            (:func:`~humanpred.data.rates.fps_for_source`); False: such a source refuses ``fps=``.
        landmarks: landmark -> joint names of the source's files (:mod:`humanpred.data.loaders.landmark_map`);
            None: the naming schemes' alone.
        up: the up axis of the source's files (``auto``, ``y``, ``z``); None: detected.
    """

    spec: str
    whole_clips: bool = False
    units: Units = None
    rate: float | None = None
    override_fps: bool = False
    landmarks: LandmarkMap = None
    up: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "spec", os.fspath(self.spec) if isinstance(self.spec, os.PathLike) else self.spec)
        if not isinstance(self.spec, str) or not self.spec.strip():
            raise InputError(f"a data source must be a built-in name ({', '.join(BUILTIN)}) or a path, got "
                             f"{self.spec!r}")
        metres_per_unit(self.units, f"{self.label}: units")
        if self.rate is not None:
            object.__setattr__(self, "rate", check_positive(f"{self.label}: rate", self.rate, "Hz"))

    @property
    def label(self) -> str:
        """How messages name this source: ``--data PATH`` or ``--clips PATH``."""
        return f"{'--clips' if self.whole_clips else '--data'} {self.spec}"


def sources_from_args(data: Sequence[SourceSpec] | SourceSpec | None = None,
                      clips: Sequence[SourceSpec] | SourceSpec | None = None) -> list[Source]:
    """The sources of repeatable ``--data`` (reaches) and ``--clips`` (whole clips) options, data first."""

    def as_list(v: Sequence[SourceSpec] | SourceSpec | None) -> list[SourceSpec]:
        if v is None:
            return []
        return [v] if isinstance(v, (str, os.PathLike)) else list(v)

    return [Source(s) for s in as_list(data)] + [Source(s, whole_clips=True) for s in as_list(clips)]


def describe_sources(spec: SourceSpec | Source | Sequence[SourceSpec | Source]) -> str:
    """A short text naming the source(s), for results and messages ("a + --clips b")."""
    items = _as_sources(spec)
    if len(items) == 1 and not items[0].whole_clips:
        return items[0].spec
    return " + ".join(s.spec if not s.whole_clips else s.label for s in items)


def _as_sources(spec: SourceSpec | Source | Sequence[SourceSpec | Source]) -> list[Source]:
    if isinstance(spec, (str, os.PathLike, Source)):
        spec = [spec]
    out = [s if isinstance(s, Source) else Source(os.fspath(s)) for s in spec]
    if not out:
        raise InputError(f"no data sources given; pass --data PATH or --clips PATH (or {', '.join(BUILTIN)})")
    return out


def open_dataset(
    spec: SourceSpec | Source | Sequence[SourceSpec | Source],
    representation: str | None = None,
    fps: float | None = None,
    seed: int = 0,
    n_trajectories: int | None = None,
    *,
    units: Units = None,
    rate: float | None = None,
    override_fps: bool = False,
    landmarks: LandmarkMap = None,
    up: str | None = None,
    **build_kwargs: object,
) -> Dataset:
    """The dataset named by ``spec``: one source, or a list of sources concatenated.

    Args:
        spec: a :class:`Source`, a string / path (a reaching source), or a list of them.
            Strings and paths are ``"synthetic"`` (the paper's 1-D splines), ``"synthetic-reaches"``
            (built-in reaching data) or a path (a saved Dataset .npz, an HDM05/ASF-AMC folder, a
            BVH/HDF5/CSV/C3D file or folder).
        representation: ``wrist``, ``arm`` or ``joint_angles`` for mocap and synthetic reaches
            (default ``joint_angles``); ignored for ``synthetic`` (always ``state``). Every source gets it.
        fps: frame rate, for sources that do not carry one (text files); a source that stores its own rate
            refuses it unless ``override_fps`` (InputError: resample with ``rate=`` instead).
        seed: seed of the built-in generators (and of the 70/30 split of a source without a standard one).
        n_trajectories: trajectories of the built-in generators (their defaults when None).
        units: the length unit of the mocap files of every source without its own ``Source.units``, a name or
            metres per unit (:mod:`humanpred.data.loaders.units`); None: each loader detects it.
        rate: resample every source without its own ``Source.rate`` to this frame rate (Hz) before windowing,
            after the IK of joint angles at the data's own rate (:func:`~humanpred.data.resample.resample_dataset`;
            sources already at this rate within 1e-3 pass through untouched). ``Dataset.fps`` is then ``rate``
            and ``meta["resample"]`` records the filter.
        override_fps: let ``fps`` relabel sources that store their own rate (for every source; a
            :class:`Source` can also set it).
        landmarks: landmark -> joint names for every mocap source (:mod:`humanpred.data.loaders.landmark_map`).
        up: the up axis of the mocap files (``auto``, ``y``, ``z``; :func:`humanpred.data.clip_files.load_clips`).
        build_kwargs: options of :func:`humanpred.data.mocap.build_dataset` for clip sources (e.g.
            ``reaches=False`` for whole clips; a whole-clips :class:`Source` sets it itself).

    Raises:
        InputError: a path does not exist, the sources differ in frame rate (and no ``rate``) or representation,
            or ``fps`` is given for a source that stores its rate (without ``override_fps``).
    """
    from humanpred.data.resample import resample_dataset

    sources = _as_sources(spec)
    datasets = []
    for s in sources:
        _check_exists(s)
        s_fps = fps_for_source(s.spec, fps, override_fps or s.override_fps, s.label)
        ds = _open_one(s, representation, s_fps, seed, n_trajectories,
                       {**build_kwargs, "units": units if s.units is None else s.units,
                        "landmarks": landmarks if s.landmarks is None else s.landmarks,
                        "up": up if s.up is None else s.up})
        if s_fps is not None and ds.fps != s_fps:  # --override-fps on a saved dataset or built-in data
            ds = replace(ds, fps=s_fps, meta={**ds.meta, "fps_overridden": {"stored": ds.fps, "given": s_fps}})
        target = rate if s.rate is None else s.rate
        datasets.append(ds if target is None else resample_dataset(ds, target))
    if len(datasets) == 1:
        return datasets[0]
    return concatenate_datasets(datasets, [s.label for s in sources], seed=seed)


def _open_one(source: Source, representation: str | None, fps: float | None, seed: int,
              n_trajectories: int | None, build_kwargs: dict) -> Dataset:
    spec_str = source.spec
    units = build_kwargs.pop("units", None)
    names = {"landmarks": build_kwargs.pop("landmarks", None), "up": build_kwargs.pop("up", None)}
    if spec_str == "synthetic":
        from humanpred.data.synthetic.splines import synthetic_dataset

        ds = synthetic_dataset(**({"n_trajectories": n_trajectories} if n_trajectories else {}), seed=seed)
        return _with_class(ds, spec_str)
    rep = representation or "joint_angles"
    if spec_str == "synthetic-reaches":
        from humanpred.data.synthetic.reaches import synthetic_reaches

        kwargs = {"n_reaches": n_trajectories} if n_trajectories else {}
        return _with_class(synthetic_reaches(seed=seed, representation=rep, **kwargs), spec_str)
    from humanpred.data.mocap import load_dataset

    if source.whole_clips:
        build_kwargs["reaches"] = False
    return load_dataset(Path(spec_str), representation=rep, fps=fps, units=units, **names, **build_kwargs)


def _check_exists(source: Source) -> None:
    """InputError unless ``source`` is a built-in name or an existing path."""
    if source.spec not in BUILTIN and not Path(source.spec).exists():
        raise InputError(
            f"{source.label}: no such file or folder (or use one of the built-in data: {', '.join(BUILTIN)})"
        )


def _with_class(ds: Dataset, name: str) -> Dataset:
    """``ds`` with the built-in source's name as the class of trajectories that have none."""
    ds.classes = [c or name for c in ds.classes]
    return ds


__all__ = ["BUILTIN", "Source", "describe_sources", "open_dataset", "sources_from_args"]
