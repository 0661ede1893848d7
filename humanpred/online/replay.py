"""Frame streams from recorded data, for replays, tests and benchmarks: what a live source would send.

- :func:`clip_frames`: a :class:`~humanpred.data.Clip` frame by frame as {canonical landmark: world (3,)}
  (NaN where the clip has a dropout), at ``t = i / fps``.
- :func:`state_frames`: a trajectory of a Dataset (already in its reach frame) as landmark frames: the
  positions of a wrist or arm state, or, for joint angles, the joint centres by FK (so that the stream's IK
  is exercised); pass the identity reach frame to OnlinePredictor with these.
- :func:`resampled_frames`: such frames as a device at another rate would send them (the offline resampler,
  :func:`humanpred.data.resample.resample`), for ``humanpred stream --data ... --rate HZ``.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from humanpred.data.clip import Clip
from humanpred.errors import InputError
from humanpred.online.reach_frame import HEADING_LANDMARKS, IK_LANDMARKS
from humanpred.representation import ARM_JOINTS


def clip_frames(clip: Clip, start: int = 0, stop: int | None = None) -> Iterator[tuple[dict[str, np.ndarray], float]]:
    """(frame, t) for frames start..stop of ``clip``; t in seconds from the clip's first frame."""
    names = [k for k in (*IK_LANDMARKS, *HEADING_LANDMARKS) if k in clip.landmarks]
    if "wrist" not in names:
        raise InputError(f"clip {clip.name!r} has no wrist landmark; landmarks: {sorted(clip.landmarks)}")
    cols = {k: clip.joint_names.index(clip.landmarks[k]) for k in names}
    stop = clip.n_frames if stop is None else stop
    for i in range(start, stop):
        yield {k: clip.positions[i, c] for k, c in cols.items()}, i / clip.fps


def state_frames(representation: str, states: np.ndarray, fps: float, model=None
                 ) -> Iterator[tuple[dict[str, np.ndarray], float]]:
    """(frame, t) for each state (n, d) of a reach-frame trajectory."""
    s = np.asarray(states, dtype=np.float64)
    if representation == "wrist":
        pts = {"wrist": s[:, :3]}
    elif representation == "arm":
        pts = {j: s[:, 3 * k : 3 * k + 3] for k, j in enumerate(ARM_JOINTS)}
    elif representation == "joint_angles":
        from humanpred.representation import default_model

        m = model or default_model()
        P = m.frame_positions(s, IK_LANDMARKS)
        pts = {f: P[:, k] for k, f in enumerate(IK_LANDMARKS)}
    else:
        raise InputError(f"no landmark frames for {representation!r} states")
    for i in range(len(s)):
        yield {k: v[i] for k, v in pts.items()}, i / fps


def resampled_frames(frames: list[tuple[dict[str, np.ndarray], float]], fps: float, rate: float | None
                     ) -> list[tuple[dict[str, np.ndarray], float]]:
    """``frames`` (at ``fps`` Hz, from ``t`` of the first) resampled to ``rate`` Hz (anti-aliased,
    :func:`~humanpred.data.resample.resample`); ``frames`` themselves when ``rate`` is None or the same rate.

    Raises:
        InputError: a landmark has NaN (a dropout): the resampler needs finite motion.
    """
    from humanpred.data.rates import same_rate
    from humanpred.data.resample import resample

    if rate is None or not frames or same_rate(fps, rate):
        return frames
    names = list(frames[0][0])
    stacked = {k: np.stack([np.asarray(f[k], dtype=np.float64) for f, _ in frames]) for k in names}
    bad = [k for k, v in stacked.items() if not np.all(np.isfinite(v))]
    if bad:
        raise InputError(f"--rate {rate:g}: landmark(s) {', '.join(bad)} of the clip have dropouts (NaN); resampling "
                         "needs finite motion: replay it at its own rate (drop --rate)")
    out = {k: resample(v, fps, rate) for k, v in stacked.items()}
    t0 = float(frames[0][1])
    return [({k: out[k][j] for k in names}, t0 + j / float(rate)) for j in range(len(out[names[0]]))]
