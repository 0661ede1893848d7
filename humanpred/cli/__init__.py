"""The ``humanpred`` command line: one module a command group, registered by :mod:`humanpred.cli.app`."""

from __future__ import annotations

from humanpred.cli.app import build_parser, main

__all__ = ["build_parser", "main"]
