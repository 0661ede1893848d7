"""Helpers every ``humanpred`` command module shares: the subcommand parser with its example, and parsing of
comma-separated vectors and method lists."""

from __future__ import annotations

import argparse

import numpy as np

from humanpred._validation import check_finite
from humanpred.errors import InputError


def _formatter(prog: str) -> argparse.HelpFormatter:
    return argparse.RawDescriptionHelpFormatter(prog, max_help_position=32)


def _add(sub: argparse._SubParsersAction, name: str, help_: str, example: str) -> argparse.ArgumentParser:
    return sub.add_parser(
        name, help=help_, description=help_, epilog=f"example:\n  {example}", formatter_class=_formatter
    )


def _methods(text: str) -> list[str]:
    from humanpred.cli._safety import parse_methods

    return parse_methods(text)


def _parse_vector(text: str, what: str) -> np.ndarray:
    try:
        v = np.array([float(x) for x in text.split(",")])
    except ValueError:
        raise InputError(f"{what} must be comma-separated numbers, e.g. 0.4,-0.2,0.3; got {text!r}") from None
    return check_finite(what, v, fix=f"give finite numbers, got {text!r}")
