"""GP presets: the one place where the "auto" settings of the GP dynamics are resolved from the data.

A preset is a set of rules; :func:`resolve_preset` applies one to a representation and a window count and
returns a frozen :class:`GPSettings`, which builds the :class:`~humanpred.dynamics.gp.GPDynamics` and is
recorded in model files (``humanpred fit``) and results files (``humanpred evaluate``, ``reproduce``).

- ``"default"``: for the wrist and arm representations (:data:`BENCHMARKED_REPRESENTATIONS`) relative
  windows, the linear prior mean, the sparse GP when the GP would get more than :data:`SPARSE_ABOVE` windows
  (its hyperparameters searched with :data:`SPARSE_GP_OPTIONS`, so that a fit on tens of thousands of windows
  takes minutes: benchmarks/build_pretrained.py, benchmarks/results/build_pretrained.json), and calibration on
  held-out motion classes with the ``"worst"`` objective, chosen by
  benchmarks/generalisation.py (benchmarks/results/generalisation_sparse_wrist_worst.json,
  generalisation_sparse_arm_worst.json), except that the wrist's calibration holds out every class alone and
  weighs the GP residual by the ``"balanced"`` objective (:data:`WRIST_CALIBRATION`); for the 1-D ``state``
  data absolute windows and for joint angles relative ones (benchmarks/results/representation_choice.json),
  both with the zero mean, the exact GP and no calibration, which that benchmark does not cover.
- ``"paper"``: the GP of Kratzer et al. (2018): absolute windows, zero mean, the exact GP, no calibration
  (what ``GPDynamics()`` builds).

Any setting can be given explicitly (an override); ``None`` or ``"auto"`` leaves it to the preset.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from humanpred.dynamics.calibration import OBJECTIVES, fold_count
from humanpred.dynamics.encoding import check_window_encoding, resolve_window_encoding
from humanpred.dynamics.means import PRIOR_MEANS, resolve_prior_mean
from humanpred.errors import InputError, UnknownNameError

if TYPE_CHECKING:
    from humanpred.data.dataset import Dataset
    from humanpred.dynamics.gp import GPDynamics

__all__ = [
    "BENCHMARKED_REPRESENTATIONS", "CALIBRATION_FOLDS", "CALIBRATION_OBJECTIVE", "GPSettings", "HISTORY", "HORIZON",
    "MAX_WINDOWS", "N_INDUCING", "PRESETS", "SPARSE_ABOVE", "SPARSE_GP_OPTIONS", "WRIST_CALIBRATION",
    "dynamics_for_data", "estimated_fit_s", "resolve_preset", "training_windows",
]

PRESETS = ("default", "paper")
#: T, past states per window (the paper's).
HISTORY = 10
#: D, predicted steps (the paper's: 0.25 s at 120 Hz).
HORIZON = 30
#: Training windows of the exact GP (seeded draw), whose fit costs O(N^3); the sparse GP takes every window
#: unless ``max_windows`` is given, which caps either GP.
MAX_WINDOWS = 1000
#: ``"default"`` fits the sparse GP when the GP would get more windows than this (all the data's windows, or
#: ``max_windows`` when given and fewer): above it the exact GP would see only a draw of MAX_WINDOWS of them.
SPARSE_ABOVE = 1000
#: The sparse GP's hyperparameter search under ``"default"``: on a seeded subset of ``n_subset`` windows (the
#: posterior then takes them all), at most ``max_iter`` L-BFGS-B iterations; one bound evaluation costs
#: O(n_subset M^2) (benchmarks/results/build_pretrained.json).
SPARSE_GP_OPTIONS = {"n_subset": 2000, "max_iter": 60}
#: Seconds on 2 cores (benchmarks/results/build_pretrained.json): the exact GP's fit on 1000 windows (it grows as
#: N^3; the joint-angle model's CPU time on a shared machine), the sparse GP's search under SPARSE_GP_OPTIONS and
#: one posterior pass per window at M = N_INDUCING (from the wrist's and the arm's quiet wall times: 11 and 7
#: passes over 46,879 windows in 47 s and 41 s).
FIT_S_EXACT_1000 = 400.0
FIT_S_SPARSE_SEARCH = 30.0
FIT_S_SPARSE_PER_WINDOW_PASS = 3.2e-5
#: M, inducing windows of the sparse GP.
N_INDUCING = 500
#: The objective of calibration over held-out folds (:mod:`humanpred.dynamics.calibration`).
CALIBRATION_OBJECTIVE = "worst"
#: Calibration folds (whole motion classes, dealt out; with one class, parts of its trajectories).
CALIBRATION_FOLDS = 5
#: The wrist's calibration under ``"default"``: every motion class its own fold (``calibration_folds=None``;
#: one class: 5 parts of its trajectories), so that a class the linear prior fits worse than constant velocity
#: is held out alone and keeps the prior's ridge penalty at constant velocity, and the residual weight by the
#: ``"balanced"`` objective (the ridge penalty still by the worst fold). Leave one class out, wrist, D = 30,
#: gp_multistep / vel_pred: mean 0.84, worst class 0.99, against 0.90 / 1.26 with 5 folds and ``"worst"`` and
#: 0.86 / 0.99 with every class alone and ``"worst"``; grabHighR in distribution 0.35 as with 5 folds
#: (benchmarks/results/generalisation_fit_wrist.json, generalisation_fit_wrist_linear.json,
#: generalisation_fit_wrist_linear_folds8.json). The arm keeps 5 folds and ``"worst"``.
WRIST_CALIBRATION = {"calibration_folds": None, "calibration_objective": "balanced"}
#: The representations benchmarks/generalisation.py chose the ``"default"`` rules on.
BENCHMARKED_REPRESENTATIONS = ("wrist", "arm")
_GP_KINDS = ("exact", "sparse")
_OVERRIDES = ("window_encoding", "mean", "gp", "max_windows", "n_inducing", "calibrate", "calibration_objective",
              "calibration_folds", "gp_options")


@dataclass(frozen=True)
class GPSettings:
    """The resolved settings of one GP dynamics model (what :func:`resolve_preset` returns).

    Attributes:
        preset: the preset the settings came from (:data:`PRESETS`).
        representation: the state representation they were resolved for.
        history: T, past states per window.
        window_encoding: ``"absolute"`` or ``"relative"`` (:mod:`humanpred.dynamics.encoding`).
        mean: the prior mean (:data:`humanpred.dynamics.means.PRIOR_MEANS`).
        gp: ``"exact"`` or ``"sparse"``.
        max_windows: training windows of the GP (a seeded draw); None: every window (the sparse GP's default).
        n_inducing: M, inducing windows of the sparse GP.
        calibrate: calibrate the residual weight and variance on held-out groups of the training data.
        calibration_objective: the objective of that calibration (:data:`humanpred.dynamics.calibration.OBJECTIVES`).
        calibration_folds: its held-out folds (at most; whole groups each); None: one per group.
        gp_options: keyword arguments of the GP as (name, value) pairs (``optimizer``, ``max_iter``, ...; absent:
            the GP's own).
        overrides: the names of the settings given explicitly rather than by the preset.
    """

    preset: str
    representation: str
    history: int
    window_encoding: str
    mean: str
    gp: str
    max_windows: int | None
    n_inducing: int
    calibrate: bool
    calibration_objective: str
    calibration_folds: int | None = CALIBRATION_FOLDS
    gp_options: tuple[tuple[str, Any], ...] = ()
    overrides: tuple[str, ...] = ()

    def dynamics_options(self) -> dict[str, Any]:
        """The keyword arguments of :class:`~humanpred.dynamics.gp.GPDynamics` (all but ``seed``)."""
        return {"history": self.history, "window_encoding": self.window_encoding, "mean": self.mean,
                "gp": self.gp, "max_windows": self.max_windows, "n_inducing": self.n_inducing,
                "calibrate": self.calibrate, "calibration_objective": self.calibration_objective,
                "calibration_folds": self.calibration_folds,
                "gp_options": dict(self.gp_options)}

    def build(self, seed: int = 0, **gp_options: Any) -> GPDynamics:
        """An unfitted GPDynamics with these settings; ``gp_options`` adds run-time GP options (``verbose``)."""
        from humanpred.dynamics.gp import GPDynamics

        options = self.dynamics_options()
        options["gp_options"].update(gp_options)
        return GPDynamics(seed=seed, **options)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable copy (for the ``config`` of results and the header of model files);
        ``calibration_folds`` only where it is not :data:`CALIBRATION_FOLDS` (a record without it means that)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        if out["calibration_folds"] == CALIBRATION_FOLDS:
            del out["calibration_folds"]
        out["gp_options"], out["overrides"] = dict(self.gp_options), list(self.overrides)
        return out


def _given(value: Any) -> bool:
    return value is not None and not (isinstance(value, str) and value == "auto")


def _auto_rules(preset: str, representation: str, n_windows: int, history: int, max_windows: int | None
                ) -> dict[str, Any]:
    """The preset's choice of every setting (before overrides); ``max_windows`` is the given cap or None."""
    if preset == "paper":
        return {"window_encoding": "absolute", "mean": "zero", "gp": "exact", "calibrate": False}
    benchmarked = representation in BENCHMARKED_REPRESENTATIONS
    n_gp = n_windows if max_windows is None else min(n_windows, max_windows)
    return {"window_encoding": resolve_window_encoding("auto", representation),
            "mean": resolve_prior_mean("auto", representation, history),
            "gp": "sparse" if benchmarked and n_gp > SPARSE_ABOVE else "exact",
            "calibrate": benchmarked}


def _kind_defaults(preset: str, gp: str) -> dict[str, Any]:
    """The settings that follow from the GP kind: its window cap and (``"default"``, sparse) its search."""
    if gp == "sparse":
        return {"max_windows": None, "gp_options": dict(SPARSE_GP_OPTIONS) if preset == "default" else {}}
    return {"max_windows": MAX_WINDOWS, "gp_options": {}}


def _check(settings: dict[str, Any]) -> None:
    check_window_encoding(settings["window_encoding"])
    if settings["mean"] not in PRIOR_MEANS:
        raise UnknownNameError("prior mean", str(settings["mean"]), PRIOR_MEANS)
    if settings["gp"] not in _GP_KINDS:
        raise UnknownNameError("GP kind", str(settings["gp"]), _GP_KINDS)
    if not isinstance(settings["calibrate"], bool):
        raise InputError(f"calibrate must be True, False or 'auto', got {settings['calibrate']!r}")
    if settings["calibration_objective"] not in OBJECTIVES:
        raise UnknownNameError("calibration objective", str(settings["calibration_objective"]), OBJECTIVES)
    for name in ("max_windows", "n_inducing", "calibration_folds"):
        if name != "n_inducing" and settings[name] is None:
            continue
        if isinstance(settings[name], bool) or int(settings[name]) != settings[name] or settings[name] < 1:
            raise InputError(f"{name} must be a positive integer, got {settings[name]!r}")


def resolve_preset(preset: str, representation: str, n_windows: int, history: int = HISTORY,
                   **overrides: Any) -> GPSettings:
    """The settings ``preset`` gives for ``n_windows`` training windows of ``representation`` data.

    Args:
        preset: one of :data:`PRESETS`.
        representation: the data's state representation (``state``, ``wrist``, ``arm``, ``joint_angles``).
        n_windows: one-step training windows the data holds (:func:`training_windows`).
        history: T.
        **overrides: explicit settings (the names of :class:`GPSettings` from ``window_encoding`` to
            ``gp_options``); None or ``"auto"`` leaves a setting to the preset.

    Raises:
        UnknownNameError: an unknown preset or setting name, or an unknown value of a named setting.
    """
    if preset not in PRESETS:
        raise UnknownNameError("preset", str(preset), PRESETS)
    unknown = sorted(set(overrides) - set(_OVERRIDES))
    if unknown:
        raise UnknownNameError("GP setting", unknown[0], _OVERRIDES)
    if int(history) != history or history < 1:
        raise InputError(f"history must be a positive integer, got {history!r}")
    given = {k: v for k, v in overrides.items() if _given(v)}
    settings = _auto_rules(preset, representation, int(n_windows), int(history), given.get("max_windows"))
    settings.update(n_inducing=N_INDUCING, calibration_objective=CALIBRATION_OBJECTIVE,
                    calibration_folds=CALIBRATION_FOLDS)
    if preset == "default" and representation == "wrist":
        settings.update(WRIST_CALIBRATION)
    settings.update({k: v for k, v in given.items() if k != "gp_options"})
    kind = _kind_defaults(preset, str(settings["gp"]))
    settings.setdefault("max_windows", kind["max_windows"])
    settings["gp_options"] = {**kind["gp_options"], **dict(given.get("gp_options") or {})}
    _check(settings)
    return GPSettings(preset=preset, representation=representation, history=int(history),
                      window_encoding=settings["window_encoding"], mean=settings["mean"], gp=settings["gp"],
                      max_windows=None if settings["max_windows"] is None else int(settings["max_windows"]),
                      n_inducing=int(settings["n_inducing"]),
                      calibrate=settings["calibrate"], calibration_objective=settings["calibration_objective"],
                      calibration_folds=None if settings["calibration_folds"] is None
                      else int(settings["calibration_folds"]),
                      gp_options=tuple(sorted(dict(settings["gp_options"]).items())),
                      overrides=tuple(k for k in _OVERRIDES if k in given))


def training_windows(trajectories: Sequence[np.ndarray], history: int) -> int:
    """One-step training windows (T past states + the next) that (n_frames_i, d) trajectories hold."""
    return int(sum(max(0, len(t) - history) for t in trajectories))


def dynamics_for_data(data: Dataset, preset: str = "default", history: int = HISTORY, seed: int = 0,
                      **overrides: Any) -> tuple[GPDynamics, GPSettings]:
    """An unfitted GPDynamics for ``data`` by ``preset`` (see :func:`resolve_preset`), and its settings.

    Fit it with ``dynamics.fit(data.trajectories, groups=data.classes)``: calibration holds out motion classes.
    """
    settings = resolve_preset(preset, data.representation, training_windows(data.trajectories, history), history,
                              **overrides)
    return settings.build(seed), settings


def estimated_fit_s(settings: GPSettings, n_windows: int, n_groups: int = 0) -> float:
    """About how long (s, on 2 cores) a fit of ``settings`` on ``n_windows`` windows of ``n_groups`` motion
    classes (0: unknown) takes: the search on its subset, then one posterior pass over the windows for the full
    fit, one per calibration fold and one for the variance scale (benchmarks/build_pretrained.py,
    benchmarks/results/build_pretrained.json)."""
    n = max(int(n_windows), 1)
    if settings.gp == "exact":
        return FIT_S_EXACT_1000 * (min(n, settings.max_windows or n) / 1000.0) ** 3
    passes = 1 + (fold_count(settings.calibration_folds, n_groups) + 1 if settings.calibrate else 0)
    return FIT_S_SPARSE_SEARCH + FIT_S_SPARSE_PER_WINDOW_PASS * n * passes * (settings.n_inducing / N_INDUCING) ** 2
