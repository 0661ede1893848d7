"""Lazy package faces (PEP 562): a package names what it exports and where each name is defined, and a name's
module is imported on first use, so importing the package loads no heavy or optional dependency."""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Iterable, Mapping
from typing import Any


def lazy_exports(package: str, exports: Mapping[str, str], submodules: Iterable[str] = ()
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` for the package ``package``.

    ``exports`` maps a public name to the module that defines it, relative to ``package`` (``"loaders.bvh"``
    for ``humanpred.data.loaders.bvh``); ``submodules`` are subpackages reached as attributes
    (``humanpred.predictors``) without being exported names. A resolved name is stored in the package's
    namespace, so ``__getattr__`` runs once per name. A package face uses it as
    ``__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)``.
    """
    exports = dict(exports)
    submodules = tuple(submodules)

    def module_getattr(name: str) -> Any:
        if name in exports:
            value = getattr(importlib.import_module(f"{package}.{exports[name]}"), name)
        elif name in submodules:
            value = importlib.import_module(f"{package}.{name}")
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        setattr(sys.modules[package], name, value)
        return value

    def module_dir() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(exports) | set(submodules))

    return module_getattr, module_dir
