"""The command-line options of a file's naming and axes, ``--landmarks`` and ``--up``, for every command that
reads mocap (:func:`add_naming_arguments`); their values are what ``landmarks=`` and ``up=`` take in Python."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from humanpred.data.loaders.axes import UP_CHOICES
from humanpred.data.loaders.landmark_map import CLI_OPTION, LANDMARK_NAMES, parse_landmarks
from humanpred.errors import InputError

LANDMARKS_HELP = (f"FILE|landmark=NAME,...: which joints (or markers) are the landmarks, over the detected naming "
                  f"scheme, e.g. wrist=RHand,elbow=RElb,shoulder=RUpArm; landmarks: {', '.join(LANDMARK_NAMES)}; "
                  "FILE: JSON or landmark=NAME lines")
UP_HELP = "the file axis pointing up: auto (default: detected from the body, with the handedness), y or z"


def landmarks_option(value: str) -> str:
    """argparse ``type`` of ``--landmarks``: checks the value (ArgumentTypeError with the reason) and keeps it."""
    try:
        parse_landmarks(value, CLI_OPTION)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return value


def add_naming_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``--landmarks FILE|landmark=NAME,...`` and ``--up auto|y|z`` to ``p`` (dest ``landmarks``, ``up``)."""
    p.add_argument(CLI_OPTION, type=landmarks_option, default=None, metavar="FILE|landmark=NAME,...",
                   help=LANDMARKS_HELP)
    p.add_argument("--up", choices=sorted(UP_CHOICES), default=None, help=UP_HELP)


def source_facts(clips: Sequence[Any]) -> dict[str, Any]:
    """How a source's files were read, for ``data info`` (JSON-serialisable): each fact -> {value: n_clips}.

    Facts: ``scheme`` (naming scheme or marker set), ``landmarks`` (``landmark=joint, ...``), ``unit``,
    ``axes``, ``fps``, and ``props`` (prop names of marker files); from each clip's ``provenance``.
    """
    facts: dict[str, dict[str, int]] = {k: {} for k in ("scheme", "landmarks", "unit", "axes", "fps", "props")}
    for c in clips:
        prov = getattr(c, "provenance", {}) or {}
        values = {"scheme": prov.get("scheme", "unknown"),
                  "landmarks": ", ".join(f"{k}={v}" for k, v in c.landmarks.items()) or "none",
                  "unit": prov.get("unit", "unknown"), "axes": prov.get("axes", "unknown"),
                  "fps": f"{c.fps:.6g} Hz", "props": ", ".join(sorted(getattr(c, "props", {}))) or "none"}
        for k, v in values.items():
            facts[k][str(v)] = facts[k].get(str(v), 0) + 1
    return facts


def source_facts_lines(facts: dict[str, Any]) -> list[str]:
    """The lines ``data info`` prints for :func:`source_facts` (a value shared by some clips says how many)."""
    total = max((sum(v.values()) for v in facts.values()), default=0)
    lines = []
    for key, label in (("scheme", "naming scheme"), ("landmarks", "landmarks"), ("unit", "unit"),
                       ("axes", "axes"), ("fps", "rate"), ("props", "props (goal candidates)")):
        for value, n in facts.get(key, {}).items():
            lines.append(f"{label}: {value}" + (f" ({n} of {total} clips)" if n != total else ""))
    return lines


__all__ = ["add_naming_arguments", "landmarks_option", "source_facts", "source_facts_lines"]
