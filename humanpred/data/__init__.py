"""Data: the paper's synthetic data, mocap loaders, reach segmentation, windowing, datasets.

Names are imported lazily (on first use), so ``import humanpred.data`` stays fast and a loader's
optional dependency (bvhio, h5py, ezc3d) is only needed when that loader is called.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import Any

# public name -> submodule of humanpred.data that defines it
_EXPORTS: dict[str, str] = {
    # containers and persistence
    "Dataset": "dataset",
    "REPRESENTATIONS": "dataset",
    # the paper's synthetic 1-D data and windowing
    "synthetic_splines": "synthetic.splines",
    "synthetic_dataset": "synthetic.splines",
    "make_windows": "windows",
    "Windows": "windows",
    "split_indices": "windows",
    # mocap clips and loaders
    "Clip": "clip",
    "load_asf_amc": "loaders.asf_amc",
    "parse_asf": "loaders.asf_amc",
    "parse_amc": "loaders.asf_amc",
    "load_bvh": "loaders.bvh",
    "load_humoro_hdf5": "loaders.humoro",
    "load_joint_text": "loaders.text",
    "load_c3d": "loaders.c3d",
    "fill_nan_gaps": "gaps",
    "load_clips": "mocap",
    "segment_reaches": "segmentation",
    "Reach": "segmentation",
    # datasets in the paper's representations
    "build_dataset": "mocap",
    "load_dataset": "mocap",
    "synthetic_reaches": "synthetic.reaches",
    "open_dataset": "sources",
    "Source": "sources",
    "sources_from_args": "sources",
    "concatenate_datasets": "dataset",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'humanpred.data' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(f"humanpred.data.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__


class _Package(types.ModuleType):
    """This package's module type: importing the deprecated module alias ``humanpred.data.synthetic_reaches``
    (the old path of :mod:`humanpred.data.synthetic.reaches`) must not replace the exported function of the same
    name. The import system sets a submodule as an attribute of its package; here that one assignment is
    dropped, so ``from humanpred.data import synthetic_reaches`` stays the function. The alias stays importable by
    ``from humanpred.data.synthetic_reaches import rest_posture`` (read from ``sys.modules``); only
    ``import humanpred.data.synthetic_reaches as m`` now binds the function, not the old module."""

    def __setattr__(self, name: str, value: Any) -> None:
        if isinstance(value, types.ModuleType) and _EXPORTS.get(name, name) != name:
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
