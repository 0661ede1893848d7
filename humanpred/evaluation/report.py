"""Results as text: the Markdown table of an experiment and the atomic JSON writer."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from humanpred._io import atomic_write_text


def results_markdown(results: Mapping[str, Any], unit_scale: float = 1.0, unit: str = "") -> str:
    """A Markdown table: one row per (dataset, method), one column per joint: mean error ± SEM of the
    per-window mean, and the error at the last step."""
    lines = []
    for dataset, methods in results.items():
        if dataset == "config" or not isinstance(methods, Mapping):
            continue
        joints = [j for j in next(iter(methods.values())) if isinstance(next(iter(methods.values()))[j], dict)]
        head = " | ".join(f"{j} mean{unit} | {j} last step{unit}" for j in joints)
        lines += [f"**{dataset}**", "", f"| method | {head} |", "|---" * (1 + 2 * len(joints)) + "|"]
        for method, entry in methods.items():
            cells = []
            for j in joints:
                s = entry[j]
                sem_mean = s["sd"] / np.sqrt(s["n_windows"]) if s["n_windows"] > 1 else 0.0
                cells.append(f"{s['mean'] * unit_scale:.4f} ± {sem_mean * unit_scale:.4f}")
                cells.append(
                    f"{s['per_step_mean'][-1] * unit_scale:.4f} ± {s['per_step_sem'][-1] * unit_scale:.4f}"
                )
            lines.append(f"| {method} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def save_json(obj: Any, path: str | Path) -> Path:
    """Write JSON atomically (indent 1, finite floats only)."""
    return atomic_write_text(path, json.dumps(obj, indent=1, allow_nan=False) + "\n")


def without_timings(results: Any) -> Any:
    """``results`` less what differs between runs of the same experiment: timings (keys ending in ``_s``,
    holding ``_s_per_`` or ``time``) and where the work ran (``scheduler``). Two runs with the same seeds, locally
    or on Dask, give equal dumps of this."""
    if isinstance(results, Mapping):
        return {k: without_timings(v) for k, v in results.items()
                if not (k.endswith("_s") or "_s_per_" in k or "time" in k or k == "scheduler")}
    if isinstance(results, list):
        return [without_timings(v) for v in results]
    return results
