"""The stream protocol, version 1: JSON lines, one message a line, each with a version field.

How a robot's control loop (any language) talks to ``humanpred stream --listen/--publish``
(the transport is :mod:`humanpred.online.server`):

Frames in (``--listen 127.0.0.1:PORT``: humanpred listens, clients connect and write lines)::

    {"v": 1, "type": "frame", "t": 0.0083, "landmarks": {"pelvis": [x, y, z], "wrist": [x, y, z], ...}}
    {"v": 1, "type": "frame", "t": 0.0167, "q": [17 joint angles]}       (joint-angle models only)
    {"v": 1, "type": "reset"}                                               (a new reach frame, calibration)
    {"v": 1, "type": "end"}                                                 (or close the connection)

``t`` in seconds (any origin, increasing), positions in metres in the world (z up); ``null`` for a
coordinate that was not seen (a dropout). Landmark names are those of
:data:`~humanpred.data.clip.CANONICAL_LANDMARKS`, or the names ``--landmarks`` maps to them
(:mod:`humanpred.online.names`); any other name is ignored (the server warns once per session) and a landmark a
model needs but the frame lacks is a dropout, as ``null`` is.

Out (``--publish 127.0.0.1:PORT``: humanpred listens, any number of clients connect and read lines)::

    {"v": 1, "type": "prediction", "frame": 39, "t": 0.325, "window_t": 0.325, "ok": true, "message": "",
     "states": [[...d...] x D], "variance": [D], "joints": {"wrist": [[x, y, z] x D], ...},
     "goal_posterior": [K] | null, "posterior_t": s | null, "posterior_age_s": s | null, "map_goal": i | null,
     "latency_ms": {"ik": ms, "rollout": ms, ...}, "calibrated": true, "fps": 120.0, "frame_of_reference": "reach",
     "lag_s": s, "received": n, "skipped": [[first, last], ...], "session": n}
    {"v": 1, "type": "heartbeat", "wall_s": s, "frames": n, "sessions": [n, ...]}     (every second)

and to a frame client that breaks the protocol, before its connection is closed::

    {"v": 1, "type": "error", "message": "...", "line": n}

Positions in predictions are in the reach frame (fixed at the first plausible frame, see OnlinePredictor).
Frames may come at any rate: they are resampled onto the model's grid (``fps``, the rate the model file
records; :mod:`humanpred.online.buffer`), and the prediction starts at ``window_t``, the grid time its window
ends at: ``t`` itself for a stream at or below the model's rate, a lag of two model frames before it for a
faster stream (whose low-pass needs the samples after a grid point).
``lag_s`` is the wall time from the frame's arrival to the prediction's publication; ``received`` the frame's
number among the frames of its session (from 0, in the order the client sent them), ``skipped`` the ranges of
those numbers dropped since the previous prediction to stay current (``[]`` when none were).

:func:`decode` is strict and bounded: a line of at most :data:`MAX_LINE_BYTES`, JSON nested at most
:data:`MAX_DEPTH` deep, ``"v"`` the integer 1 (not ``true``, not ``1.0``), coordinates JSON numbers or
``null`` (no strings, no booleans), integers of at most :data:`MAX_INT_DIGITS` digits, no ``NaN`` /
``Infinity`` literals, ``|t| <=`` :data:`MAX_ABS_TIME_S`. Anything else is a :class:`ProtocolError` naming
the connection, the line and the field.
"""

from __future__ import annotations

import ipaddress
import json
import re
from typing import Any

import numpy as np

from humanpred.errors import InputError

PROTOCOL_VERSION = 1
#: What a frame client may send, and what humanpred sends back.
CLIENT_TYPES = ("frame", "reset", "end")
SERVER_TYPES = ("prediction", "heartbeat", "error")
MESSAGE_TYPES = CLIENT_TYPES + SERVER_TYPES
#: Longest message line, newline included (bytes): a frame of every landmark is about 300.
MAX_LINE_BYTES = 1 << 20
#: Deepest nesting of JSON arrays and objects (a prediction's ``joints`` is 4 deep).
MAX_DEPTH = 6
#: Longest JSON integer (digits): larger ones are no coordinate or time.
MAX_INT_DIGITS = 18
#: Largest ``|t|`` (s): float64 still resolves 0.1 ms there.
MAX_ABS_TIME_S = 1e12
#: Most landmarks in one frame, most joint angles in ``q``.
MAX_LANDMARKS, MAX_Q = 64, 256

_STRINGS = re.compile(rb'"(?:[^"\\]|\\.)*"')
_BRACKETS = re.compile(rb"[^\[\]{}]")


class ProtocolError(InputError):
    """A stream message that does not follow the protocol."""


def parse_address(text: str, allow_remote: bool = False) -> tuple[str, int]:
    """``"127.0.0.1:PORT"`` -> (host, port); a non-loopback host needs ``allow_remote``."""
    host, sep, port = str(text).rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) < 65536:
        raise InputError(f"address must be HOST:PORT, e.g. 127.0.0.1:5555; got {text!r}")
    host = host.strip("[]") or "127.0.0.1"
    if host == "localhost":
        host = "127.0.0.1"
    try:
        loopback = ipaddress.ip_address(host).is_loopback
    except ValueError:
        raise InputError(f"address host must be an IP address such as 127.0.0.1; got {host!r}") from None
    if not loopback and not allow_remote:
        raise InputError(f"{host} is not a loopback address; the stream binds to 127.0.0.1 (or ::1) only")
    return host, int(port)


def _clean(o: Any) -> Any:
    """Arrays to lists, numpy scalars to Python, NaN and inf to None (JSON has no NaN)."""
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    if isinstance(o, np.generic):
        o = o.item()
    if isinstance(o, float) and not np.isfinite(o):
        return None
    return o


def encode(message: dict[str, Any]) -> bytes:
    """One message -> one line (bytes, newline-terminated); NaN -> null."""
    return (json.dumps({"v": PROTOCOL_VERSION, **_clean(message)}, allow_nan=False) + "\n").encode()


def frame_message(t: float, landmarks: dict[str, np.ndarray] | None = None, q: np.ndarray | None = None) -> bytes:
    """A frame message line (what a client sends)."""
    if (landmarks is None) == (q is None):
        raise InputError("a frame message has either landmarks or q")
    body: dict[str, Any] = {"type": "frame", "t": float(t)}
    if landmarks is not None:
        body["landmarks"] = {k: np.asarray(v, float).reshape(3) for k, v in landmarks.items()}
    else:
        body["q"] = np.asarray(q, float).reshape(-1)
    return encode(body)


def prediction_message(pred: Any, fps: float, lag_s: float | None = None, skipped: list | None = None,
                       session: int | None = None, received: int | None = None) -> bytes:
    """A :class:`~humanpred.online.Prediction` as a message line, with its lag (s), the [first, last] ranges of
    frames skipped before it, its session and its frame's received number (see the module docstring)."""
    return encode({
        "type": "prediction", "frame": pred.frame, "t": pred.t, "ok": pred.ok, "message": pred.message,
        "window_t": pred.window_t, "states": pred.states, "variance": pred.variance, "joints": pred.joints,
        "goal_posterior": pred.goal_posterior, "posterior_t": pred.posterior_t,
        "posterior_age_s": pred.posterior_age_s, "map_goal": pred.map_goal, "latency_ms": pred.latency_ms,
        "calibrated": pred.calibrated, "fps": fps, "frame_of_reference": "reach", "lag_s": lag_s,
        "received": received, "skipped": [] if skipped is None else skipped, "session": session,
    })


def error_message(message: str, line: int) -> bytes:
    """The one line a misbehaving frame client gets before its connection is closed."""
    return encode({"type": "error", "message": message, "line": int(line)})


def nesting_depth(line: bytes) -> int:
    """The deepest nesting of JSON arrays and objects in ``line`` (brackets inside strings not counted)."""
    brackets = _BRACKETS.sub(b"", _STRINGS.sub(b'""', line))
    if not brackets:
        return 0
    steps = np.frombuffer(brackets, dtype=np.uint8)
    depth = np.cumsum(np.where((steps == ord("[")) | (steps == ord("{")), 1, -1))
    return int(depth.max())


def _parse_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise ValueError(f"an integer of {len(text)} digits (at most {MAX_INT_DIGITS})")
    return int(text)


def _parse_float(text: str) -> float:
    x = float(text)
    if not np.isfinite(x):
        raise ValueError(f"the number {text[:40]} is out of float64 range")
    return x


def _parse_constant(text: str) -> None:
    raise ValueError(f"{text} is not JSON (use null for a missing value)")


def _number(x: Any) -> bool:
    return type(x) is float or type(x) is int  # bool is an int subclass: refused


def _vector(value: Any, n: int | None, where: str, limit: int = MAX_Q) -> np.ndarray:
    if type(value) is not list or (n is not None and len(value) != n) or len(value) > limit:
        size = n if n is not None else f"at most {limit}"
        raise ProtocolError(f"{where} must be a list of {size} numbers (null for a missing one)")
    bad = [x for x in value if x is not None and not _number(x)]
    if bad:
        raise ProtocolError(f"{where} must hold JSON numbers or null, got {bad[0]!r}")
    return np.array([np.nan if x is None else float(x) for x in value], dtype=np.float64)


def _loads(line: bytes | str, where: str) -> Any:
    raw = line.encode() if isinstance(line, str) else bytes(line)
    if len(raw) > MAX_LINE_BYTES:
        raise ProtocolError(f"{where}: the line has {len(raw)} bytes, more than {MAX_LINE_BYTES}")
    depth = nesting_depth(raw)
    if depth > MAX_DEPTH:
        raise ProtocolError(f"{where}: JSON nested {depth} deep, at most {MAX_DEPTH}")
    try:
        return json.loads(raw, parse_int=_parse_int, parse_float=_parse_float, parse_constant=_parse_constant)
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise ProtocolError(f"{where}: not JSON ({str(exc)[:200]})") from None


def _frame(msg: dict[str, Any], where: str) -> dict[str, Any]:
    t = msg.get("t")
    if not _number(t) or not abs(t) <= MAX_ABS_TIME_S:
        raise ProtocolError(f"{where}: field 't' must be a number of seconds, |t| <= {MAX_ABS_TIME_S:g}, "
                            f"got {str(t)[:40]}")
    if ("landmarks" in msg) == ("q" in msg):
        raise ProtocolError(f"{where}: a frame has either field 'landmarks' or field 'q'")
    out = {"v": PROTOCOL_VERSION, "type": "frame", "t": float(t)}
    if "q" in msg:
        out["q"] = _vector(msg["q"], None, f"{where}: field 'q'")
        return out
    lm = msg["landmarks"]
    if type(lm) is not dict or not lm or len(lm) > MAX_LANDMARKS:
        raise ProtocolError(f"{where}: field 'landmarks' must map 1 to {MAX_LANDMARKS} names to [x, y, z]")
    out["landmarks"] = {k: _vector(v, 3, f"{where}: field 'landmarks.{k[:40]}'") for k, v in lm.items()}
    return out


def decode(line: bytes | str, lineno: int = 0, connection: str = "", accept: tuple[str, ...] = MESSAGE_TYPES
           ) -> dict[str, Any]:
    """Parse one message line strictly (see the module docstring).

    Args:
        line: the line (bytes or text, with or without its newline).
        lineno: its number on the connection (for the messages).
        connection: how the messages name the connection (e.g. ``"127.0.0.1:40112"``).
        accept: the message types allowed here (a frame server passes :data:`CLIENT_TYPES`).

    Returns:
        The message; a frame's ``t`` a float, its landmarks {name: (3,) float64} (NaN for null), its q an array.

    Raises:
        ProtocolError: naming the connection, the line number and the field.
    """
    where = f"{connection + ' ' if connection else ''}message line {lineno}"
    msg = _loads(line, where)
    if type(msg) is not dict:
        raise ProtocolError(f"{where}: a message is a JSON object, got {type(msg).__name__}")
    v = msg.get("v")
    if type(v) is not int or v != PROTOCOL_VERSION:
        raise ProtocolError(f"{where}: field 'v' is {str(v)[:40]}; this humanpred speaks version "
                            f"{PROTOCOL_VERSION} (the integer)")
    kind = msg.get("type")
    if type(kind) is not str or kind not in accept:
        raise ProtocolError(f"{where}: field 'type' is {str(kind)[:40]!r}; expected one of {', '.join(accept)}")
    return _frame(msg, where) if kind == "frame" else msg
