"""The transport of the stream protocol (:mod:`humanpred.online.protocol`): a server that outlives its clients.

One thread, one :mod:`selectors` loop over non-blocking sockets, bounded everywhere:

- **Frames in** (``listen``): any number of clients may connect (a backlog of :data:`BACKLOG`; at most
  :data:`MAX_CONNECTIONS` open, the longest idle one closed to make room). A connection that sends a valid
  frame becomes the *source* of a new session (one at a time, or ``sources`` at once); a frame from another
  connection meanwhile gets an error line and that connection is closed. A session ends when its source sends
  ``end`` or disconnects.
- **Misbehaving clients** (a line that :func:`~humanpred.online.protocol.decode` refuses, a line longer
  than the limit, no complete line for ``idle_timeout_s``) get one
  ``{"v": 1, "type": "error", "message": ..., "line": n}`` line and are closed; the server carries on.
- **Predictions out** (``publish``): each line goes to every connected client through a bounded send buffer;
  a client whose buffer would pass ``send_buffer`` bytes (it does not read) is dropped, so the predictor never
  waits on a reader. A client that connects gets the latest prediction at once, and every client gets a
  heartbeat line every ``heartbeat_s`` seconds.

:meth:`StreamServer.batches` yields what arrived from the source in each turn of the loop (a
:class:`Batch`); the caller acts on it and publishes, then the loop reads again, so a slow caller finds the
newest frames at its next turn (:func:`newest_frames` keeps only those). The loop ends when :meth:`stop` is
called (a signal handler may call it) or, with ``once``, when the first session ends.
"""

from __future__ import annotations

import selectors
import socket
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from humanpred.errors import InputError
from humanpred.online.protocol import (
    CLIENT_TYPES,
    MAX_LINE_BYTES,
    ProtocolError,
    decode,
    encode,
    error_message,
    parse_address,
)

#: Pending connections the kernel queues (many clients connecting at once still connect).
BACKLOG = 512
#: Frame connections open at once; the longest idle one is closed to make room for a new one.
MAX_CONNECTIONS = 128
#: Bytes a publish client may have unread before it is dropped (about 50 predictions of D = 30).
SEND_BUFFER_BYTES = 1 << 20
#: Seconds a frame connection may go without a complete line.
IDLE_TIMEOUT_S = 10.0
#: Seconds between heartbeat lines.
HEARTBEAT_S = 1.0
#: Bytes read from one connection in one turn of the loop: about 800 frames, so that a turn stays short.
READ_PER_TURN = 256 << 10
_TICK_S = 0.05


@dataclass
class Inbound:
    """One message from a session's source: the decoded message, its wall arrival time
    (``time.perf_counter``), its line number on the connection and the session number. The end of a session
    (an ``end`` message, or the source's disconnect) is an ``{"type": "end"}`` message too."""

    message: dict[str, Any]
    arrival: float
    line: int
    session: int


#: What one turn of the loop brought from the sources, in order.
Batch = list[Inbound]


def newest_frames(messages: list[Inbound], keep_s: float | None) -> list[tuple[Inbound, int]]:
    """The messages to act on, each with how many frames were dropped just before it: every ``reset`` and
    ``end``, and of each run of frames between them the newest ones, those at most ``keep_s`` seconds (stream
    time) before the run's last frame (a model's window of history: the first prediction after the drop needs
    no new frames); ``keep_s=None`` keeps every frame."""
    out: list[tuple[Inbound, int]] = []
    run: list[Inbound] = []

    def flush() -> None:
        t_end = run[-1].message["t"]
        kept = run if keep_s is None else [m for m in run if t_end - keep_s <= m.message["t"] <= t_end]
        kept = kept or run[-1:]
        out.append((kept[0], len(run) - len(kept)))
        out.extend((m, 0) for m in kept[1:])
        run.clear()

    for m in messages:
        if m.message["type"] == "frame":
            run.append(m)
            continue
        if run:
            flush()
        out.append((m, 0))
    if run:
        flush()
    return out


def listening_socket(address: str, allow_remote: bool = False, backlog: int = BACKLOG) -> socket.socket:
    """A non-blocking TCP socket bound to ``address`` (loopback unless ``allow_remote``) and listening."""
    host, port = parse_address(address, allow_remote)
    sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind((host, port))
    sock.listen(backlog)
    sock.setblocking(False)
    return sock


class _Conn:
    """A frame connection: its partial line, its line count, when it last completed a line (hashable by
    identity, a key of ``StreamServer.sources``)."""

    def __init__(self, sock: socket.socket, name: str) -> None:
        self.sock, self.name = sock, name
        self.pending = bytearray()
        self.lines = 0
        self.last_line = time.perf_counter()


class StreamServer:
    """Frames in on ``listen``, predictions out on ``publish`` (see the module docstring).

    Args:
        listen: HOST:PORT for frame clients (port 0: any free one; ``address`` says which), or None (publish
            only: call :meth:`turn` now and then to serve the readers).
        publish: HOST:PORT for prediction readers, or None.
        idle_timeout_s: seconds a frame connection may go without a complete line.
        max_line: longest line (bytes).
        send_buffer: bytes a publish client may leave unread before it is dropped.
        heartbeat_s: seconds between heartbeat lines.
        once: stop when the first session ends.
        allow_remote: allow non-loopback addresses.
        sources: connections that may stream frames at once, each its own session.

    Attributes:
        counts: "connections", "errors", "idle_closed", "publish_dropped", "sessions" so far.
        errors: the newest error messages sent to clients (bounded).
    """

    def __init__(self, listen: str | None, publish: str | None = None, *, idle_timeout_s: float = IDLE_TIMEOUT_S,
                 max_line: int = MAX_LINE_BYTES, send_buffer: int = SEND_BUFFER_BYTES,
                 heartbeat_s: float = HEARTBEAT_S, once: bool = False, allow_remote: bool = False,
                 sources: int = 1) -> None:
        self.idle_timeout_s, self.max_line, self.send_buffer = float(idle_timeout_s), int(max_line), int(send_buffer)
        self.heartbeat_s, self.once = float(heartbeat_s), bool(once)
        self.sel = selectors.DefaultSelector()
        self.listener = None if listen is None else listening_socket(listen, allow_remote)
        self.address = None if self.listener is None else self.listener.getsockname()[:2]
        if self.listener is not None:
            self.sel.register(self.listener, selectors.EVENT_READ, "accept")
        self.pub_listener = None if publish is None else listening_socket(publish, allow_remote)
        self.publish_address = None if self.pub_listener is None else self.pub_listener.getsockname()[:2]
        if self.pub_listener is not None:
            self.sel.register(self.pub_listener, selectors.EVENT_READ, "accept-publish")
        self.conns: dict[socket.socket, _Conn] = {}
        self.readers: dict[socket.socket, bytearray] = {}  # publish clients and their unsent bytes
        self.max_sources = int(sources)
        if self.max_sources < 1:
            raise InputError(f"sources must be >= 1, got {sources}")
        self.sources: dict[_Conn, int] = {}  # the connections streaming frames -> their session
        self.session = 0
        self.latest: bytes | None = None
        self.counts = {"connections": 0, "errors": 0, "idle_closed": 0, "publish_dropped": 0, "sessions": 0}
        self.errors: list[str] = []
        self.frames_in = 0
        self._stop = False
        self._next_beat = time.perf_counter() + self.heartbeat_s

    # ---- the loop ------------------------------------------------------------------------------------
    def stop(self) -> None:
        """End :meth:`batches` at its next turn (safe from a signal handler)."""
        self._stop = True

    def batches(self) -> Iterator[Batch]:
        """Serve until :meth:`stop` (or, with ``once``, the first session's end); yields each turn's
        :class:`Batch` from the source (none while no source streams)."""
        while not self._stop:
            batch = self.turn(_TICK_S)
            if batch:
                yield batch
            if self.once and any(m.message["type"] == "end" for m in batch):
                return

    def turn(self, timeout_s: float = 0.0) -> Batch:
        """One turn of the loop: wait up to ``timeout_s`` for sockets, serve them, time out idle connections,
        send a heartbeat when one is due; returns the source's messages."""
        batch: Batch = []
        for key, events in self.sel.select(timeout=timeout_s):
            self._event(key, events, batch)
        self._housekeeping(batch)
        return batch

    def _event(self, key: selectors.SelectorKey, events: int, batch: Batch) -> None:
        if key.data == "accept":
            self._accept_frames()
        elif key.data == "accept-publish":
            self._accept_reader()
        elif key.fileobj in self.readers:
            self._reader_event(key.fileobj, events)  # type: ignore[arg-type]
        elif key.fileobj in self.conns:
            self._read(self.conns[key.fileobj], batch)  # type: ignore[index]

    def _housekeeping(self, batch: Batch) -> None:
        now = time.perf_counter()
        for c in [c for c in self.conns.values() if now - c.last_line > self.idle_timeout_s]:
            self.counts["idle_closed"] += 1
            self._refuse(c, f"no complete line for {self.idle_timeout_s:g} s; closing the idle connection", batch)
        if now >= self._next_beat:
            self._next_beat = now + self.heartbeat_s
            self._broadcast(encode({"type": "heartbeat", "wall_s": time.time(), "frames": self.frames_in,
                                    "sessions": sorted(self.sources.values())}))

    # ---- frame connections ----------------------------------------------------------------------------
    def _accept_frames(self) -> None:
        assert self.listener is not None
        for _ in range(BACKLOG):
            try:
                sock, peer = self.listener.accept()
            except OSError:  # none pending, or out of file descriptors: the next turn tries again
                return
            sock.setblocking(False)
            if len(self.conns) >= MAX_CONNECTIONS:
                idle = [c for c in self.conns.values() if c not in self.sources]
                if idle:
                    self._refuse(min(idle, key=lambda c: c.last_line), "closed to make room: too many connections",
                                 [])
            self.counts["connections"] += 1
            conn = _Conn(sock, f"connection {self.counts['connections']} ({peer[0]}:{peer[1]})")
            self.conns[sock] = conn
            self.sel.register(sock, selectors.EVENT_READ, "frames")

    def _read(self, c: _Conn, batch: Batch) -> None:
        got, eof = 0, False
        while got < READ_PER_TURN:
            try:
                data = c.sock.recv(1 << 16)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                data = b""
            if not data:
                eof = True
                break
            got += len(data)
            c.pending += data
            if not self._lines(c, batch) or len(c.pending) > self.max_line:
                break
        if c.sock not in self.conns:
            return
        if len(c.pending) > self.max_line:
            self._refuse(c, f"{c.name} message line {c.lines + 1}: longer than {self.max_line} bytes", batch)
        elif eof:
            self._close(c, batch)

    def _lines(self, c: _Conn, batch: Batch) -> bool:
        """Decode the complete lines of ``c``; False when the connection was closed."""
        arrival = time.perf_counter()
        while (end := c.pending.find(b"\n")) >= 0:
            line = bytes(c.pending[: end + 1])
            del c.pending[: end + 1]
            c.lines += 1
            c.last_line = arrival
            if not line.strip():
                continue
            try:
                msg = decode(line, c.lines, c.name, CLIENT_TYPES)
            except ProtocolError as exc:
                self._refuse(c, str(exc), batch)
                return False
            if not self._take(c, msg, arrival, batch):
                return False
        return True

    def _take(self, c: _Conn, msg: dict[str, Any], arrival: float, batch: Batch) -> bool:
        """Route one message of ``c``: the sources' go into the batch; False when ``c`` was closed."""
        if c not in self.sources and msg["type"] == "frame" and len(self.sources) >= self.max_sources:
            self._reap(batch)
        if c not in self.sources and msg["type"] == "frame" and len(self.sources) < self.max_sources:
            self.session += 1
            self.sources[c] = self.session
            self.counts["sessions"] += 1
        if c not in self.sources:
            if msg["type"] == "frame":
                self._refuse(c, f"{c.name} message line {c.lines}: {len(self.sources)} other client(s) stream "
                             f"frames; this server takes {self.max_sources} source(s) at a time", batch)
                return False
            return True  # a reset or end before any frame changes nothing
        if msg["type"] == "end":
            self._close(c, batch)
            return False
        self.frames_in += msg["type"] == "frame"
        batch.append(Inbound(msg, arrival, c.lines, self.sources[c]))
        return True

    def _reap(self, batch: Batch) -> None:
        """Read the sources that have hung up but whose end this turn has not reached yet (their remaining
        lines, then the end of their session), so that a new client is not refused in their place."""
        for c in list(self.sources):
            for _ in range(2 + self.max_line // READ_PER_TURN):  # bounded: a line's worth of pending bytes
                try:
                    c.sock.recv(1, socket.MSG_PEEK | socket.MSG_DONTWAIT)  # b"": hung up; bytes: lines pending
                except (BlockingIOError, InterruptedError):
                    break  # connected, nothing pending: it stays the source
                except OSError:
                    pass
                self._read(c, batch)  # its pending lines, and its end when it has hung up
                if c.sock not in self.conns:
                    break

    def _refuse(self, c: _Conn, message: str, batch: Batch | None = None) -> None:
        """Answer ``c`` with one error line and close it."""
        self.counts["errors"] += 1
        self.errors = (self.errors + [message])[-32:]
        try:
            c.sock.send(error_message(message, c.lines + (len(c.pending) > 0)))
            c.sock.shutdown(socket.SHUT_WR)
            for _ in range(16):  # read what is queued (bounded), so that the close sends no reset over the line
                if not c.sock.recv(1 << 16):
                    break
        except OSError:
            pass
        self._close(c, batch)

    def _close(self, c: _Conn, batch: Batch | None = None) -> None:
        self.conns.pop(c.sock, None)
        self.sel.unregister(c.sock)
        c.sock.close()
        session = self.sources.pop(c, None)
        if session is not None and batch is not None:
            batch.append(Inbound({"v": 1, "type": "end"}, time.perf_counter(), c.lines, session))

    # ---- publish clients -----------------------------------------------------------------------------
    def _accept_reader(self) -> None:
        assert self.pub_listener is not None
        for _ in range(BACKLOG):
            try:
                sock, _ = self.pub_listener.accept()
            except OSError:
                return
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # no Nagle delay (up to 40 ms) per line
            self.readers[sock] = bytearray(self.latest or b"")
            self.sel.register(sock, selectors.EVENT_READ, "reader")
            self._flush(sock)

    def _reader_event(self, sock: socket.socket, events: int) -> None:
        if events & selectors.EVENT_READ:
            try:
                data = sock.recv(1 << 16)  # what a reader sends is not read as messages
            except (BlockingIOError, InterruptedError):
                data = b"-"
            except OSError:
                data = b""
            if not data:
                self._drop(sock)
                return
        if events & selectors.EVENT_WRITE:
            self._flush(sock)

    def _flush(self, sock: socket.socket) -> None:
        out = self.readers.get(sock)
        if out is None:
            return
        try:
            sent = sock.send(out) if out else 0
        except (BlockingIOError, InterruptedError):
            sent = 0
        except OSError:
            self._drop(sock)
            return
        del out[:sent]
        self.sel.modify(sock, selectors.EVENT_READ | (selectors.EVENT_WRITE if out else 0), "reader")

    def _drop(self, sock: socket.socket) -> None:
        self.readers.pop(sock, None)
        self.sel.unregister(sock)
        sock.close()

    def _broadcast(self, line: bytes) -> None:
        for sock, out in list(self.readers.items()):
            if len(out) + len(line) > self.send_buffer:
                self.counts["publish_dropped"] += 1
                self._drop(sock)
                continue
            out += line
            self._flush(sock)

    def publish(self, line: bytes) -> None:
        """Send one prediction line to every publish client (never blocks); new clients get it first."""
        self.latest = line
        self._broadcast(line)

    def n_readers(self) -> int:
        return len(self.readers)

    def close(self) -> None:
        """Flush what the publish clients can take now, then close every socket."""
        for sock in list(self.readers):
            self._flush(sock)
        for c in list(self.conns.values()):
            self._close(c)
        for sock in list(self.readers):
            self._drop(sock)
        for s in (self.listener, self.pub_listener):
            if s is not None:
                self.sel.unregister(s)
                s.close()
        self.sel.close()
