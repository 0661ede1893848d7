"""Sphinx extension: the API reference and the notebooks, generated at build time from the package itself.

At ``builder-inited`` it walks :mod:`humanpred` with :func:`pkgutil.walk_packages`, so a module added to the
package appears in the reference without editing a page, and writes one page per public module under
``docs/api/generated/`` (git-ignored):

- a package face with ``__all__`` (``humanpred.gp``) documents the names of its ``__all__`` there, at the path
  users import them from; autodoc adds the defining module as ``:canonical:``, so both names resolve;
- any other module documents the public names defined in its own source (top-level ``def``, ``class`` and
  assignments, no leading underscore), except those already documented at an enclosing package face,
  which its page lists with links instead of a second entry;
- modules or packages whose name starts with ``_`` (``__main__`` included) are skipped.

It also copies ``notebooks/*.ipynb`` into ``docs/notebooks/`` (git-ignored) for myst-nb to execute.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
import re
import shutil
import types
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

PACKAGE = "humanpred"
DOCS = Path(__file__).resolve().parents[1]
GENERATED = DOCS / "api" / "generated"
NOTEBOOKS_SRC = DOCS.parent / "notebooks"
NOTEBOOKS_DST = DOCS / "notebooks"
ORIGINS: dict[str, str] = {}  # documented full name of a constant -> the module that defines it (set by walk)


@dataclass
class ModuleEntry:
    """One public module: what its page documents and what it only links to."""

    name: str
    is_package: bool
    summary: str
    members: list[tuple[str, str]] = field(default_factory=list)  # (name, autodoc kind)
    elsewhere: list[tuple[str, str]] = field(default_factory=list)  # (name, documented at this full name)


def _defined_names(module: types.ModuleType) -> list[str]:
    """Public top-level names defined (not imported) in the module's own source, in source order."""
    try:
        source = inspect.getsource(module)
    except (OSError, TypeError):
        return []
    names: list[str] = []
    for node in ast.parse(source).body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            targets = [node.name]
        elif isinstance(node, ast.Assign):
            targets = [t.id for t in node.targets if isinstance(t, ast.Name)]
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and node.value is not None:
            targets = [node.target.id]
        else:
            targets = []
        names += [n for n in targets if not n.startswith("_") and n not in names and hasattr(module, n)]
    return names


def _kind(obj: Any) -> str:
    if inspect.isclass(obj):
        return "exception" if issubclass(obj, BaseException) else "class"
    if inspect.isfunction(obj) or inspect.isbuiltin(obj):
        return "function"
    return "data"


def _key(obj: Any, name: str) -> tuple[int, str]:
    return (id(obj), name if _kind(obj) == "data" else "")


def _summary(module: types.ModuleType) -> str:
    doc = inspect.getdoc(module) or ""
    return doc.split("\n\n")[0].replace("\n", " ").strip()


def walk(package: str = PACKAGE) -> list[ModuleEntry]:
    """The public modules of ``package``, sorted by name."""
    root = importlib.import_module(package)
    names = [package] + [m.name for m in pkgutil.walk_packages(root.__path__, package + ".")]
    modules: dict[str, types.ModuleType] = {}
    for name in sorted(names):
        if not any(part.startswith("_") for part in name.split(".")):
            modules[name] = importlib.import_module(name)
    # where each object is documented: at the outermost subpackage face whose __all__ exports it (humanpred.gp.
    # TrajectoryGP, the path DESIGN.md names), the top-level shortcuts only for what no subpackage face exports.
    # Constants are matched by name too: small ints and strings are shared objects (GP_FORMAT_VERSION is
    # DYNAMICS_FORMAT_VERSION).
    documented_at: dict[tuple[int, str], str] = {}
    for name in sorted(modules, key=lambda n: (n == package, n.count("."))):
        exported = getattr(modules[name], "__all__", None)
        if exported is None or not hasattr(modules[name], "__path__"):
            continue
        for member in exported:  # not where the name is also a module's (humanpred.trajopt.solve)
            if not member.startswith("__") and f"{name}.{member}" not in modules:
                documented_at.setdefault(_key(getattr(modules[name], member), member), f"{name}.{member}")
    entries = []
    for name, module in modules.items():
        exported = getattr(module, "__all__", None)
        candidates = [n for n in exported if not n.startswith("__")] if exported is not None else []
        defined = _defined_names(module)
        candidates += [n for n in defined if n not in candidates]
        entry = ModuleEntry(name, hasattr(module, "__path__"), _summary(module))
        for member in candidates:
            obj = getattr(module, member)
            full = documented_at.get(_key(obj, member), f"{name}.{member}")
            if _kind(obj) == "data" and member in defined:
                ORIGINS[full] = name
            if full != f"{name}.{member}":
                entry.elsewhere.append((member, full))
            else:
                entry.members.append((member, _kind(obj)))
        entries.append(entry)
    return entries


def _title(text: str, char: str = "=") -> str:
    return f"{text}\n{char * len(text)}\n"


_SECTION = re.compile(r"^(Args|Arguments|Parameters|Returns|Raises|Yields|Attributes|Examples?|Notes?):\s*$")


def summary(full: str) -> str:
    """The first paragraph of an object's docstring (a constant's: of its ``#:`` comment), on one line.

    autosummary's own tables cut at the first ". " ("Eq. (5) as data." became "Eq."), hence this.
    """
    module, _, name = full.rpartition(".")
    obj = getattr(importlib.import_module(module), name)
    if _kind(obj) == "data":
        from sphinx.pycode import ModuleAnalyzer

        try:
            doc = "\n".join(ModuleAnalyzer.for_module(ORIGINS.get(full, module)).find_attr_docs().get(("", name), []))
        except Exception:  # noqa: BLE001 - no source to analyse
            doc = ""
    else:
        doc = inspect.getdoc(obj) or ""
    first = []
    for line in doc.strip().splitlines():
        if not line.strip() or _SECTION.match(line.strip()):
            break
        first.append(line.strip())
    return " ".join(first)


def summary_table(names: list[str]) -> list[str]:
    """reST list-table: a link to each object and its summary."""
    lines = [".. list-table::", "   :widths: 30 70", ""]
    for full in names:
        lines += [f"   * - :py:obj:`~{full}`", f"     - {summary(full) or ' '}"]
    return lines + [""]


def module_page(entry: ModuleEntry) -> str:
    """The reST of one module page."""
    lines = [_title(f"``{entry.name}``"), f".. automodule:: {entry.name}", "   :no-members:", ""]
    if entry.members:
        lines += summary_table([f"{entry.name}.{m}" for m, _ in entry.members])
    if entry.elsewhere:
        refs = ", ".join(f":py:obj:`{m} <{full}>`" for m, full in entry.elsewhere)
        lines += [f"Documented at the package that exports them: {refs}.", ""]
    for member, kind in entry.members:
        lines.append(f".. auto{kind}:: {entry.name}.{member}")
        if kind in ("class", "exception"):
            lines += ["   :members:", "   :show-inheritance:"]
        lines.append("")
    return "\n".join(lines)


def index_page(entries: list[ModuleEntry]) -> str:
    """The reST of the generated module list: a toctree with one line per module, and a table of summaries."""
    lines = [".. toctree::", "   :hidden:", ""] + [f"   /api/generated/{e.name}" for e in entries] + [""]
    lines += [".. list-table::", "   :header-rows: 1", "   :widths: 35 65", "", "   * - module", "     - holds"]
    for e in entries:
        lines += [f"   * - :doc:`{e.name} </api/generated/{e.name}>`", f"     - {e.summary or ' '}"]
    lines.append("")
    return "\n".join(lines)


def benchmarks_page(root: Path = DOCS.parent) -> str:
    """reST list of ``benchmarks/*.py``: each script's summary, its command line and its result files."""
    lines = []
    for script in sorted((root / "benchmarks").glob("*.py")):
        doc = ast.get_docstring(ast.parse(script.read_text(encoding="utf-8"))) or ""
        summary = doc.split("\n\n")[0].replace("\n", " ").strip()
        commands = [ln.strip() for ln in doc.splitlines() if ln.strip().startswith("python benchmarks/")]
        results = sorted((root / "benchmarks" / "results").glob(f"{script.stem}*.json"))
        lines += [f"``benchmarks/{script.name}``", f"   {summary or '(no module docstring)'}", ""]
        if commands:
            lines += ["   .. code-block:: bash", ""] + [f"      {c}" for c in commands] + [""]
        if results:
            lines += ["   Results: " + ", ".join(f"``benchmarks/results/{r.name}``" for r in results), ""]
    return "\n".join(lines) + "\n"


def errors_page() -> str:
    """reST table of the exception (and warning) classes of :mod:`humanpred.errors`, with their summaries."""
    errors = importlib.import_module(f"{PACKAGE}.errors")
    names = [n for n, obj in vars(errors).items()
             if inspect.isclass(obj) and obj.__module__ == errors.__name__ and issubclass(obj, Warning | Exception)]
    return "\n".join(summary_table([f"{errors.__name__}.{n}" for n in names])) + "\n"


def _write_if_changed(path: Path, text: str) -> None:
    """Rewrite only changed pages, so an incremental build does not re-read every page."""
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


def generate(app: Any = None) -> list[ModuleEntry]:
    """Write the API pages and copy the notebooks; returns the module entries."""
    entries = walk()
    GENERATED.mkdir(parents=True, exist_ok=True)
    pages = {f"{e.name}.rst": module_page(e) for e in entries} | {"modules.rst": index_page(entries)}
    # snippets other pages include (they are no documents of their own: see exclude_patterns in conf.py)
    pages |= {"_benchmarks.rst": benchmarks_page(), "_errors.rst": errors_page()}
    for stale in [*GENERATED.glob("*.rst"), *GENERATED.glob("*.md")]:
        if stale.name not in pages:
            stale.unlink()
    for name, text in pages.items():
        _write_if_changed(GENERATED / name, text)
    NOTEBOOKS_DST.mkdir(exist_ok=True)
    for nb in sorted(NOTEBOOKS_SRC.glob("*.ipynb")):
        dst = NOTEBOOKS_DST / nb.name
        if not dst.is_file() or dst.read_bytes() != nb.read_bytes():
            shutil.copyfile(nb, dst)
    return entries


def constant_docstrings(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """A constant's documentation is its ``#:`` comment, also where a package face re-exports it.

    autodoc looks for the comment only in the module named in the directive (the face) and otherwise shows the
    docstring of the value's type (an ndarray's): take the comment from the defining module, or show nothing.
    """
    if what != "data":
        return
    from sphinx.pycode import ModuleAnalyzer

    module, _, attr = name.rpartition(".")
    for where in dict.fromkeys([module, ORIGINS.get(name, module)]):
        try:
            comment = ModuleAnalyzer.for_module(where).find_attr_docs().get(("", attr))
        except Exception:  # noqa: BLE001 - no source to analyse
            comment = None
        if comment:
            lines[:] = [line.rstrip("\n") for line in comment]
            return
    lines.clear()


def setup(app: Any) -> dict[str, Any]:
    app.connect("builder-inited", generate)
    app.connect("autodoc-process-docstring", constant_docstrings, priority=600)  # after napoleon: raw reST
    return {"parallel_read_safe": True, "parallel_write_safe": True}


def cli_parser() -> Any:
    """:func:`humanpred.cli.app.build_parser` with every epilog as a literal block, for sphinx-argparse.

    The epilogs are terminal text (``RawDescriptionHelpFormatter``: examples with continuation lines) that
    sphinx-argparse would otherwise parse as reST; as literal blocks they read as ``--help`` prints them.
    """
    import argparse
    import textwrap

    from humanpred.cli.app import build_parser

    parser = build_parser()
    stack = [parser]
    while stack:
        p = stack.pop()
        if p.epilog:
            p.epilog = "::\n\n" + textwrap.indent(p.epilog.rstrip(), "   ")
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                stack += list(action.choices.values())
    return parser
