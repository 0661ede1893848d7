"""The exception hierarchy. Every error humanpred raises on purpose is a :class:`HumanPredError`."""

from __future__ import annotations


class HumanPredError(Exception):
    """Base class of every error humanpred raises on purpose."""


class InputError(HumanPredError, ValueError):
    """An array or argument has the wrong shape, dtype or value (NaN, inf, out of range)."""


class NotFittedError(HumanPredError, RuntimeError):
    """A model was used before ``fit`` was called."""


class NumericalError(HumanPredError, RuntimeError):
    """A numerical step failed (e.g. a Cholesky factorisation that stays indefinite with jitter)."""


class ModelFileError(HumanPredError, OSError):
    """A saved model file is missing, corrupted, of another kind, or from a newer format version."""


class ParseError(HumanPredError, ValueError):
    """A data file (ASF, AMC, BVH, CSV, HDF5, ...) is malformed; the message names the file and line."""

    def __init__(self, path: object, message: str, line: int | None = None) -> None:
        self.path = str(path)
        self.line = line
        where = f"{self.path}, line {line}" if line is not None else self.path
        super().__init__(f"{where}: {message}")


class ModelStructureError(HumanPredError, ValueError):
    """A URDF is not the expected upper-body model (missing frames, wrong number of joints)."""


class UnknownNameError(HumanPredError, KeyError):
    """An unknown method, frame, joint or representation name; the message lists the valid names."""

    def __init__(self, kind: str, name: str, valid: list[str] | tuple[str, ...]) -> None:
        self.kind, self.name, self.valid = kind, name, list(valid)
        super().__init__(f"unknown {kind} {name!r}; valid names: {', '.join(map(str, self.valid))}")

    def __str__(self) -> str:  # KeyError quotes its message otherwise
        return str(self.args[0])


class MissingDependencyError(HumanPredError, ImportError):
    """An optional dependency (an extra such as ``humanpred[lstm]``) is not installed; the message says
    which ``pip install`` provides it."""
