"""Data: the paper's synthetic data, mocap loaders, reach segmentation, windowing, datasets.

Names are imported lazily (on first use), so ``import humanpred.data`` stays fast and a loader's
optional dependency (bvhio, h5py, ezc3d) is only needed when that loader is called.
"""

from __future__ import annotations

from humanpred._lazy import lazy_exports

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

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
