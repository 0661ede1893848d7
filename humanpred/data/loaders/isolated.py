"""Run a C-library file reader (libhdf5 through h5py, ezc3d) in a forked child, so that a damaged file that
makes the library loop or crash becomes a ParseError instead of a hung or killed humanpred.

Why (found by benchmarks/fuzz.py, benchmarks/results/fuzz.json): random bytes in an HDF5 file can make h5py's
read of a string attribute spin, which validation before the read (signature, dtype, shape) cannot see;
truncated or bit-flipped C3D files can make ezc3d loop or crash with SIGSEGV.
"""

from __future__ import annotations

import faulthandler
import json
import os
import select
import signal
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from humanpred.errors import HumanPredError, ParseError

Reader = Callable[[Path], tuple[dict[str, np.ndarray], dict[str, Any]]]


def run_isolated(read: Reader, path: Path, timeout_s: float, library: str = "libhdf5",
                 kind: str = "HDF5") -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """``read(path)`` -> (arrays, JSON-able dict), run in a forked child with a time limit.

    ``library`` and ``kind`` name the C library and the file type in the messages.

    Without ``os.fork`` (Windows) it runs in this process. A HumanPredError of the child is raised again
    (as a ParseError with its message); a child that runs past ``timeout_s`` or dies by a signal gives a
    ParseError that says the file is damaged.
    """
    if not hasattr(os, "fork"):  # pragma: no cover - POSIX only
        return read(path)
    with tempfile.TemporaryDirectory(prefix="humanpred-read-") as tmp:
        out = Path(tmp) / "arrays.npz"
        rfd, wfd = os.pipe()
        pid = os.fork()
        if pid == 0:  # pragma: no cover - the child
            os.close(rfd)
            faulthandler.disable()  # a crash is the parent's ParseError, not a fatal-error dump on stderr
            try:
                arrays, meta = read(path)
                np.savez(out, **arrays)
                msg = {"ok": True, "meta": meta}
            except HumanPredError as exc:
                msg = {"ok": False, "message": str(exc)}
            except BaseException as exc:  # noqa: BLE001 - reported to the parent
                msg = {"ok": False, "message": f"{path}: unreadable ({type(exc).__name__}: {exc})"}
            os.write(wfd, json.dumps(msg).encode())
            os._exit(0)
        os.close(wfd)
        chunks: list[bytes] = []
        deadline = time.monotonic() + timeout_s
        try:
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    os.kill(pid, signal.SIGKILL)
                    os.waitpid(pid, 0)
                    pid = 0
                    raise ParseError(path, f"reading the file took more than {timeout_s:g} s and was stopped (a "
                                     f"damaged {kind} file can make {library} loop); check the file, or pass a "
                                     "longer read_timeout_s for a very large one")
                ready, _, _ = select.select([rfd], [], [], left)
                if ready:
                    chunk = os.read(rfd, 1 << 16)
                    if not chunk:
                        break
                    chunks.append(chunk)
        finally:
            os.close(rfd)
        _, status = os.waitpid(pid, 0)
        if os.WIFSIGNALED(status) or not chunks:
            raise ParseError(path, f"{library} crashed reading the file (status {status}); the {kind} file is "
                             "damaged")
        msg = json.loads(b"".join(chunks))
        if not msg["ok"]:
            raise ParseError(path, msg["message"].removeprefix(f"{path}: "))
        with np.load(out, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}, msg["meta"]
