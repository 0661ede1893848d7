"""``humanpred models``: list the pretrained models (:mod:`humanpred.dynamics.pretrained`)."""

from __future__ import annotations

import argparse

from humanpred.cli.common import _add

__all__ = ["add_parser", "cmd_models"]


def cmd_models(args: argparse.Namespace) -> int:
    """List the pretrained models: their names load wherever a model file does."""
    from humanpred.dynamics.pretrained import pretrained_dir, pretrained_models

    known = pretrained_models()
    if not known:
        print(f"no pretrained models installed (looked in {pretrained_dir()})")
        return 0
    width = max(map(len, known))
    for name, m in known.items():
        print(f"{name:<{width}}  {m.summary}")
    print(f"\n(in {pretrained_dir()}; each has a model card <name>.md; use a name wherever a model file goes: "
          f"humanpred predict --model {next(iter(known))} ...)")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """The ``models`` subcommand."""
    p = _add(sub, "models", "List the pretrained models (their names work wherever a model file does).",
             "humanpred models\n  humanpred predict --model hdm05-wrist --data CLIP --at 0.5s --goal-from-data "
             "--out p.npz")
    p.set_defaults(func=cmd_models)
