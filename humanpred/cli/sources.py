"""The data-source options shared by ``fit``, ``evaluate``, ``demo`` and ``reproduce``.

``--data PATH`` (reaching clips, segmented into reaches) and ``--clips PATH`` (whole clips, windows over
each clip) repeat and mix; ``--test-data`` / ``--test-clips`` likewise give a separate test set. All the
sources of one set must share the frame rate (``--rate HZ`` resamples every source to one) and the
representation; each keeps its standard split by actor. ``--override-fps`` lets ``--fps`` relabel a source
that stores its own rate (refused otherwise: :func:`humanpred.data.rates.fps_for_source`).
"""

from __future__ import annotations

import argparse
from dataclasses import replace

from humanpred.data.loaders.naming_options import add_naming_arguments
from humanpred.data.sources import Source, sources_from_args
from humanpred.errors import InputError

DATA_HELP = ("reaching data, segmented into reaches: synthetic | synthetic-reaches | PATH (dataset .npz, ASF/AMC "
             "folder or class folder, BVH, HDF5, CSV); repeat for several sources")
CLIPS_HELP = ("whole clips, one trajectory per clip (motions that are not reaches, e.g. the classes of "
              "hdm05_more): PATH; repeatable, mixes with --data")


class AppendSource(argparse.Action):
    """``append`` whose default stays a plain string: the first use replaces it with [value], later ones append.

    So ``args.data`` is the default (e.g. ``"synthetic-reaches"``) when the option is not given, and a list of
    what was given otherwise.
    """

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        current = getattr(namespace, self.dest, None)
        setattr(namespace, self.dest, [*current, values] if isinstance(current, list) else [values])


def add_source_arguments(p: argparse.ArgumentParser, default: str | None = None, test: bool = False) -> None:
    """Add ``--data`` / ``--clips`` (``--data`` defaults to ``default``, used when neither is given) and, with
    ``test``, ``--test-data`` / ``--test-clips``."""
    dflt = f" (default {default})" if default else ""
    p.add_argument("--data", action=AppendSource, default=default, metavar="PATH", help=DATA_HELP + dflt)
    p.add_argument("--clips", action="append", default=None, metavar="PATH", help=CLIPS_HELP)
    p.add_argument("--units", default=None, metavar="NAME|METRES_PER_UNIT",
                   help="length unit of the mocap files: m, cm, mm, inch, cmu or metres per file unit (default: "
                        "detected per file)")
    add_rate_arguments(p)
    add_naming_arguments(p)
    if test:
        p.add_argument("--test-data", action="append", default=None, metavar="PATH",
                       help="test on these reaches (repeatable) and train on all of --data/--clips")
        p.add_argument("--test-clips", action="append", default=None, metavar="PATH",
                       help="test on these whole clips (repeatable), as --test-data")


def add_rate_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``--rate HZ`` (resample every source before windowing) and ``--override-fps``."""
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="resample the data to this frame rate before windowing (anti-aliased: zero-phase low-pass, "
                        "cubic spline); data already at it within 0.1%% is used untouched (default: its own rate)")
    add_override_fps(p)


def add_override_fps(p: argparse.ArgumentParser) -> None:
    """Add ``--override-fps`` (``--fps`` may relabel a source that stores its own rate)."""
    p.add_argument("--override-fps", action="store_true",
                   help="let --fps relabel the frames of a source that stores its own rate (BVH, C3D, HDM05 AMC, "
                        "dataset .npz); without it such a source refuses --fps (resample with --rate instead)")


def sources(args: argparse.Namespace, test: bool = False) -> list[Source] | str | None:
    """The training (or, with ``test``, the test) sources of parsed options.

    A single ``--data`` source is returned as its string (a spec ``open_dataset`` takes); several, any
    ``--clips``, or any ``--units`` / ``--rate`` / ``--override-fps``, as a list of
    :class:`~humanpred.data.sources.Source` carrying those options. ``None`` when ``test`` and no
    test source is given; InputError when no training source is given and the command has no default.
    """
    data = getattr(args, "test_data" if test else "data", None)
    clips = getattr(args, "test_clips" if test else "clips", None)
    if isinstance(data, str):  # the command's default, not given on the command line
        data = None if clips else [data]
    if not data and not clips:
        if test:
            return None
        raise InputError("no training data: pass --data PATH (reaching clips) and/or --clips PATH (whole clips), "
                         "or --data synthetic-reaches for the built-in data")
    units = getattr(args, "units", None)
    rate, override = getattr(args, "rate", None), bool(getattr(args, "override_fps", False))
    names = {"landmarks": getattr(args, "landmarks", None), "up": getattr(args, "up", None)}
    if data and len(data) == 1 and not clips and units is None and rate is None and not override \
            and not any(names.values()):
        return data[0]
    return [replace(s, units=units, rate=rate, override_fps=override, **names) for s in sources_from_args(data, clips)]


def input_paths(args: argparse.Namespace) -> list[str]:
    """Every data path the parsed options read (training and test, reaching and whole-clip sources), for the
    output-safety check (:func:`humanpred._io.check_outputs`); built-in names are in the list too (harmless)."""
    out: list[str] = []
    for dest in ("data", "clips", "test_data", "test_clips"):
        value = getattr(args, dest, None)
        out += [value] if isinstance(value, str) else list(value or [])
    return out
