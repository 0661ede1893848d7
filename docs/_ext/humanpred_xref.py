"""Sphinx extension: a docstring's reference to a name of humanpred resolves to the entry that documents it.

The API reference documents a name once, at the package face that exports it (``humanpred.kinematics.fit_ik``),
while docstrings write it as their module sees it: by its defining module (``humanpred.kinematics.ik.fit_ik``),
bare (``fit_ik`` inside that module, ``Dataset`` where a module imports it, or a name that one entry alone
documents) or through a subclass that inherits a method (``GPDynamics.variance_curvature``). At
``missing-reference`` this finds the object the reference names, from the referring module (and class), and
links to the documented name of the same object. A reference that names no object, or one that no entry
documents, stays missing (and conf.py decides about it).
"""

from __future__ import annotations

import importlib
from typing import Any

PACKAGE = "humanpred"
_DOCUMENTED: dict[Any, str] = {}  # id(object), or (name, id(value)) of a constant -> its documented full name
_BY_LAST: dict[str, list[str]] = {}  # the last component of a documented name -> the documented names
_KEEP: list[Any] = []  # the objects themselves, so that their ids stay theirs


#: What :func:`locate` returns for a name that names nothing (None is a value a constant may have).
MISSING = object()


def locate(dotted: str) -> Any:
    """The object ``a.b.C.d`` names (the longest importable module, then attributes), or :data:`MISSING`; a
    module that fails to import with another error than ImportError raises it."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for p in parts[i:]:
            obj = getattr(obj, p, MISSING)
            if obj is MISSING:
                return MISSING
        return obj
    return MISSING


def _lookup(dotted: str) -> Any:
    """The object ``dotted`` names, or None (also for a module that fails to import: it names nothing here)."""
    try:
        obj = locate(dotted)
    except Exception:  # noqa: BLE001 - a module that fails to import names nothing here
        return None
    return None if obj is MISSING else obj


def _key(obj: Any) -> Any:
    """What identifies an object across its names: the function behind a method, classmethod or property."""
    obj = getattr(obj, "__func__", obj)
    return getattr(obj, "fget", obj)


def _documented(env: Any) -> dict[int, str]:
    if not _DOCUMENTED:
        for name, entry in env.get_domain("py").objects.items():
            if not name.startswith(PACKAGE + ".") or getattr(entry, "aliased", False):
                continue
            _BY_LAST.setdefault(name.rpartition(".")[2], []).append(name)
            obj = _lookup(name)
            if obj is None:
                continue
            _KEEP.append(obj)
            _DOCUMENTED.setdefault(_identity(name.rpartition(".")[2], obj), name)
    return _DOCUMENTED


def _identity(attr: str, obj: Any) -> Any:
    """A constant's value may be shared by unrelated names (1.0, "wrist"): it is known by its name and value."""
    if isinstance(obj, int | float | str | bool | tuple | frozenset | type(None)):
        return attr, id(obj)
    return id(_key(obj))


def _candidates(node: Any) -> list[str]:
    target = node.get("reftarget", "").lstrip("~.")
    module, cls = node.get("py:module"), node.get("py:class")
    out = [target]
    if module:
        if cls:
            out.append(f"{module}.{cls}.{target}")
        out.append(f"{module}.{target}")
    return out


def resolve(app: Any, env: Any, node: Any, contnode: Any) -> Any:
    """A reference node to the documented name of the object ``node`` names, or None."""
    if node.get("refdomain") != "py":
        return None
    documented = _documented(env)
    names = []
    for dotted in _candidates(node):
        obj = _lookup(dotted) if dotted.startswith(PACKAGE + ".") else None
        if obj is not None:
            names.append(documented.get(_identity(dotted.rpartition(".")[2], obj)))
    target = node.get("reftarget", "").lstrip("~.")
    if "." not in target and len(_BY_LAST.get(target, ())) == 1:  # a bare name that one entry documents
        names.append(_BY_LAST[target][0])
    for name in names:
        if name and name != node.get("reftarget"):
            ref = env.get_domain("py").resolve_any_xref(env, node["refdoc"], app.builder, name, node, contnode)
            if ref:
                return ref[0][1]
    return None


def setup(app: Any) -> dict[str, Any]:
    app.connect("missing-reference", resolve)
    return {"parallel_read_safe": True, "parallel_write_safe": True}

