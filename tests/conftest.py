"""Shared fixtures: where the real data lives, and the finite-difference Jacobian check."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def data_root() -> Path:
    """HUMANPRED_DATA, defaulting to ../shared/data beside the project root."""
    return Path(os.environ.get("HUMANPRED_DATA", ROOT.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The shared data folder. Missing data skips locally but fails under CI=true."""
    root = data_root()
    _require((root / "hdm05_reach").is_dir(), f"shared data not found at {root} (set HUMANPRED_DATA)")
    return root


def _require(present: bool, msg: str) -> None:
    """Skip locally, fail under CI=true, when data is missing."""
    if not present:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(msg)
        pytest.skip(msg)


@pytest.fixture(scope="session")
def hdm05_dir(shared_data: Path) -> Path:
    return shared_data / "hdm05_reach"


@pytest.fixture(scope="session")
def hdm05_more_dir(shared_data: Path) -> Path:
    """../shared/data/hdm05_more: eight more HDM05 classes (whole motions), skeletons in asf/."""
    root = shared_data / "hdm05_more"
    _require((root / "asf").is_dir(), f"hdm05_more not found at {root} (set HUMANPRED_DATA)")
    return root


# ---- fitted models shared by the test files (session-scoped: tests read them, never modify them) ----------
SPARSE_FIT_OPTIONS = ("--data", "synthetic-reaches", "--representation", "wrist", "--max-iter", "3",
                      "--n-inducing", "20", "--quiet")


@pytest.fixture(scope="session")
def small_gps() -> dict[str, tuple]:
    """The small exact GP: gp_multistep (150 windows, fixed hyperparameters: fast) per representation, fitted on
    the first 9 of 12 synthetic reaches; its ``joint_angles`` entry is the joint-angle model. {rep: (predictor,
    dataset)}."""
    from humanpred import predictors
    from humanpred.data.sources import open_dataset

    out = {}
    for rep in ("wrist", "arm", "joint_angles"):
        data = open_dataset("synthetic-reaches", rep, n_trajectories=12)
        p = predictors.get("gp_multistep", representation=rep, max_windows=150, optimize=False)
        out[rep] = (p.fit(data.trajectories[:9]), data)
    return out


@pytest.fixture(scope="session")
def wrist_gp_file(tmp_path_factory) -> tuple[Path, object]:
    """A wrist GPDynamics (relative windows, 150 windows, fixed hyperparameters) fitted on the first 20 synthetic
    reaches and saved as ``humanpred fit`` saves it: (model path, the dataset)."""
    from humanpred.data.sources import open_dataset
    from humanpred.dynamics.gp import GPDynamics

    data = open_dataset("synthetic-reaches", "wrist")
    dyn = GPDynamics(history=10, window_encoding="relative", max_windows=150, optimize=False)
    dyn.fit(data.trajectories[:20])
    path = tmp_path_factory.mktemp("wrist_gp") / "wrist.npz"
    dyn.save(path, extra={"representation": "wrist", "fps": data.fps, "state_names": data.state_names})
    return path, data


@pytest.fixture(scope="session")
def sparse_gp_file(tmp_path_factory) -> tuple[Path, str]:
    """The sparse GP: ``humanpred fit`` of the ``default`` preset on the synthetic reaches' wrist (more windows
    than presets.SPARSE_ABOVE: the calibrated sparse GP, M = 20, 3 iterations) with
    :data:`SPARSE_FIT_OPTIONS`: (model path, what fit printed)."""
    import contextlib
    import io

    from humanpred.cli import main

    path = tmp_path_factory.mktemp("sparse_gp") / "sparse.npz"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        rc = main(["fit", *SPARSE_FIT_OPTIONS, "--out", str(path)])
    assert rc == 0, printed.getvalue()
    return path, printed.getvalue()
