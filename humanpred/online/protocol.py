"""The stream protocol: JSON lines over a local TCP socket, one message a line, each with a version field.

How a robot's control loop (any language) talks to ``humanpred stream --listen/--publish``:

Frames in (``--listen 127.0.0.1:PORT``: humanpred listens, the client connects and writes lines)::

    {"v": 1, "type": "frame", "t": 0.0083, "landmarks": {"pelvis": [x, y, z], "wrist": [x, y, z], ...}}
    {"v": 1, "type": "frame", "t": 0.0167, "q": [17 joint angles]}       (joint-angle models only)
    {"v": 1, "type": "reset"}                                               (a new reach frame, calibration)
    {"v": 1, "type": "end"}                                                 (or close the connection)

``t`` in seconds (any origin, increasing), positions in metres in the world (z up); ``null`` for a
coordinate that was not seen (a dropout). Predictions out (``--publish 127.0.0.1:PORT``: humanpred
listens, any number of clients connect and read lines)::

    {"v": 1, "type": "prediction", "frame": 39, "t": 0.325, "ok": true, "message": "",
     "states": [[...d...] x D], "variance": [D], "joints": {"wrist": [[x, y, z] x D], ...},
     "goal_posterior": [K] | null, "posterior_t": s | null, "posterior_age_s": s | null, "map_goal": i | null,
     "latency_ms": {"ik": ms, "rollout": ms, ...}, "calibrated": true, "fps": 120.0, "frame_of_reference": "reach"}

Positions in predictions are in the reach frame (fixed at the first frame, see OnlinePredictor). A message
of another version, or a line that is not one JSON object of a known type, is a :class:`ProtocolError`
naming the line and the field. Sockets bind to loopback addresses only unless ``allow_remote=True``.
"""

from __future__ import annotations

import ipaddress
import json
import socket
import threading
from collections.abc import Iterator
from typing import Any

import numpy as np

from humanpred.errors import InputError

PROTOCOL_VERSION = 1
MESSAGE_TYPES = ("frame", "reset", "end", "prediction")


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


def prediction_message(pred: Any, fps: float) -> bytes:
    """A :class:`~humanpred.online.Prediction` as a message line."""
    return encode({
        "type": "prediction", "frame": pred.frame, "t": pred.t, "ok": pred.ok, "message": pred.message,
        "window_t": pred.window_t, "states": pred.states, "variance": pred.variance, "joints": pred.joints,
        "goal_posterior": pred.goal_posterior, "posterior_t": pred.posterior_t,
        "posterior_age_s": pred.posterior_age_s, "map_goal": pred.map_goal, "latency_ms": pred.latency_ms,
        "calibrated": pred.calibrated, "fps": fps, "frame_of_reference": "reach",
    })


def _vector(value: Any, n: int | None, where: str) -> np.ndarray:
    if not isinstance(value, list) or (n is not None and len(value) != n):
        raise ProtocolError(f"{where} must be a list of {n or 'some'} numbers (null for a missing one)")
    try:
        return np.array([np.nan if x is None else float(x) for x in value])
    except (TypeError, ValueError):
        raise ProtocolError(f"{where} must hold numbers or null") from None


def decode(line: bytes | str, lineno: int = 0) -> dict[str, Any]:
    """Parse one message line; a frame's landmarks become (3,) arrays, its q an array."""
    where = f"message line {lineno}"
    try:
        msg = json.loads(line)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ProtocolError(f"{where}: not JSON ({exc})") from None
    if not isinstance(msg, dict):
        raise ProtocolError(f"{where}: a message is a JSON object, got {type(msg).__name__}")
    if msg.get("v") != PROTOCOL_VERSION:
        raise ProtocolError(f"{where}: field 'v' is {msg.get('v')!r}; this humanpred speaks version "
                            f"{PROTOCOL_VERSION}")
    kind = msg.get("type")
    if kind not in MESSAGE_TYPES:
        raise ProtocolError(f"{where}: field 'type' is {kind!r}; expected one of {', '.join(MESSAGE_TYPES)}")
    if kind != "frame":
        return msg
    t = msg.get("t")
    if not isinstance(t, int | float) or isinstance(t, bool):
        raise ProtocolError(f"{where}: field 't' must be a number of seconds, got {t!r}")
    if ("landmarks" in msg) == ("q" in msg):
        raise ProtocolError(f"{where}: a frame has either 'landmarks' or 'q'")
    if "q" in msg:
        msg["q"] = _vector(msg["q"], None, f"{where}: field 'q'")
    else:
        lm = msg["landmarks"]
        if not isinstance(lm, dict) or not lm:
            raise ProtocolError(f"{where}: field 'landmarks' must map names to [x, y, z]")
        msg["landmarks"] = {str(k): _vector(v, 3, f"{where}: landmark {k!r}") for k, v in lm.items()}
    return msg


def listening_socket(address: str, allow_remote: bool = False, backlog: int = 1) -> socket.socket:
    """A TCP socket bound to ``address`` (loopback unless ``allow_remote``) and listening."""
    host, port = parse_address(address, allow_remote)
    sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind((host, port))
    sock.listen(backlog)
    return sock


class FrameServer:
    """Listens on a loopback address; :meth:`messages` accepts one client and yields its decoded messages
    until it sends ``end`` or closes the connection."""

    def __init__(self, address: str, allow_remote: bool = False, timeout_s: float | None = None) -> None:
        self.sock = listening_socket(address, allow_remote, 1)
        self.sock.settimeout(timeout_s)
        self.address = self.sock.getsockname()[:2]

    def messages(self) -> Iterator[dict[str, Any]]:
        try:
            conn, _ = self.sock.accept()
        except TimeoutError:
            raise InputError(f"no client connected to {self.address[0]}:{self.address[1]} in time") from None
        with conn, conn.makefile("rb") as f:
            for lineno, line in enumerate(f, 1):
                if not line.strip():
                    continue
                msg = decode(line, lineno)
                if msg["type"] == "end":
                    return
                yield msg

    def close(self) -> None:
        self.sock.close()


class Publisher:
    """Listens on a loopback address and sends every line to all connected clients (a slow or closed
    client is dropped; nobody connected is fine)."""

    def __init__(self, address: str, allow_remote: bool = False) -> None:
        self.sock = listening_socket(address, allow_remote, 8)
        self.address = self.sock.getsockname()[:2]
        self.clients: list[socket.socket] = []
        self._lock = threading.Lock()
        self._closed = False
        threading.Thread(target=self._accept, name="humanpred-publish", daemon=True).start()

    def _accept(self) -> None:
        while not self._closed:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            conn.settimeout(1.0)
            with self._lock:
                self.clients.append(conn)

    def n_clients(self) -> int:
        with self._lock:
            return len(self.clients)

    def send(self, line: bytes) -> None:
        with self._lock:
            for c in list(self.clients):
                try:
                    c.sendall(line)
                except OSError:
                    self.clients.remove(c)
                    c.close()

    def close(self) -> None:
        self._closed = True
        with self._lock:
            for c in self.clients:
                c.close()
            self.clients.clear()
        self.sock.close()
