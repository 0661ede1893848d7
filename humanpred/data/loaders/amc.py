"""Acclaim AMC motion files (HDM05, CMU): per frame, each segment's dof values, read against an ASF skeleton.

See :mod:`humanpred.data.loaders.asf_amc` for the conventions (units, axes, joint names) and the loader.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from humanpred.data.loaders.asf import Skeleton, parse_floats, read_text_lines
from humanpred.errors import ParseError


@dataclass
class Motion:
    """A parsed AMC file: per segment, (n_frames, n_dofs) values as in the file (degrees or radians)."""

    values: dict[str, np.ndarray]
    n_frames: int
    angle_unit: str
    path: str = ""


_INT_RE = re.compile(r"^\d+$")


def parse_amc(path: str | os.PathLike[str], skeleton: Skeleton) -> Motion:
    """Parse an AMC motion file against ``skeleton``.

    Every frame must give every segment that has dofs (``:FULLY-SPECIFIED``) with the skeleton's
    number of values. Raises ParseError (file and line) on an unknown bone, a wrong value count, a
    non-numeric value, a missing segment, an empty or truncated file.
    """
    path = Path(path)
    lines = read_text_lines(path)
    layout = skeleton.dof_layout()
    angle_unit = skeleton.angle_unit
    frames: list[dict[str, list[float]]] = []
    frame_lines: list[int] = []
    current: dict[str, list[float]] | None = None

    def close_frame(lineno: int) -> None:
        if current is None:
            return
        missing = [s for s in layout if s not in current]
        if missing:
            raise ParseError(
                path,
                f"frame {len(frames)} (from line {frame_lines[-1]}) lacks {', '.join(missing)} (truncated?)",
                lineno,
            )
        frames.append(current)

    for lineno, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith(":"):
            if frames or current is not None:
                raise ParseError(path, f"header keyword {line!r} after the first frame", lineno)
            kw = line.upper()
            if kw.startswith(":DEG"):
                angle_unit = "deg"
            elif kw.startswith(":RAD"):
                angle_unit = "rad"
            continue
        tokens = line.split()
        if len(tokens) == 1 and _INT_RE.match(tokens[0]):
            close_frame(lineno)
            current = {}
            frame_lines.append(lineno)
            continue
        if current is None:
            raise ParseError(path, f"{tokens[0]!r} before the first frame number", lineno)
        seg = tokens[0]
        if seg not in layout:
            if seg in skeleton.bones:
                raise ParseError(path, f"bone {seg!r} has no dofs in the skeleton but has values here", lineno)
            raise ParseError(path, f"unknown bone {seg!r} (not in {skeleton.path or 'the skeleton'})", lineno)
        if seg in current:
            raise ParseError(path, f"bone {seg!r} given twice in one frame", lineno)
        current[seg] = list(parse_floats(path, lineno, tokens[1:], len(layout[seg]), f"bone {seg!r}"))
    close_frame(len(lines))
    if not frames:
        raise ParseError(path, "no frames (empty or truncated AMC file)", len(lines))
    values = {
        seg: np.array([f[seg] for f in frames], dtype=np.float64).reshape(len(frames), len(dofs))
        for seg, dofs in layout.items()
    }
    return Motion(values=values, n_frames=len(frames), angle_unit=angle_unit, path=str(path))
