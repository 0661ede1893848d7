"""Sphinx extension: a docstring's reference to a name of humanpred resolves to the entry that documents it.

The API reference documents a name once, at the package face that exports it (``humanpred.kinematics.fit_ik``),
while docstrings write it as their module sees it: by its defining module (``humanpred.kinematics.ik.fit_ik``),
bare (``fit_ik`` inside that module, ``Dataset`` where a module imports it) or through a subclass that inherits a
method (``GPDynamics.variance_curvature``). At ``missing-reference`` this finds the object the reference names,
from the referring module (and class), and links to the documented name of the same object. A reference that
names no object, or an object the reference does not document, stays missing (and conf.py decides about it).
"""

from __future__ import annotations

import importlib
from typing import Any

PACKAGE = "humanpred"
_DOCUMENTED: dict[int, str] = {}  # id(object) -> its documented full name (filled on first use)
_KEEP: list[Any] = []  # the objects themselves, so that their ids stay theirs


def _lookup(dotted: str) -> Any:
    """The object ``a.b.C.d`` names (the longest importable module, then attributes), or None."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        except Exception:  # noqa: BLE001 - a module that fails to import names nothing here
            return None
        for p in parts[i:]:
            obj = getattr(obj, p, None)
            if obj is None:
                return None
        return obj
    return None


def _key(obj: Any) -> Any:
    """What identifies an object across its names: the function behind a method, classmethod or property."""
    obj = getattr(obj, "__func__", obj)
    return getattr(obj, "fget", obj)


def _documented(env: Any) -> dict[int, str]:
    if not _DOCUMENTED:
        for name, entry in env.get_domain("py").objects.items():
            if not name.startswith(PACKAGE + ".") or getattr(entry, "aliased", False):
                continue
            obj = _lookup(name)
            if obj is None or isinstance(obj, int | float | str | bool | tuple | frozenset):
                continue  # a constant's value is shared by unrelated names
            _KEEP.append(obj)
            _DOCUMENTED.setdefault(id(_key(obj)), name)
    return _DOCUMENTED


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
    for dotted in _candidates(node):
        obj = _lookup(dotted) if dotted.startswith(PACKAGE + ".") else None
        name = documented.get(id(_key(obj))) if obj is not None else None
        if name and name != node.get("reftarget"):
            domain = env.get_domain("py")
            ref = domain.resolve_any_xref(env, node["refdoc"], app.builder, name, node, contnode)
            if ref:
                return ref[0][1]
    return None


def setup(app: Any) -> dict[str, Any]:
    app.connect("missing-reference", resolve)
    return {"parallel_read_safe": True, "parallel_write_safe": True}

