"""Frame rates: when two rates are one rate, how a rate is printed, and which sources store their own rate.

One rule for every check: rates equal within :data:`RATE_RTOL` relative are the same rate. A CMU-style BVH
with ``Frame Time: .0083333`` is 120.0005 Hz; it is a 120 Hz recording written with 5 significant digits,
and a 120 Hz model takes it without resampling. Messages print rates with :func:`format_rate`, which keeps
enough digits to show such a difference (``120.0005 Hz``, not ``120 Hz``).

``--fps`` gives the rate of a source that stores none (text/CSV, humoro HDF5, an AMC file without a
``_<fps>`` suffix in its name). A source that stores its own rate (BVH ``Frame Time``, C3D ``POINT:RATE``,
an HDM05 AMC name, a saved dataset, the built-in data) refuses ``--fps`` unless ``override_fps`` relabels
its frames on purpose; ``rate=`` (``--rate``) resamples instead (:mod:`humanpred.data.resample`).
"""

from __future__ import annotations

import os
from pathlib import Path

from humanpred.errors import InputError

#: Rates equal within this relative tolerance are one rate (a file's rounded frame time, e.g. 0.0083333 s).
RATE_RTOL = 1e-3

#: Suffixes of files that always store a frame rate.
_RATE_SUFFIXES = (".bvh", ".c3d", ".npz")


def same_rate(a: float, b: float) -> bool:
    """True when frame rates ``a`` and ``b`` (Hz) are one rate: ``|a - b| <= RATE_RTOL * max(|a|, |b|)``."""
    a, b = float(a), float(b)
    return abs(a - b) <= RATE_RTOL * max(abs(a), abs(b))


def format_rate(fps: float) -> str:
    """``fps`` as text with the digits that tell it from a neighbour: 120 -> ``120 Hz``, 120.00048 ->
    ``120.0005 Hz``."""
    return f"{float(fps):.7g} Hz"


def stores_rate(spec: str | os.PathLike[str]) -> bool:
    """True when the source ``spec`` (a built-in name or a path) stores its own frame rate.

    Files: BVH, C3D and saved datasets (.npz) store one; an AMC file does when its name ends in ``_<fps>``
    (HDM05). A folder stores one when its motion files do (AMC files all named with a rate, or any BVH / C3D).
    Text/CSV and humoro HDF5 files do not.
    """
    from humanpred.data.loaders.asf_amc import fps_from_name

    text = os.fspath(spec)
    path = Path(text)
    if not path.exists():  # a built-in name: its generator sets the rate
        return True
    if path.is_file():
        suffix = path.suffix.lower()
        return suffix in _RATE_SUFFIXES or (suffix == ".amc" and fps_from_name(path.stem) is not None)
    amc = [p for p in path.rglob("*.amc") if p.is_file()]
    if amc:
        return all(fps_from_name(p.stem) is not None for p in amc)
    return any(p.suffix.lower() in (".bvh", ".c3d") for p in path.rglob("*") if p.is_file())


def fps_for_source(spec: str | os.PathLike[str], fps: float | None, override_fps: bool, label: str) -> float | None:
    """The ``fps`` to give the loader of ``spec``: ``fps`` itself, or None when it is not given.

    Raises:
        InputError: ``fps`` is given for a source that stores its own rate and ``override_fps`` is False; the
            message says to drop ``--fps``, resample with ``--rate``, or relabel with ``--override-fps``.
    """
    if fps is None:
        return None
    if stores_rate(spec) and not override_fps:
        raise InputError(
            f"{label} stores its own frame rate, and --fps {fps:g} would relabel its frames: drop --fps (it is for "
            f"sources without a rate: text/CSV, humoro HDF5), pass --rate {fps:g} to resample the motion to "
            f"{format_rate(fps)}, or --override-fps to relabel the frames as {format_rate(fps)} on purpose"
        )
    return float(fps)


def check_same_rate(fps: float, fps_ref: float, what: str, ref: str) -> None:
    """InputError unless ``fps`` and ``fps_ref`` are one rate (:func:`same_rate`); the message names both and
    says how to resample."""
    if not same_rate(fps, fps_ref):
        raise InputError(
            f"{what} is at {format_rate(fps)} but {ref} is at {format_rate(fps_ref)}: resample one of them "
            f"(--rate {float(fps_ref):g})"
        )


__all__ = ["RATE_RTOL", "check_same_rate", "format_rate", "fps_for_source", "same_rate", "stores_rate"]
