"""Fuzzing harness: mutated real files fed to every loader and model reader, each in a forked worker.

Seeds: the shared data (HDM05 ASF and AMC, an ICL camera text file) and small files the project writes itself
(a CMU-named BVH, a CSV with a header, a humoro HDF5, a C3D of 8 frames, a GP dynamics model, a tiny fitted LSTM
model and a dataset npz, a --past text file); the text seeds are cut to a few frames (the mutations reach the same
code paths, and a parse costs a few ms instead of 50). Mutations: truncation, bit flips, deleted / duplicated /
swapped lines, numeric perturbation (NaN, inf, 1e308, -1e308, 0, negative values, huge integers), random bytes
(inserted or overwritten), and for npz files a mutated JSON header (a key dropped, a value replaced by another
JSON type) or a member replaced (benchmarks/fuzz_mutations.py).

The inputs run in a forked worker (a fork-server, :class:`ForkServer`): everything is imported in the parent
(each parser is called once on its seed there) before the fork, the worker runs inputs one after another and
reports each outcome over a pipe, and the parent enforces the per-input timeout. A worker that dies (a signal,
or an exit from inside a C library: libhdf5 via h5py, ezc3d, bvhio, numpy's zip reader) or hangs is recorded
against the input it was on and a fresh worker is forked, so a crash in a C library is reported apart from
Python exceptions. A worker is also replaced after ``--inputs-per-worker`` inputs (1: a fork per input), and
its address space is capped (2 GiB above what it holds at the fork). Outcomes per parser:

* ``ok``: parsed; ``humanpred_error``: a HumanPredError (the wanted refusal);
* ``other_exception``: any other exception (a bug: type, message and the input are kept);
* ``crash``: the worker died (a signal, or an exit) on the input; ``hang``: it ran past ``--timeout`` seconds
  and was killed.

    python benchmarks/fuzz.py [--n 10000] [--parsers asf,amc,...] [--n-per bvh=2000] [--timeout 10]
                              [--inputs-per-worker 2000] [--out benchmarks/results/fuzz.json]
    python benchmarks/fuzz.py --merge a.json b.json --out benchmarks/results/fuzz.json   # runs side by side

The target is >= 10,000 inputs per parser within an hour; the suite runs a small hypothesis-driven
version of the same mutations through the same fork-server (tests/test_fuzzing.py).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import resource
import select
import shutil
import signal
import sys
import tempfile
import time
import traceback
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("HUMANPRED_DATA", ROOT.parent / "shared" / "data"))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # fuzz_mutations.py, also when loaded by path (tests)
from fuzz_mutations import BINARY_MUTATIONS, TEXT_MUTATIONS, npz_mutation  # noqa: E402


# ---- seeds and parsers ---------------------------------------------------------------------------------
def make_seeds(work: Path) -> dict[str, tuple[Path, Callable[[Path], Any], str]]:
    """parser name -> (seed file, function reading a file, "text" | "binary" | "npz")."""
    from humanpred.cli._safety import read_past
    from humanpred.data.dataset import Dataset
    from humanpred.data.loaders.asf_amc import parse_amc, parse_asf
    from humanpred.data.loaders.bvh import load_bvh, write_example_bvh
    from humanpred.data.loaders.humoro import load_humoro_hdf5, write_humoro_hdf5
    from humanpred.data.loaders.text import load_joint_text
    from humanpred.data.synthetic.splines import synthetic_dataset
    from humanpred.dynamics.gp import GPDynamics
    from humanpred.errors import MissingDependencyError

    seeds: dict[str, tuple[Path, Callable[[Path], Any], str]] = {}
    asf = DATA / "hdm05_reach" / "asf" / "HDM_bd.asf"
    amc = DATA / "hdm05_reach" / "grabHighR" / "HDM_bd_grabHighR_001_120.amc"
    icl = DATA / "icl_human_assembly_arm" / "Task2" / "Human1" / "trial1.txt"
    if asf.is_file():
        skeleton = parse_asf(asf)
        seeds["asf"] = (asf, parse_asf, "text")
        lines = amc.read_text(encoding="latin-1").splitlines()
        starts = [i for i, ln in enumerate(lines) if ln.strip().isdigit()]
        short = work / "seed_short.amc"  # the header and 10 frames: a full clip takes 50 ms a parse
        short.write_text("\n".join(lines[: starts[10]]) + "\n", encoding="latin-1")
        seeds["amc"] = (short, lambda p: parse_amc(p, skeleton), "text")
    if icl.is_file():
        seed = work / "seed_icl.txt"
        seed.write_text("\n".join(icl.read_text().splitlines()[:80]) + "\n")
        seeds["icl_text"] = (seed, lambda p: load_joint_text(p, fps=30.0), "text")
    bvh = write_example_bvh(work / "seed.bvh", n_frames=30)
    seeds["bvh"] = (bvh, load_bvh, "text")
    csv = work / "seed.csv"
    rng = np.random.default_rng(0)
    header = ",".join(f"{j}_{a}" for j in ("RShoulder", "RElbow", "RWrist", "LShoulder") for a in "xyz")
    rows = "\n".join(",".join(f"{v:.4f}" for v in r) for r in rng.normal(0, 0.3, (40, 12)))
    csv.write_text(f"{header}\n{rows}\n")
    seeds["csv"] = (csv, lambda p: load_joint_text(p, fps=30.0), "text")
    h5 = work / "seed_mocap.hdf5"
    write_humoro_hdf5(h5, rng.normal(size=(30, 6)), [f"j{i}" for i in range(6)], startframe=3,
                      fixed={"len": 0.3})
    seeds["humoro_hdf5"] = (h5, lambda p: load_humoro_hdf5(p, segment_path=None, read_timeout_s=5.0), "binary")
    data = synthetic_dataset(n_trajectories=6, seed=0)
    ds = data.save(work / "seed_dataset.npz")
    seeds["dataset_npz"] = (ds, Dataset.load, "npz")
    model = GPDynamics(history=5, max_windows=40, optimize=False).fit(data.trajectories)
    mpath = model.save(work / "seed_model.npz", extra={"fps": data.fps, "representation": "state"})
    seeds["model_npz"] = (mpath, GPDynamics.load, "npz")
    try:
        from humanpred.data.loaders.c3d import load_c3d, write_c3d

        markers = np.random.default_rng(1).uniform(-0.5, 1.5, (8, 4, 3))  # 8 frames of 4 markers, metres
        c3d = write_c3d(work / "seed.c3d", markers, ["RSHO", "RELB", "RWRA", "LSHO"], fps=100.0)
        seeds["c3d"] = (c3d, lambda p: load_c3d(p, read_timeout_s=2.0), "binary")
    except MissingDependencyError:
        pass
    try:
        import torch

        from humanpred.dynamics.lstm import LSTMDynamics

        torch.set_num_threads(1)  # no OpenMP pool in the parent that the workers are forked from
        lstm = LSTMDynamics(history=3, hidden_size=4, epochs=2, max_windows=40).fit(data.trajectories[:3])
        seeds["lstm_model_npz"] = (lstm.save(work / "seed_lstm.npz"), LSTMDynamics.load, "npz")
    except ImportError:
        pass
    past = work / "seed_past.csv"
    past.write_text("\n".join(f"{v:.5f}" for v in np.linspace(0, 1, 12)) + "\n")
    seeds["past"] = (past, read_past, "text")
    return seeds


# ---- running inputs in a forked worker (a fork-server) -------------------------------------------------
def _outcome(fn: Callable[[Path], Any], path: Path) -> dict[str, Any]:
    """``fn(path)`` in this process, as an outcome dict (see the module docstring)."""
    from humanpred.errors import HumanPredError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fn(path)
        return {"outcome": "ok"}
    except HumanPredError as exc:
        return {"outcome": "humanpred_error", "type": type(exc).__name__, "message": str(exc)[:300]}
    except BaseException as exc:  # noqa: BLE001 - what the harness looks for
        tb = traceback.extract_tb(exc.__traceback__)
        where = f"{tb[-1].filename}:{tb[-1].lineno}" if tb else "?"
        return {"outcome": "other_exception", "type": type(exc).__name__, "message": str(exc)[:300], "where": where}


class ForkServer:
    """A forked worker that runs ``fn`` on one input path after another and reports each outcome over a pipe.

    The parent enforces the per-input ``timeout``: a worker that runs past it is killed and the input counts
    as a ``hang``; a worker that dies (a signal, or an exit from inside a C library) makes its input a
    ``crash``. Either way a fresh worker is forked for the next input, and after ``recycle`` inputs too (so
    that one input's leftovers cannot pile up). ``mem_mb`` caps the worker's address space above what it
    holds at the fork, so that a header asking for terabytes fails inside the worker, not the machine.
    """

    def __init__(self, fn: Callable[[Path], Any], timeout: float, recycle: int = 2000, mem_mb: int = 2048) -> None:
        self.fn, self.timeout, self.recycle, self.mem_mb = fn, timeout, recycle, mem_mb
        self.pid = 0
        self.forks = 0

    def _start(self) -> None:
        cmd_r, self._cmd = os.pipe()
        self._res, res_w = os.pipe()
        pid = os.fork()
        if pid == 0:  # pragma: no cover - the worker
            os.close(self._cmd)
            os.close(self._res)
            self._serve(cmd_r, res_w)
        os.close(cmd_r)
        os.close(res_w)
        self.pid, self.done, self._buf = pid, 0, b""
        self.forks += 1

    def _serve(self, cmd_r: int, res_w: int) -> None:  # pragma: no cover - the worker
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        if self.mem_mb:
            with open("/proc/self/statm") as fh:
                held = int(fh.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
            resource.setrlimit(resource.RLIMIT_AS, (held + self.mem_mb * 2**20, resource.RLIM_INFINITY))
        with os.fdopen(cmd_r, "rb") as cmds:
            for line in cmds:
                msg = _outcome(self.fn, Path(line.decode().rstrip("\n")))
                os.write(res_w, json.dumps(msg).encode() + b"\n")
        os._exit(0)

    def _stop(self) -> tuple[str, int]:
        """Close the pipes and reap the worker (killed first unless it has exited): (how it ended, code)."""
        os.close(self._cmd)
        os.close(self._res)
        _, status = os.waitpid(self.pid, 0)
        self.pid = 0
        if os.WIFSIGNALED(status):
            return "signal", os.WTERMSIG(status)
        return "exit_status", os.WEXITSTATUS(status)

    def run(self, path: Path) -> dict[str, Any]:
        """The outcome of ``fn(path)`` in the worker (started, or restarted, as needed)."""
        if self.pid and self.done >= self.recycle:
            self.close()
        if not self.pid:
            self._start()
        self.done += 1
        try:
            os.write(self._cmd, str(path).encode() + b"\n")
        except BrokenPipeError:
            pass  # the worker is gone: the read below sees its end
        deadline = time.monotonic() + self.timeout
        while b"\n" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._res], [], [], left)[0]:
                os.kill(self.pid, signal.SIGKILL)
                self._stop()
                return {"outcome": "hang"}
            chunk = os.read(self._res, 65536)
            if not chunk:  # the worker died on this input
                how, code = self._stop()
                return {"outcome": "crash", how: code}
            self._buf += chunk
        line, self._buf = self._buf.split(b"\n", 1)
        return json.loads(line)

    def close(self) -> None:
        if self.pid:
            os.close(self._cmd)  # the worker's loop ends at EOF
            os.close(self._res)
            os.waitpid(self.pid, 0)
            self.pid = 0

    def __enter__(self) -> ForkServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def run_one(fn: Callable[[Path], Any], path: Path, timeout: float) -> dict[str, Any]:
    """Outcome of ``fn(path)`` in a freshly forked worker (see the module docstring)."""
    with ForkServer(fn, timeout) as server:
        return server.run(path)


# ---- the campaign --------------------------------------------------------------------------------------
OUTCOMES = ("ok", "humanpred_error", "other_exception", "crash", "hang")


def fuzz_parser(name: str, seed: Path, fn: Callable[[Path], Any], kind: str, n: int, timeout: float,
                work: Path, keep: Path, rng_seed: int, budget_s: float | None = None,
                progress: Callable[[dict[str, Any]], None] | None = None, recycle: int = 2000) -> dict[str, Any]:
    """Feed ``n`` mutations of ``seed`` to ``fn`` (fewer if ``budget_s`` seconds run out first; the report
    says how many ran) through a :class:`ForkServer` that forks a fresh worker after ``recycle`` inputs
    (1: a fork per input). ``progress`` gets the partial report every 250 inputs."""
    _outcome(fn, seed)  # in the parent: the parser's lazy imports happen once, not in every worker
    rng = random.Random(f"{rng_seed}-{name}")
    data = seed.read_bytes()
    counts = dict.fromkeys(OUTCOMES, 0)
    examples: dict[str, list[dict[str, Any]]] = {k: [] for k in OUTCOMES[2:]}
    mutations: dict[str, int] = {}
    t0 = time.perf_counter()
    target = work / f"input{seed.suffix}"

    def report(done: int) -> dict[str, Any]:
        wall = time.perf_counter() - t0
        return {"seed": str(seed), "seed_bytes": len(data), "inputs": done, "inputs_asked": n,
                "counts": dict(counts), "mutations": dict(mutations), "examples": examples, "wall_s": wall,
                "workers_forked": server.forks, "inputs_per_worker": recycle,
                "inputs_per_s": done / wall if wall else None, "stopped_by_budget": done < n}

    done = 0
    server = ForkServer(fn, timeout, recycle=recycle)
    try:
        for i in range(n):
            if budget_s is not None and time.perf_counter() - t0 > budget_s:
                break
            if progress is not None and i and i % 250 == 0:
                progress(report(i))
            if kind == "npz":
                mname = "npz"
                mutated = npz_mutation(data, rng, work)
            else:
                op = rng.choice(TEXT_MUTATIONS if kind == "text" else BINARY_MUTATIONS)
                mname = op.__name__
                mutated = op(data, rng)
                if rng.random() < 0.2:  # stack a second mutation
                    mutated = rng.choice(TEXT_MUTATIONS if kind == "text" else BINARY_MUTATIONS)(mutated, rng)
            mutations[mname] = mutations.get(mname, 0) + 1
            target.write_bytes(mutated)
            res = server.run(target)
            counts[res["outcome"]] += 1
            if res["outcome"] in examples and len(examples[res["outcome"]]) < 5:
                kept = keep / f"{name}_{i}{seed.suffix}"
                shutil.copy(target, kept)
                examples[res["outcome"]].append({**res, "input": str(kept), "mutation": mname})
            done = i + 1
    finally:
        server.close()
    return report(done)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=10_000, help="inputs per parser (default 10000)")
    ap.add_argument("--parsers", default=None, help="comma-separated subset (default: all)")
    ap.add_argument("--n-per", default="", help="per-parser overrides of --n, e.g. bvh=2000,model_npz=4000")
    ap.add_argument("--merge", nargs="+", default=None, metavar="JSON",
                    help="only merge the reports of runs over disjoint parser subsets into --out")
    ap.add_argument("--timeout", type=float, default=10.0, help="seconds per input before it counts as a hang")
    ap.add_argument("--inputs-per-worker", type=int, default=2000,
                    help="inputs one forked worker runs before a fresh one is forked (1: a fork per input)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--budget-s", type=float, default=None,
                    help="seconds per parser; a parser stops early when they run out (the report counts what ran)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "fuzz.json"))
    ap.add_argument("--keep", default=None, help="folder for inputs that failed (default: beside --out)")
    args = ap.parse_args(argv)
    from humanpred._io import atomic_write_text

    if args.merge:
        parts = [json.loads(Path(p).read_text()) for p in args.merge]
        merged = {"config": {**parts[0]["config"], "merged_from": args.merge}, "parsers": {}}
        for part in parts:
            merged["parsers"].update(part["parsers"])
        atomic_write_text(args.out, json.dumps(merged, indent=1) + "\n")
        for name, r in merged["parsers"].items():
            print(name, r["inputs"], r["counts"])
        return 0
    n_per = {k: int(v) for k, v in (item.split("=") for item in args.n_per.split(",") if item)}

    work = Path(tempfile.mkdtemp(prefix="humanpred-fuzz-"))
    keep = Path(args.keep or Path(args.out).with_suffix("").as_posix() + "_inputs")
    keep.mkdir(parents=True, exist_ok=True)
    try:
        seeds = make_seeds(work)
        names = args.parsers.split(",") if args.parsers else list(seeds)
        config = {"n": args.n, "timeout_s": args.timeout, "seed": args.seed,
                  "inputs_per_worker": args.inputs_per_worker,
                  "command": " ".join(["python benchmarks/fuzz.py", *(sys.argv[1:] if argv is None else argv)]),
                  "python": platform.python_version(), "machine": platform.machine(),
                  "note": "wall times taken on a loaded shared machine"}
        report: dict[str, Any] = {"config": config, "parsers": {}}
        print(f"{'parser':<13}{'inputs':>8}{'ok':>8}{'HPError':>9}{'other':>7}{'crash':>7}{'hang':>6}{'in/s':>7}")
        for name in names:
            seed, fn, kind = seeds[name]
            def partial(r: dict[str, Any], name: str = name) -> None:
                report["parsers"][name] = r
                atomic_write_text(args.out, json.dumps(report, indent=1) + "\n")

            r = fuzz_parser(name, seed, fn, kind, n_per.get(name, args.n), args.timeout, work, keep, args.seed,
                            budget_s=args.budget_s, progress=partial, recycle=args.inputs_per_worker)
            report["parsers"][name] = r
            c = r["counts"]
            print(f"{name:<13}{r['inputs']:>8}{c['ok']:>8}{c['humanpred_error']:>9}{c['other_exception']:>7}"
                  f"{c['crash']:>7}{c['hang']:>6}{r['inputs_per_s']:>7.0f}", flush=True)
            for outcome, exs in r["examples"].items():
                for e in exs[:2]:
                    print(f"    {outcome}: {e.get('type', '')} {e.get('message', '')[:100]!r} {e.get('where', '')} "
                          f"({e['mutation']}, {e['input']})")
            atomic_write_text(args.out, json.dumps(report, indent=1) + "\n")  # after each parser: partial ok
    finally:
        shutil.rmtree(work, ignore_errors=True)
        if keep.is_dir() and not any(keep.iterdir()):
            keep.rmdir()
    bad = sum(r["counts"][k] for r in report["parsers"].values() for k in ("other_exception", "crash", "hang"))
    print(f"wrote {args.out}; {bad} inputs gave something other than a result or a HumanPredError")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
