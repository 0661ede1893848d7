"""Built-in synthetic data: the paper's 1-D splines and minimum-jerk reaches."""

from __future__ import annotations

from humanpred.data.synthetic.reaches import (  # noqa: F401
    GENERATOR_VERSION,
    TEST_ACTORS,
    minimum_jerk,
    rest_posture,
    synthetic_reaches,
)
from humanpred.data.synthetic.splines import (  # noqa: F401
    NOMINAL_FPS,
    SAMPLES_BETWEEN,
    SPLINE_VALUES,
    synthetic_dataset,
    synthetic_splines,
)

__all__ = [
    "GENERATOR_VERSION",
    "NOMINAL_FPS",
    "SAMPLES_BETWEEN",
    "SPLINE_VALUES",
    "TEST_ACTORS",
    "minimum_jerk",
    "rest_posture",
    "synthetic_dataset",
    "synthetic_reaches",
    "synthetic_splines",
]
