"""Deprecated path: moved to :mod:`humanpred.data.loaders.bvh` (this alias goes in the next release)."""

from humanpred.errors import moved_module

__getattr__, __dir__ = moved_module(__name__, "humanpred.data.loaders.bvh")
