"""The "auto" rules of ``humanpred fit`` for mocap: which GP, and whether to calibrate.

:class:`~humanpred.dynamics.GPDynamics` itself keeps the paper's settings (exact GP, no calibration), which
``humanpred reproduce`` and the predictors of ``humanpred evaluate`` use. ``humanpred fit``, which builds
the model file a user streams from, resolves ``--gp auto`` and ``--calibrate auto`` (its defaults) here,
from benchmarks/generalisation.py (HDM05, 9 motion classes, leave one class out, D = 30; the README's
tables): for the wrist and arm representations the sparse GP on all windows with the linear prior, calibrated
on held-out training classes (objective ``"worst"``), was no worse than constant velocity on any of the 9
unseen classes (worst 0.985 wrist, 1.000 arm), as good in distribution (grabHighR 0.35 / 0.15 wrist), and its
90 % intervals covered 89 % on average (``"guarded"`` had the lower mean but left one class per representation
above 1: wrist jog 1.015, arm squat 1.013); the exact GP on a 400-window subset was worse than constant
velocity on 6 of 9 unseen classes. The 1-D ``state`` data and joint angles are not
covered by that benchmark and keep the paper's settings.
"""

from __future__ import annotations

from humanpred.errors import InputError

__all__ = ["MOCAP_REPRESENTATIONS", "DEFAULT_CALIBRATION_OBJECTIVE", "resolve_calibrate", "resolve_gp"]

#: Representations the mocap rules apply to (positions of HDM05-like skeletons).
MOCAP_REPRESENTATIONS = ("wrist", "arm")
#: The calibration objective ``humanpred fit`` uses by default.
DEFAULT_CALIBRATION_OBJECTIVE = "worst"


def resolve_gp(gp: str, representation: str, n_windows: int, max_windows: int) -> str:
    """``"auto"``: ``"sparse"`` for the mocap representations when the data has more windows than the exact
    GP would take (``max_windows``: the sparse GP uses them all), else ``"exact"``. Other values are checked
    and returned."""
    if gp == "auto":
        return "sparse" if representation in MOCAP_REPRESENTATIONS and n_windows > max_windows else "exact"
    if gp not in ("exact", "sparse"):
        raise InputError(f"gp must be 'auto', 'exact' or 'sparse', got {gp!r}")
    return gp


def resolve_calibrate(calibrate: bool | str, representation: str) -> bool:
    """``"auto"``: True for the mocap representations, else False; a bool is returned as it is."""
    if calibrate == "auto":
        return representation in MOCAP_REPRESENTATIONS
    if isinstance(calibrate, bool):
        return calibrate
    raise InputError(f"calibrate must be True, False or 'auto', got {calibrate!r}")
