"""The goal-inference worker of :class:`humanpred.online.OnlinePredictor`: a thread or a forked process.

Both run one ``refresh(job) -> result`` at a time on the newest submitted job (a job submitted while another
is pending replaces it: the posterior is for the newest window, never a backlog) and hand back the newest
result through :meth:`poll`, which never blocks. A refresh that raises gives the result ``{"error": text}``
instead (and a process that died, one such result); the caller keeps its last posterior.

``"auto"`` (OnlinePredictor's default) takes the process where that is safe (Linux, no other thread running
when the worker starts), else the thread: the process keeps the refresh off the interpreter lock that the
stream IK needs (benchmarks/online_latency.py compares the two).

- :class:`ThreadWorker`: a daemon thread. It shares Python's interpreter lock with the thread
  that pushes frames, so a refresh (about 20-30 ms of numpy glue) can hold a frame's IK up by a few
  milliseconds.
- :class:`ProcessWorker`: a child process forked from the caller (``multiprocessing``'s "fork" start method,
  so the fitted model is inherited, not serialised), jobs and results over a pipe. The pushing thread then
  keeps its own interpreter; the refresh's state (the warm starts of the goal costs) lives in the child from
  the fork on, and OnlinePredictor keeps the process across resets (a job of a new epoch starts that state
  over): forking again at every reset made frames late. Where "fork" is not available (Windows, and macOS
  by default) it raises :class:`~humanpred.errors.InputError`; use the thread.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

from humanpred.errors import InputError

__all__ = ["GOAL_WORKERS", "ProcessWorker", "ThreadWorker", "make_worker", "resolve_worker", "wait_idle"]

GOAL_WORKERS = ("auto", "thread", "process")

Refresh = Callable[..., dict[str, Any]]


class ThreadWorker:
    """``refresh(*job)`` in a daemon thread, newest job first (see the module docstring)."""

    def __init__(self, refresh: Refresh) -> None:
        self._refresh = refresh
        self._cv = threading.Condition()
        self._job: tuple | None = None
        self._result: dict[str, Any] | None = None
        self._busy = self._stop = False
        self._thread = threading.Thread(target=self._run, name="humanpred-goal-inference", daemon=True)
        self._thread.start()

    def submit(self, job: tuple) -> None:
        with self._cv:
            self._job = job
            self._cv.notify()

    def poll(self) -> dict[str, Any] | None:
        """The newest result not yet polled, or None."""
        with self._cv:
            out, self._result = self._result, None
        return out

    def idle(self) -> bool:
        """No job pending or running."""
        with self._cv:
            return self._job is None and not self._busy

    def stop(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify_all()
        self._thread.join(timeout=5.0)

    def _run(self) -> None:
        while True:
            with self._cv:
                while self._job is None and not self._stop:
                    self._cv.wait()
                if self._stop:
                    return
                job, self._job, self._busy = self._job, None, True
            result = _guarded(self._refresh, job)
            with self._cv:
                self._result, self._busy = result, False


def _guarded(refresh: Refresh, job: tuple) -> dict[str, Any]:
    try:
        return refresh(*job)
    except Exception as e:  # noqa: BLE001 - reported to the caller, which keeps its last posterior
        return {"error": f"goal inference failed: {type(e).__name__}: {e}"}


def _child(conn: Any, refresh: Refresh) -> None:  # the forked process: one job at a time, until None or EOF
    for sig in (signal.SIGINT, signal.SIGTERM):  # Ctrl-C reaches the whole process group: the parent stops us
        signal.signal(sig, signal.SIG_IGN)
    while True:
        try:
            job = conn.recv()
        except EOFError:
            return
        if job is None:
            return
        conn.send(_guarded(refresh, job))


class ProcessWorker:
    """``refresh(*job)`` in a forked child process (see the module docstring)."""

    def __init__(self, refresh: Refresh) -> None:
        if "fork" not in mp.get_all_start_methods():
            raise InputError("goal_worker='process' needs the 'fork' start method, which this platform lacks; "
                             "use goal_worker='thread'")
        ctx = mp.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_child, args=(child, refresh), name="humanpred-goal-inference",
                                 daemon=True)
        self._proc.start()
        child.close()
        self._busy = False  # a job is in the child
        self._result: dict[str, Any] | None = None
        self._next: tuple | None = None  # the newest job not yet sent
        self._dead = False

    def submit(self, job: tuple) -> None:
        """Queue ``job``, replacing one not yet sent; at most one job is in the child at a time, so that a slow
        refresh can never fill the pipe and block the caller."""
        self._next = job
        self._pump()

    def _pump(self) -> None:
        self._drain()
        if self._dead or self._next is None or self._busy:
            return
        try:
            self._conn.send(self._next)
            self._busy, self._next = True, None
        except (BrokenPipeError, OSError):
            self._died()

    def _died(self) -> None:
        self._dead, self._busy, self._next = True, False, None
        self._result = {"error": f"the goal-inference process exited (exit code {self._proc.exitcode})"}

    def _drain(self) -> None:
        if self._dead:
            return
        try:
            while self._conn.poll():
                self._result, self._busy = self._conn.recv(), False
        except (EOFError, OSError):
            self._died()

    def poll(self) -> dict[str, Any] | None:
        """The newest result not yet polled, or None (and the queued job goes out if the child is free)."""
        self._pump()
        out, self._result = self._result, None
        return out

    def idle(self) -> bool:
        """No job pending or running (results stay for :meth:`poll`)."""
        self._pump()
        return not self._busy and self._next is None

    def stop(self) -> None:
        try:
            self._conn.send(None)
        except (BrokenPipeError, OSError):
            pass
        self._proc.join(timeout=5.0)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(timeout=1.0)
        self._conn.close()


def resolve_worker(kind: str) -> str:
    """``"auto"``: ``"process"`` where the "fork" start method exists and the calling process runs no other
    thread (a fork then copies a consistent process: no lock can be held by a thread that the child lacks),
    else ``"thread"``. Other kinds are returned as they are."""
    if kind == "auto":
        single = threading.active_count() == 1
        return "process" if single and "fork" in mp.get_all_start_methods() else "thread"
    return kind


def make_worker(kind: str, refresh: Refresh) -> ThreadWorker | ProcessWorker:
    """A started worker of ``kind`` (one of :data:`GOAL_WORKERS`; "auto": :func:`resolve_worker`)."""
    kind = resolve_worker(kind)
    if kind == "thread":
        return ThreadWorker(refresh)
    if kind == "process":
        return ProcessWorker(refresh)
    raise InputError(f"goal_worker must be one of {', '.join(GOAL_WORKERS)}, got {kind!r}")


def wait_idle(worker: ThreadWorker | ProcessWorker, timeout_s: float) -> bool:
    """Poll until ``worker`` has nothing pending or running (True) or ``timeout_s`` passed (False)."""
    t_end = time.perf_counter() + timeout_s
    while time.perf_counter() < t_end:
        if worker.idle():
            return True
        time.sleep(0.002)
    return False
