"""A user's name map for a skeleton no scheme knows: ``landmarks=`` in Python, ``--landmarks`` on the command line.

One value, three spellings:

* a mapping ``{"wrist": "RHand", "elbow": "RElb", ...}`` (Python);
* ``"wrist=RHand,elbow=RElb"`` (``--landmarks landmark=NAME,...``);
* a file path: JSON (``{"wrist": "RHand"}``) or lines ``landmark=NAME`` / ``landmark NAME`` (``#`` comments).

Given entries replace what the naming scheme found; the rest of the scheme's landmarks stay. A joint name is
matched exactly, else ignoring case, separators and a ``namespace:`` prefix. When a clip lacks landmarks a
representation needs, :class:`MissingLandmarksError` lists the joints found, the landmarks needed, the
closest candidates (:mod:`difflib`) and the ``--landmarks`` line that would fix it.
"""

from __future__ import annotations

import difflib
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

from humanpred.data.loaders.names import normalise
from humanpred.errors import InputError

#: the landmarks a map may name (:data:`humanpred.data.clip.CANONICAL_LANDMARKS`)
LANDMARK_NAMES = ("pelvis", "thorax", "shoulder", "elbow", "wrist", "lhip", "rhip", "lshoulder")
#: the command-line option of the same value
CLI_OPTION = "--landmarks"
#: words a joint of each landmark's name tends to contain (for the closest candidates of a missing one)
_HINTS: dict[str, tuple[str, ...]] = {
    "pelvis": ("pelvis", "hips", "hip", "root", "asis", "spinebase"),
    "thorax": ("neck", "thorax", "chest", "clav", "c7", "ij", "sternum"),
    "shoulder": ("rightupperarm", "ruarm", "rightarm", "ruparm", "rsho", "acromion"),  # a "shoulder" bone: clavicle
    "elbow": ("rightelbow", "relbow", "rightforearm", "rightlowerarm", "relb", "rfarm"),
    "wrist": ("rightwrist", "rwrist", "righthand", "rhand", "rwra"),
    "lshoulder": ("leftupperarm", "luarm", "leftarm", "luparm", "lsho"),
    "rhip": ("righthip", "rhip", "rightupleg", "rightupperleg", "rthigh", "rasi"),
    "lhip": ("lefthip", "lhip", "leftupleg", "leftupperleg", "lthigh", "lasi"),
}

LandmarkMap = Mapping[str, str] | str | os.PathLike[str] | None


class MissingLandmarksError(InputError):
    """A clip lacks landmarks a representation needs; the message says which and how to name them."""


def parse_landmarks(value: LandmarkMap, what: str = "landmarks") -> dict[str, str] | None:
    """``value`` as a landmark -> joint name dict (None stays None); the parser of ``--landmarks`` too.

    Raises:
        InputError: an entry without ``=``, an unknown landmark (the message lists them), an unreadable file.
    """
    if value is None:
        return None
    if isinstance(value, Mapping):
        pairs = [(str(k), str(v)) for k, v in value.items()]
    else:
        text = os.fspath(value)
        path = Path(text)
        if "=" not in text and path.is_file():
            pairs = _read_map_file(path, what)
        elif "=" in text:
            pairs = [_pair(item, what) for item in text.split(",") if item.strip()]
        else:
            raise InputError(f"{what} {text!r}: not a file, and not landmark=NAME,... (e.g. wrist=RHand,elbow=RElb)")
    out: dict[str, str] = {}
    for lm, joint in pairs:
        if lm not in LANDMARK_NAMES:
            raise InputError(f"{what}: unknown landmark {lm!r}; landmarks are {', '.join(LANDMARK_NAMES)}")
        out[lm] = joint
    return out


def _pair(item: str, what: str) -> tuple[str, str]:
    lm, sep, joint = item.partition("=")
    if not sep or not lm.strip() or not joint.strip():
        raise InputError(f"{what}: {item.strip()!r} is not landmark=NAME (e.g. wrist=RHand)")
    return lm.strip().lower(), joint.strip()


def _read_map_file(path: Path, what: str) -> list[tuple[str, str]]:
    """The pairs of a JSON object file or of ``landmark=NAME`` / ``landmark NAME`` lines."""
    text = path.read_text(encoding="utf-8", errors="replace")
    if text.lstrip().startswith("{"):
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"{what} file {path}: not valid JSON ({exc})") from None
        return [(str(k).lower(), str(v)) for k, v in data.items()]
    pairs = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if line:
            pairs.append(_pair(line if "=" in line else "=".join(line.split(None, 1)), what))
    return pairs


def apply_landmarks(joint_names: Sequence[str], detected: Mapping[str, str], given: LandmarkMap,
                    source: object = "") -> dict[str, str]:
    """``detected`` (a naming scheme's landmarks) with the entries of ``given`` put over it.

    A given joint name is matched exactly, else by :func:`~humanpred.data.loaders.names.normalise`;
    InputError naming the closest joints when it is not in the file.
    """
    parsed = parse_landmarks(given)
    out = dict(detected)
    if not parsed:
        return out
    by_norm = {normalise(j): j for j in joint_names}
    for lm, joint in parsed.items():
        found = joint if joint in joint_names else by_norm.get(normalise(joint))
        if found is None:
            close = difflib.get_close_matches(joint, list(joint_names), n=3, cutoff=0.4)
            raise InputError(f"{source}: {CLI_OPTION} {lm}={joint}: no joint {joint!r} in the file"
                             + (f"; closest: {', '.join(close)}" if close else "")
                             + f" ({len(joint_names)} joints: {_some(joint_names)})")
        out[lm] = found
    return out


def closest_joints(landmark: str, joint_names: Sequence[str], n: int = 3) -> list[str]:
    """The ``n`` joint names most like ``landmark`` (difflib ratio against the landmark's usual words)."""
    hints = _HINTS.get(landmark, (landmark,))
    want_left = landmark.startswith("l")  # lshoulder, lhip; the others are the right side's or the trunk's
    scored = []
    for j in joint_names:
        key = normalise(j)
        score = max(difflib.SequenceMatcher(None, key, h).ratio() + (0.3 if h in key else 0.0) for h in hints)
        if key.startswith("left" if not want_left else "right"):
            score -= 0.5
        scored.append((score, j))
    return [j for s, j in sorted(scored, key=lambda t: -t[0])[:n] if s > 0.45]


def _some(names: Sequence[str], limit: int = 40) -> str:
    more = f", ... ({len(names) - limit} more)" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more


def missing_landmarks_message(source: object, joint_names: Sequence[str], landmarks: Mapping[str, str],
                              needed: Sequence[str], scheme: str = "", purpose: str = "") -> str:
    """The text of :class:`MissingLandmarksError` (see the module docstring)."""
    missing = [lm for lm in needed if lm not in landmarks]
    guesses = {lm: closest_joints(lm, joint_names) for lm in missing}
    fix = ",".join(f"{lm}={g[0]}" if g else f"{lm}=NAME" for lm, g in guesses.items())
    cands = "; ".join(f"{lm}: {', '.join(g) or 'none'}" for lm, g in guesses.items())
    scheme_text = f" (naming scheme: {scheme})" if scheme else ""
    return (f"{source}: no landmark(s) {', '.join(missing)}{scheme_text}; {purpose or 'needed'}: {', '.join(needed)}. "
            f"Joints found ({len(joint_names)}): {_some(joint_names)}. Closest candidates: {cands}. "
            f"Name them with {CLI_OPTION} {fix} (Python: landmarks={{...}}), or a file of landmark=NAME lines")


def require_landmarks(clips: Sequence, needed: Sequence[str], purpose: str = "") -> None:
    """MissingLandmarksError when no clip of ``clips`` (objects with ``landmarks``, ``joint_names``, ``source``)
    has every landmark of ``needed``; the message is about the first clip."""
    if not clips or any(all(lm in c.landmarks for lm in needed) for c in clips):
        return
    c = clips[0]
    scheme = getattr(c, "provenance", {}).get("scheme", "")
    raise MissingLandmarksError(missing_landmarks_message(c.source or c.name, c.joint_names, c.landmarks, needed,
                                                          scheme, purpose))


__all__ = ["CLI_OPTION", "LANDMARK_NAMES", "LandmarkMap", "MissingLandmarksError", "apply_landmarks",
           "closest_joints", "missing_landmarks_message", "parse_landmarks", "require_landmarks"]
