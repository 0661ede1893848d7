"""A stream's landmark names: the names a client or an LSL stream uses -> the canonical landmarks.

``humanpred stream --landmarks FILE|landmark=NAME,...`` (``landmarks=`` in Python) is the option the file
loaders take (:mod:`humanpred.data.loaders.landmark_map`: a mapping, ``wrist=RHand,elbow=RElb``, or a file
of such lines / JSON). For ``--listen`` it renames the keys of each frame's ``landmarks``; for ``--lsl`` the
stems of the channel labels (``RHand_x``, ``RHand_y``, ``RHand_z`` -> the wrist). A name is matched exactly,
else ignoring case, separators and a ``namespace:`` prefix, as in files. The rule for every other name is
the protocol's one (:mod:`humanpred.online.protocol`): a canonical name
(:data:`~humanpred.data.clip.CANONICAL_LANDMARKS`) is that landmark, unless the map names another joint for
it (then the mapped name wins); any other name is ignored, with one warning per session.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from humanpred.data.clip import CANONICAL_LANDMARKS
from humanpred.data.loaders.landmark_map import CLI_OPTION, LandmarkMap, parse_landmarks
from humanpred.data.loaders.names import normalise

#: Distinct incoming names whose landmark is remembered (a client may send any number of names).
MAX_CACHED_NAMES = 1024


class StreamNames:
    """Incoming names -> canonical landmark names (see the module docstring).

    Args:
        landmarks: the ``--landmarks`` value (landmark -> incoming name), or None: canonical names only.
    """

    def __init__(self, landmarks: LandmarkMap = None) -> None:
        self.map: dict[str, str] = parse_landmarks(landmarks, CLI_OPTION) or {}
        self._exact = {name: lm for lm, name in self.map.items()}
        self._norm = {normalise(name): lm for lm, name in self.map.items()}
        self._cache: dict[str, str | None] = {}

    def __bool__(self) -> bool:
        return bool(self.map)

    def mapped(self, name: str) -> str | None:
        """The landmark the map gives ``name`` (exactly or normalised), else None."""
        if name in self._exact:
            return self._exact[name]
        if name not in self._cache:
            if len(self._cache) >= MAX_CACHED_NAMES:
                self._cache.clear()
            self._cache[name] = self._norm.get(normalise(name))
        return self._cache[name]

    def landmark(self, name: str) -> str | None:
        """The landmark ``name`` stands for: the map's, else a canonical name not mapped elsewhere, else None."""
        lm = self.mapped(name)
        if lm is not None:
            return lm
        return name if name in CANONICAL_LANDMARKS and name not in self.map else None

    def rename(self, frame: Mapping[str, Any]) -> dict[str, Any]:
        """A frame's ``landmarks`` with the map's names turned into landmarks; other names are kept as they
        are (the frame rules ignore the non-canonical ones and warn once); a canonical name the map gives to
        another joint is renamed so that it is ignored (and warned about) too."""
        if not self.map:
            return dict(frame)
        out: dict[str, Any] = {}
        for k, v in frame.items():
            lm = self.mapped(str(k))
            if lm is not None:
                out[lm] = v
            elif k in self.map:  # a canonical name the map gives to another joint: not this landmark
                out.setdefault(f"{k} (--landmarks maps {k} to {self.map[k]})", v)
            else:
                out.setdefault(k, v)
        return out


__all__ = ["MAX_CACHED_NAMES", "StreamNames"]
