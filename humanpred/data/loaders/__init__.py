"""One module a file format: ASF/AMC, BVH, C3D, the humoro HDF5 layout, whitespace/CSV text of joint positions.

Imported lazily through :mod:`humanpred.data` (``humanpred.data.load_bvh`` ...), so that a loader's optional
dependency (bvhio, h5py, ezc3d) is only needed when that loader is called.
"""

__all__: list[str] = []  # the loaders are exported by humanpred.data
