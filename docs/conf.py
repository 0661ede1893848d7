"""Sphinx configuration of the humanpred documentation.

Build: ``sphinx-build -W -b html docs docs/_build/html`` (from the repository root, after
``pip install -e ".[docs]"``). The API pages are generated from the package by ``_ext/humanpred_api.py``;
the notebooks are executed by myst-nb in their quick mode with the shared data (HUMANPRED_DATA).
"""

from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))  # the package from this checkout, also without an editable install
sys.path.insert(0, str(DOCS / "_ext"))

# the notebooks' quick mode and the data they read, as tests/test_notebooks.py runs them; the kernels inherit this
os.environ.setdefault("HUMANPRED_QUICK", "1")
os.environ.setdefault("HUMANPRED_DATA", str(ROOT.parent / "shared" / "data"))
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("HUMANPRED_JOBS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import humanpred  # noqa: E402

try:  # sphinx-autodoc-typehints calls an API Sphinx 9 deprecates, once per docstring: not ours to fix
    from sphinx.deprecation import RemovedInSphinx10Warning

    warnings.filterwarnings("ignore", category=RemovedInSphinx10Warning, module="sphinx_autodoc_typehints")
except ImportError:  # another Sphinx: nothing to silence
    pass

project = "humanpred"
author = "humanpred developers"
copyright = "humanpred developers (code: MIT)"
release = version = humanpred.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx_autodoc_typehints",
    "sphinxarg.ext",
    "myst_nb",
    "sphinx-mathjax-offline",  # MathJax served from the built site (_static/mathjax): equations render offline
    "humanpred_api",
    "humanpred_results",  # the results tables and numbers, from benchmarks/results/*.json (benchmarks/report.py)
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "api/generated/_*", "Thumbs.db", ".DS_Store", "**.ipynb_checkpoints", "*.py"]
root_doc = "index"

html_theme = "furo"
html_title = f"humanpred {release}"
html_static_path: list[str] = []
nitpicky = True  # every cross-reference of the pages must resolve (with -W, a broken one fails the build)
# types of other libraries: no intersphinx inventory offline, so their names stay plain text
nitpick_ignore_regex = [(r"py:.*", r"(numpy|np|typing|collections|os|pathlib|argparse|abc|socket|meshcat|pinocchio|pin)"
                         r"(\..*)?"), (r"py:.*", r"Ellipsis")]


def _docstring_reference(app, domain, node) -> bool | None:
    """Leave the API reference's links (written in the docstrings under humanpred/) unchecked: nitpicky checks
    the hand-written pages."""
    return True if node.get("refdoc", "").startswith("api/") else None


def setup(app) -> None:
    app.connect("warn-missing-reference", _docstring_reference)

# ---- API reference ----
autodoc_default_options = {"member-order": "bysource"}
autodoc_typehints = "description"
autodoc_preserve_defaults = True
autosummary_generate = False  # humanpred_api writes the pages; autosummary only draws the tables
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True  # "Attributes:" as fields, not a second object entry beside the attribute itself
napoleon_use_rtype = False
typehints_use_signature = False
typehints_document_rtype = True
always_document_param_types = False
add_module_names = False
python_display_short_literal_types = True

# ---- MyST and notebooks ----
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist", "substitution"]
myst_heading_anchors = 3
nb_execution_mode = "force"  # run every notebook at each build: the pages show this checkout's figures
nb_execution_timeout = 600
nb_execution_raise_on_error = True  # a failing notebook fails the build
nb_execution_in_temp = True  # what the notebooks write (HUMANPRED_OUT defaults) stays out of docs/
nb_merge_streams = True
nb_output_stderr = "remove"  # progress bars and tqdm's "IProgress not found" notice, not results
