"""``humanpred reproduce``: the paper's experiments (Figures 4-7, the 1 s study) from the command line.

:mod:`humanpred.cli.app` registers it with :func:`add_parser` (``humanpred reproduce ...``). The work is done by
:func:`humanpred.evaluation.reproduce.reproduce`.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

from humanpred.cli.options import add_scheduler_options
from humanpred.cli.sources import AppendSource
from humanpred.dynamics.presets import PRESETS
from humanpred.errors import InputError

EPILOG = """example:
  humanpred reproduce --quick --data synthetic-reaches --out repro_quick
  humanpred reproduce --data hdm05 --out repro_hdm05 --jobs 2      # the full run (~20 min on 2 cores)
  humanpred reproduce --data hdm05 --out repro_hdm05 --scheduler tcp://10.0.0.5:8786   # on a Dask cluster
  humanpred reproduce --data hdm05 --out repro_paper --preset paper   # the paper's GP (absolute windows, zero mean)

--data hdm05 is the HDM05 grabHighR folder under $HUMANPRED_DATA (default ../shared/data); the standard
split trains on actors bd, bk, dg and tests on mm, tr. Fig. 5 also runs on the paper's 1-D synthetic data.
DIR receives fig4_theta.png, fig5_*.png, fig6_arm_per_joint.png, reach_1s_per_step.png, fig7_*.png,
results.json and results.md (tables, the paper's numbers, and whether each of its claims holds).
"""


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``reproduce`` subcommand; its ``func`` takes the Namespace and returns the exit code."""
    help_ = "Run the paper's experiments (Fig. 4-7, 1 s reaches); write figures, results.json, results.md."
    p = subparsers.add_parser("reproduce", help=help_, description=help_, epilog=EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true",
                   help="tiny sizes and few windows (under a minute; for tests and CI), not the paper's numbers")
    p.add_argument("--preset", default="default", choices=PRESETS,
                   help="the GP methods' preset: 'default' (relative windows; the linear prior for wrist and arm) or "
                   "'paper' (the paper's GP: absolute windows, zero mean); both fit the exact GP on each training "
                   "size, uncalibrated (default: %(default)s)")
    p.add_argument("--data", action=AppendSource, default="synthetic-reaches", metavar="PATH",
                   help="synthetic-reaches | hdm05 | PATH of reaching data (default: %(default)s); repeatable")
    p.add_argument("--clips", action="append", default=None, metavar="PATH",
                   help="whole clips added to the training data (e.g. a class folder of hdm05_more); repeatable")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    add_scheduler_options(p)
    p.add_argument("--seed", type=int, default=0, help="seed of data, split, windows and training "
                   "(default: %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)
    return p


def _spec(args: argparse.Namespace):
    """The data of ``--data`` / ``--clips``: one reaching source as its string (``hdm05`` included), else a list
    of :class:`~humanpred.data.sources.Source` with ``hdm05`` resolved to its folder."""
    from humanpred.data.sources import Source, sources_from_args
    from humanpred.evaluation.reproduce import resolve_data

    data = args.data if isinstance(args.data, list) else ([] if args.clips else [args.data])  # str: the default
    if len(data) == 1 and not args.clips:
        return data[0]
    return [Source(resolve_data(s.spec), s.whole_clips) for s in sources_from_args(data, args.clips)]


def run(args: argparse.Namespace) -> int:
    """``humanpred reproduce``: run the experiments, print the claims, return the exit code."""
    from humanpred._io import OutputBatch, check_outputs
    from humanpred.cli._safety import check_seed
    from humanpred.evaluation.reproduce import ReproduceConfig, reproduce

    if args.jobs < 1:
        raise InputError(f"--jobs must be >= 1, got {args.jobs}")
    check_seed(args.seed)
    inputs = args.data if isinstance(args.data, list) else [args.data]
    check_outputs({"--out": args.out}, [*inputs, *(args.clips or [])], folders=["--out"])
    cfg = ReproduceConfig.sized(quick=args.quick, preset=args.preset, seed=args.seed, jobs=args.jobs,
                                scheduler=args.scheduler, progress=not args.quiet)
    t0 = time.perf_counter()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.staging-"))
    try:  # everything is written aside, then replaces the folder's files together (or nothing does)
        results = reproduce(_spec(args), staging, cfg)
        with OutputBatch(out) as batch:
            for f in sorted(p for p in staging.rglob("*") if p.is_file()):
                os.replace(f, batch.stage(f.relative_to(staging)))
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    if batch.stale:
        print(f"removed {', '.join(map(str, batch.stale))}: left by an earlier run, not written by this one")
    for method, why in results["config"].get("skipped", {}).items():
        print(f"skipped {method}: {why}")
    for c in results["claims"]:
        holds = {True: "holds", False: "does not hold", None: "not tested"}[c["holds"]]
        ev = c["evidence"][0] if c["evidence"] else None
        nums = f" ({c['a']} {ev['a_mean']:.4f} vs {c['b']} {ev['b_mean']:.4f})" if ev else ""
        print(f"claim '{c['claim']}': {holds}{nums}")
    print(f"wrote {len(results['figures'])} figures, results.json and results.md to {args.out} "
          f"({time.perf_counter() - t0:.0f} s)")
    return 0
