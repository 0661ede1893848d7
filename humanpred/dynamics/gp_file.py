"""The model file of a GPDynamics: npz arrays plus a JSON header (no pickle), written atomically.

Header: ``format`` (:data:`DYNAMICS_FORMAT`), ``format_version`` (:data:`DYNAMICS_FORMAT_VERSION`), the
settings (``config``), ``dim``, ``n_windows``, the GP's training windows (``training_windows``: their count,
shape and hash, :func:`windows_record`; a sparse GP's file keeps its inducing windows and posterior, not the
training windows, so the record names what trained it), the GP's own header (``gp``), the prior mean's name and fit
information (``prior``), the calibration (:meth:`~humanpred.dynamics.calibration_value.Calibration.to_dict`)
and the caller's metadata (``extra``, e.g. fps and representation). Arrays: the GP's (``gp__*``), the
normalisation (``in_mean``, ``in_scale``, ``out_mean``, ``out_scale``, (d,) each) and the prior's
(``prior_A`` (d, T, d), ``prior_b`` (d,)). A file of another format version is refused with what to do.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from humanpred._io import NPZ_READ_ERRORS, atomic_savez, check_format, read_npz_header
from humanpred.dynamics.calibration_value import Calibration
from humanpred.dynamics.encoding import WindowEncoding
from humanpred.dynamics.means import AffineMean
from humanpred.dynamics.pretrained import resolve_model
from humanpred.errors import HumanPredError, MissingDependencyError, ModelFileError, NotFittedError
from humanpred.gp.exact import GP_FORMAT, GP_FORMAT_VERSION, TrajectoryGP

__all__ = ["DYNAMICS_FORMAT", "DYNAMICS_FORMAT_VERSION", "read_dynamics", "sparse_gp_class", "windows_record",
           "write_dynamics"]

DYNAMICS_FORMAT = "humanpred.gp_dynamics"
DYNAMICS_FORMAT_VERSION = 5
#: Decimals the training windows are rounded to before hashing (state units: 1e-9 m or rad).
HASH_DECIMALS = 9
M = TypeVar("M")


def sparse_gp_class() -> Any:
    """:class:`humanpred.gp.sparse.SparseTrajectoryGP`, or MissingDependencyError saying why it cannot load."""
    try:
        from humanpred.gp.sparse import SparseTrajectoryGP
    except ImportError as exc:
        raise MissingDependencyError(f"gp='sparse' needs humanpred.gp.sparse.SparseTrajectoryGP ({exc})") from exc
    return SparseTrajectoryGP


def windows_record(past: np.ndarray, nxt: np.ndarray) -> dict[str, Any]:
    """The record of a GP's training windows, past (N, T, d) and next states (N, d): ``n``, ``shape`` (T, d)
    and ``sha256`` of both rounded to :data:`HASH_DECIMALS` decimals (C order, little-endian float64), so the
    data a model was fitted on can be checked without storing it."""
    h = hashlib.sha256()
    for a in (past, nxt):
        h.update(np.ascontiguousarray(np.round(np.asarray(a, dtype=np.float64), HASH_DECIMALS) + 0.0, dtype="<f8"))
    return {"n": int(len(past)), "shape": [int(past.shape[1]), int(past.shape[2])], "sha256": h.hexdigest()}


def write_dynamics(model: Any, path: str | os.PathLike[str], extra: dict[str, Any] | None = None) -> Path:
    """Write a fitted GPDynamics to ``path`` (see the module docstring); returns the path."""
    if model.gp_ is None:
        raise NotFittedError("nothing to save: call fit first")
    gp_json, gp_arrays = model.gp_.state_dict()
    prior = model.prior_
    header = {
        "format": DYNAMICS_FORMAT,
        "format_version": DYNAMICS_FORMAT_VERSION,
        "config": model.get_config(),
        "dim": model.dim_,
        "n_windows": model.n_windows_,
        "training_windows": model.training_windows_,
        "gp": gp_json,
        "prior": None if prior is None else {"name": prior.name, "info": prior.info},
        "calibration": model.calibration_.to_dict(),
        "extra": extra or {},
    }
    arrays = {f"gp__{k}": v for k, v in gp_arrays.items()}
    arrays.update(in_mean=model.in_mean_, in_scale=model.in_scale_, out_mean=model.out_mean_,
                  out_scale=model.out_scale_)
    if prior is not None:
        arrays.update(prior_A=prior.A, prior_b=prior.b)
    arrays["header"] = np.array(json.dumps(header))
    atomic_savez(Path(path), arrays)
    return Path(path)


def _check_version(header: dict[str, Any], path: Path) -> None:
    """ModelFileError for a file of an older format version: its layout is not read, the model is refitted."""
    version = header["format_version"]
    if version != DYNAMICS_FORMAT_VERSION:
        raise ModelFileError(f"{path}: a GPDynamics file of format version {version}; this humanpred reads version "
                             f"{DYNAMICS_FORMAT_VERSION} only: refit the model with `humanpred fit` (or "
                             "GPDynamics.fit and save)")


def _read_gp(header: dict[str, Any], z: Any, kind: str, path: Path) -> Any:
    """The fitted exact or sparse GP stored in header["gp"] and the ``gp__*`` arrays."""
    if kind == "sparse":
        from humanpred.gp.sparse import SPARSE_GP_FORMAT, SPARSE_GP_FORMAT_VERSION

        check_format(header["gp"], SPARSE_GP_FORMAT, SPARSE_GP_FORMAT_VERSION, f"{path}: header['gp']")
    else:
        check_format(header["gp"], GP_FORMAT, GP_FORMAT_VERSION, f"{path}: header['gp']")
    gp_arrays = {k[4:]: z[k] for k in z.files if k.startswith("gp__")}
    gp_cls = sparse_gp_class() if kind == "sparse" else TrajectoryGP
    return gp_cls.from_state_dict(header["gp"], gp_arrays)


def _restore(cls: type[M], header: dict[str, Any], z: Any, path: Path) -> M:
    """A GPDynamics of the header's settings with the stored GP, encoding, prior and calibration."""
    model: Any = cls(**dict(header["config"]))
    model.gp_ = _read_gp(header, z, model.gp, path)
    prior = header["prior"]
    model.encoding_ = WindowEncoding(model.window_encoding, model.normalize, center_outputs=prior is None)
    model.encoding_.set_state(z["in_mean"], z["in_scale"], z["out_mean"], z["out_scale"])
    if prior is not None:
        model.prior_ = AffineMean(prior["name"], z["prior_A"], z["prior_b"], prior.get("info"))
    model.calibration_ = Calibration.from_dict(header["calibration"], str(path))
    model.dim_ = int(header["dim"])
    model.n_windows_ = int(header["n_windows"])
    model.training_windows_ = header["training_windows"]
    model.extra_ = dict(header["extra"])
    return model


def read_dynamics(cls: type[M], path: str | os.PathLike[str]) -> M:
    """Read a file written by :func:`write_dynamics` as a ``cls`` (GPDynamics); ModelFileError naming the file
    and what to do when it is missing, damaged, of another format version or inconsistent. ``path`` may name a
    pretrained model (:func:`humanpred.dynamics.pretrained.resolve_model`: an existing file of that name wins)."""
    path = resolve_model(path)
    header, z = read_npz_header(path, DYNAMICS_FORMAT, DYNAMICS_FORMAT_VERSION)
    try:
        with z:
            _check_version(header, path)
            return _restore(cls, header, z, path)
    except ModelFileError:
        raise
    except HumanPredError as exc:
        raise ModelFileError(f"{path}: inconsistent GPDynamics file ({exc}); "
                             "re-fit it with `humanpred fit`") from None
    except (KeyError, TypeError, ValueError, AttributeError, OverflowError, *NPZ_READ_ERRORS) as exc:
        raise ModelFileError(f"{path}: damaged or inconsistent GPDynamics file ({type(exc).__name__}: {exc}); "
                             "re-fit it with `humanpred fit`") from None
