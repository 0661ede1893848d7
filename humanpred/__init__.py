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

from humanpred._lazy import lazy_exports
from humanpred.errors import HumanPredError

__version__ = "0.1.0"

_SUBPACKAGES = ("kinematics", "representation", "data", "gp", "dynamics", "trajopt", "predictors", "plots",
                "evaluation", "viewer", "cli")

# public name -> the subpackage that defines it
_EXPORTS: dict[str, str] = {
    "HumanModel": "kinematics",
    "Dataset": "data",
    "open_dataset": "data",
    "load_asf_amc": "data",
    "synthetic_splines": "data",
    "TrajectoryGP": "gp",
    "GPDynamics": "dynamics",
    "Dynamics": "dynamics",
    "DifferentiableDynamics": "dynamics",
    "TrajOptProblem": "trajopt",
    "solve": "trajopt",
}

# the subpackages are reached lazily too (humanpred.predictors), but are not re-exported names of this module
__all__ = ["HumanPredError", "__version__", *sorted(_EXPORTS)]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, _SUBPACKAGES)
