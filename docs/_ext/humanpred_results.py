"""The ``results-table`` directive and the results' substitutions: the site's numbers from benchmarks/results/.

In a page, ``{results-table} NAME`` (a fenced MyST directive) renders table NAME of ``benchmarks/report.py`` with
the files, commands and configurations behind it, and ``{{ NAME }}`` quotes one number of
``report.values()``. A page that uses a table is rebuilt when one of its result files changes.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
import report  # noqa: E402  (benchmarks/report.py)


class ResultsTable(SphinxDirective):
    """``{results-table} NAME``: the table and its provenance, parsed as Markdown into the page."""

    required_arguments = 1
    has_content = False

    def run(self) -> list[nodes.Node]:
        name = self.arguments[0]
        try:
            text = report.render(name)
        except report.ReportError as exc:
            raise self.error(str(exc)) from exc
        for path in report.sources(name):
            self.env.note_dependency(str(path))
        container = nodes.container(classes=["results-table"])
        self.state.nested_parse(StringList(text.splitlines(), source=f"benchmarks/report.py:{name}"),
                                self.content_offset, container)
        return [container]


def _substitutions(app: Sphinx, config: Any) -> None:
    """The numbers quoted in prose, as MyST substitutions (``{{ sqp_speedup }}``), beside the page's own."""
    config.myst_substitutions = {**report.values(), **(config.myst_substitutions or {})}


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("results-table", ResultsTable)
    app.connect("config-inited", _substitutions)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
