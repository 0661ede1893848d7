"""Lab Streaming Layer (LSL) input and output for ``humanpred stream --lsl NAME / --publish-lsl NAME``.

Mocap systems publish over LSL (Vicon, OptiTrack, Qualisys and Xsens have LSL apps). Needs the optional
extra ``pip install "humanpred[lsl]"`` (pylsl, which bundles liblsl).

**Input** (:class:`LSLFrames`): a stream named NAME of landmark positions, 3 channels per landmark, in metres
(world, z up). The channel labels (``<desc><channels><channel><label>``) name them ``<landmark>_x``,
``<landmark>_y``, ``<landmark>_z`` with the canonical landmark names (``wrist_x``, ...), or with the names
``--landmarks`` maps to landmarks (``--landmarks wrist=RHand`` reads ``RHand_x``, ``RHand_y``, ``RHand_z``:
:mod:`humanpred.online.names`); labels of other names are ignored, as in the socket protocol. NaN is a
dropout. Each sample's time is its LSL timestamp plus
the inlet's clock offset (``time_correction()``), so the frames are on this machine's LSL clock.

**Output** (:class:`LSLPredictions`): a stream named NAME of type ``Prediction``, one sample per prediction,
``3 D + K + 1`` float64 channels: the predicted wrist positions of the D steps (reach frame, metres) as
``wrist_x_1, wrist_y_1, wrist_z_1, ..., wrist_z_D``, then the K goal probabilities ``goal_p_1 .. goal_p_K``,
then ``ok`` (1 or 0); NaN where there is no value. The layout is in the stream's description
(``<desc><channels>`` with label and unit, and ``<desc><humanpred>`` with D, K and the reach frame).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from humanpred.data.clip import CANONICAL_LANDMARKS
from humanpred.data.loaders.landmark_map import CLI_OPTION
from humanpred.errors import InputError, MissingDependencyError
from humanpred.online.names import StreamNames
from humanpred.online.server import Batch, Inbound

LSL_INSTALL = 'pip install "humanpred[lsl]"  (or pip install pylsl)'
_AXES = ("x", "y", "z")


def _pylsl() -> Any:
    try:
        import pylsl
    except ImportError:
        raise MissingDependencyError(f"--lsl and --publish-lsl need the Lab Streaming Layer: {LSL_INSTALL}") from None
    return pylsl


def channel_layout(labels: list[str], names: StreamNames | None = None) -> dict[str, np.ndarray]:
    """Landmark -> the (3,) channel indices of its x, y, z from ``<name>_<axis>`` labels, the name a canonical
    landmark or one that ``names`` (``--landmarks``) maps to a landmark (the mapped name wins); channels of other
    names are left out. InputError when no landmark has all three."""
    names = names or StreamNames()
    found: dict[bool, dict[str, dict[str, int]]] = {True: {}, False: {}}  # mapped? -> landmark -> axis -> channel
    for i, lab in enumerate(labels):
        stem, _, axis = str(lab).rpartition("_")
        if axis.lower() not in _AXES or not stem:
            continue
        lm = names.mapped(stem)
        by_map = lm is not None
        lm = lm or names.landmark(stem.lower())
        if lm is not None:
            found[by_map].setdefault(lm, {}).setdefault(axis.lower(), i)
    layout = {k: np.array([a[x] for x in _AXES]) for by_map in (False, True) for k, a in found[by_map].items()
              if all(x in a for x in _AXES)}  # a mapped landmark's channels replace its canonical ones
    if not layout:
        hint = f" (with {CLI_OPTION} {','.join(f'{k}={v}' for k, v in names.map.items())})" if names else ""
        raise InputError(f"no LSL channel labels of the form <landmark>_x/_y/_z for the landmarks "
                         f"{', '.join(CANONICAL_LANDMARKS)}{hint}; got {', '.join(map(str, labels[:12]))}; name "
                         f"the landmarks with {CLI_OPTION} landmark=NAME,... (NAME_x, NAME_y, NAME_z)")
    return layout


def _labels(info: Any) -> list[str]:
    ch = info.desc().child("channels").child("channel")
    labels = []
    for _ in range(info.channel_count()):
        labels.append(ch.child_value("label"))
        ch = ch.next_sibling()
    return labels


class LSLFrames:
    """Frames from the LSL stream ``name`` (see the module docstring).

    Args:
        name: the stream's name.
        timeout_s: how long to look for it.
        names: the landmark names of the channel labels (``--landmarks``), None: the canonical names.
    """

    def __init__(self, name: str, timeout_s: float = 10.0, names: StreamNames | None = None) -> None:
        pylsl = _pylsl()
        found = pylsl.resolve_byprop("name", name, minimum=1, timeout=timeout_s)
        if not found:
            raise InputError(f"no LSL stream named {name!r} found in {timeout_s:g} s; is the mocap app streaming?")
        self.inlet = pylsl.StreamInlet(found[0], max_buflen=10)
        self.layout = channel_layout(_labels(self.inlet.info()), names)
        self.name = name
        self.offset = self.inlet.time_correction(timeout=timeout_s)
        self.last_sample = time.perf_counter()
        self._n = 0

    def turn(self, timeout_s: float = 0.05) -> Batch:
        """The frames that arrived (waiting up to ``timeout_s``), as messages of session 1."""
        chunk, stamps = self.inlet.pull_chunk(timeout=timeout_s, max_samples=4096)
        arrival = time.perf_counter()
        if stamps:
            self.last_sample = arrival
            self.offset = self.inlet.time_correction(timeout=0.0)
        out: Batch = []
        for x, t in zip(chunk, stamps, strict=True):
            x = np.asarray(x, dtype=np.float64)
            self._n += 1
            lm = {k: x[c] for k, c in self.layout.items()}
            out.append(Inbound({"v": 1, "type": "frame", "t": float(t) + self.offset, "landmarks": lm}, arrival,
                               self._n, 1))
        return out

    def close(self) -> None:
        self.inlet.close_stream()


class LSLPredictions:
    """An LSL outlet of predictions (see the module docstring for the channel layout).

    Args:
        name: the stream's name; horizon: D; n_goals: K (0 without goals); fps: the model's rate (Hz).
    """

    def __init__(self, name: str, horizon: int, n_goals: int, fps: float) -> None:
        pylsl = _pylsl()
        self.D, self.K = int(horizon), int(n_goals)
        n = 3 * self.D + self.K + 1
        info = pylsl.StreamInfo(name, "Prediction", n, pylsl.IRREGULAR_RATE, pylsl.cf_double64, f"humanpred-{name}")
        channels = info.desc().append_child("channels")
        labels = [f"wrist_{a}_{s + 1}" for s in range(self.D) for a in _AXES]
        labels += [f"goal_p_{k + 1}" for k in range(self.K)] + ["ok"]
        for lab in labels:
            c = channels.append_child("channel")
            c.append_child_value("label", lab)
            c.append_child_value("unit", "m" if lab.startswith("wrist") else "probability" if lab != "ok" else "")
        meta = info.desc().append_child("humanpred")
        for k, v in (("horizon", self.D), ("goals", self.K), ("fps", fps), ("frame_of_reference", "reach")):
            meta.append_child_value(k, str(v))
        self.outlet = pylsl.StreamOutlet(info)
        self.n_channels = n

    def sample(self, pred: Any) -> np.ndarray:
        """One prediction as the stream's (3 D + K + 1,) sample."""
        x = np.full(self.n_channels, np.nan)
        if pred.ok:
            x[: 3 * self.D] = np.asarray(pred.joints["wrist"], dtype=np.float64).reshape(-1)[: 3 * self.D]
        if self.K and pred.goal_posterior is not None:
            x[3 * self.D : 3 * self.D + self.K] = pred.goal_posterior
        x[-1] = float(pred.ok)
        return x

    def __call__(self, pred: Any, line: bytes) -> None:
        """A StreamSessions sink: push the prediction's sample."""
        self.outlet.push_sample(self.sample(pred).tolist())

    def close(self) -> None:
        del self.outlet
