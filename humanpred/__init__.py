"""humanpred: predict human arm motion with Gaussian-process dynamics and trajectory optimisation.

Implements Kratzer, Toussaint & Mainprice, "Towards Combining Motion Optimization and Data Driven
Dynamical Models for Human Motion Prediction" (IEEE-RAS Humanoids 2018).

The main API is importable from here, lazily (``import humanpred`` loads neither Pinocchio nor scipy):

    >>> import humanpred
    >>> data = humanpred.open_dataset("synthetic-reaches", representation="joint_angles")
    >>> method = humanpred.predictors.get("ja_trajopt", representation="joint_angles")

Subpackages, lowest layer first: ``kinematics``, ``data``, ``gp``, ``dynamics``, ``trajopt``, ``predictors``,
``plots``, ``evaluation``, ``viewer``, ``cli`` (see DEVELOPERS.md for what each holds).
"""

from __future__ import annotations

import importlib
from typing import Any

from humanpred.errors import HumanPredError

__version__ = "0.1.0"

_SUBPACKAGES = ("kinematics", "representation", "data", "gp", "dynamics", "trajopt", "predictors", "plots",
                "evaluation", "viewer", "cli")

# public name -> the module that defines it
_EXPORTS: dict[str, str] = {
    "HumanModel": "humanpred.kinematics",
    "Dataset": "humanpred.data",
    "open_dataset": "humanpred.data",
    "load_asf_amc": "humanpred.data",
    "synthetic_splines": "humanpred.data",
    "TrajectoryGP": "humanpred.gp",
    "GPDynamics": "humanpred.dynamics",
    "Dynamics": "humanpred.dynamics",
    "DifferentiableDynamics": "humanpred.dynamics",
    "TrajOptProblem": "humanpred.trajopt",
    "solve": "humanpred.trajopt",
}

# the subpackages are reached lazily too (humanpred.predictors), but are not re-exported names of this module
__all__ = ["HumanPredError", "__version__", *sorted(_EXPORTS)]


def __getattr__(name: str) -> Any:
    if name in _SUBPACKAGES:
        value = importlib.import_module(f"humanpred.{name}")
    elif name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
    else:
        raise AttributeError(f"module 'humanpred' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(__all__) | set(_SUBPACKAGES) | set(globals()))
