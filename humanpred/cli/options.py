"""Options shared by several subcommands (one copy, imported by each command's module)."""

from __future__ import annotations

import argparse


def add_scheduler_options(p: argparse.ArgumentParser, work: str = "trajectory optimisation") -> None:
    """``--jobs`` and ``--scheduler`` (evaluate, reproduce, the sweep benchmarks): where the per-window (or per-fold)
    ``work`` runs, read by :class:`humanpred.evaluation.parallel.Executor` ``(args.jobs, args.scheduler)``."""
    p.add_argument("--jobs", type=int, default=1, help=f"worker processes for {work}, or the "
                   "workers of --scheduler local (default: %(default)s)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS|local",
                   help="run the per-window work on Dask: 'local' (a LocalCluster of --jobs workers on 127.0.0.1) "
                   "or a running scheduler's address, e.g. tcp://10.0.0.5:8786 (needs humanpred[dask])")
