"""One module a file format: ASF (``asf``) and AMC (``amc``) with their forward kinematics (``asf_fk``) and
loader (``asf_amc``), BVH (``bvh``, naming schemes in ``bvh_names``), C3D, the humoro HDF5 layout, whitespace/CSV
text of joint positions; ``units`` parses the one ``units=`` value every loader takes, and ``isolated`` runs a
C library's read in a forked child.

Imported lazily through :mod:`humanpred.data` (``humanpred.data.load_bvh`` ...), so that a loader's optional
dependency (bvhio, h5py, ezc3d) is only needed when that loader is called.
"""

__all__: list[str] = []  # the loaders are exported by humanpred.data
