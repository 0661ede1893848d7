"""Helpers every ``humanpred`` command module shares: the subcommand parser with its example, and parsing of
comma-separated vectors, method lists and counts of frames given in frames or seconds (``--horizon 1s``)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from humanpred._validation import check_finite
from humanpred.errors import InputError, UnknownNameError


def _formatter(prog: str) -> argparse.HelpFormatter:
    return argparse.RawDescriptionHelpFormatter(prog, max_help_position=32)


def _add(sub: argparse._SubParsersAction, name: str, help_: str, example: str) -> argparse.ArgumentParser:
    return sub.add_parser(
        name, help=help_, description=help_, epilog=f"example:\n  {example}", formatter_class=_formatter
    )


def _methods(text: str) -> list[str]:
    from humanpred.cli._safety import parse_methods

    return parse_methods(text)


def _parse_vector(text: str, what: str) -> np.ndarray:
    try:
        v = np.array([float(x) for x in text.split(",")])
    except ValueError:
        raise InputError(f"{what} must be comma-separated numbers, e.g. 0.4,-0.2,0.3; got {text!r}") from None
    return check_finite(what, v, fix=f"give finite numbers, got {text!r}")


@dataclass(frozen=True)
class StepsOrSeconds:
    """A count of frames given as frames (``"30"``) or as seconds (``"1s"``, ``"0.25s"``), resolved at a rate.

    ``--horizon`` and ``--at`` take it (:func:`steps_or_seconds` is the argparse ``type``); the seconds become
    frames only once the rate is known (the model's, for a horizon), with :meth:`frames`.
    """

    text: str
    flag: str = "--horizon"

    @property
    def seconds(self) -> float | None:
        """The time given, in seconds, or None when frames were given."""
        t = self.text.strip().lower()
        return float(t[:-1]) if t.endswith("s") else None

    def frames(self, fps: float | None) -> int:
        """The frame count at ``fps`` Hz: ``round(seconds * fps)``, or the frames given (no rate needed)."""
        seconds = self.seconds
        if seconds is None:
            return int(self.text.strip())
        if not fps:
            raise InputError(f"{self.flag} {self.text} is in seconds, but the frame rate is not known (a model "
                             "without a stored rate); give it in frames")
        return int(round(seconds * float(fps)))

    def describe(self, fps: float | None) -> str:
        """E.g. ``30 steps (1 s)``."""
        n = self.frames(fps)
        return f"{n} steps ({n / fps:.4g} s)" if fps else f"{n} steps"


def steps_or_seconds(flag: str = "--horizon") -> Callable[[str], StepsOrSeconds]:
    """The argparse ``type`` of ``flag``: a frame count ("30") or seconds ("1s"); anything else is a usage error
    (argparse's ``ArgumentTypeError``, exit status 2) that says what to give."""

    def parse(text: str) -> StepsOrSeconds:
        value = StepsOrSeconds(str(text), flag)
        t = value.text.strip().lower()
        try:
            number = float(t[:-1]) if t.endswith("s") else int(t)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number of frames (e.g. 30) or of seconds (e.g. 1s), "
                                             f"got {text!r}") from None
        if not np.isfinite(number):
            raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
        return value

    return parse


def trajectory_index(names: list[str], which: str | None) -> int:
    """The index of ``--trajectory`` (a name or an index; None: 0) among ``names``."""
    if which is None:
        return 0
    if which in names:
        return names.index(which)
    try:
        k = int(which)
        names[k]
    except (ValueError, IndexError):
        raise UnknownNameError("trajectory", which, names) from None
    return k


def duration_text(seconds: float) -> str:
    """An estimated duration for a help text or a progress line: "40 s", "3 min"."""
    return f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.0f} min"
