"""The documentation site: it builds with warnings as errors (internal references checked), documents every public
name, shows the notebooks' figures, renders its results from benchmarks/results/ and its equations with no network.

One build (``sphinx-build -W -b html docs OUT``, as the README says, into a temporary folder) serves every test
of this module; it executes the notebooks in their quick mode with the shared data, as tests/test_notebooks.py
does.
"""

from __future__ import annotations

import importlib
import inspect
import os
import re
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT

pytestmark = pytest.mark.slow

DESIGN = ROOT.parent / "shared" / "DESIGN.md"


def _need(module: str) -> None:
    """Skip without the docs extra, but fail under CI=true (CI installs it)."""
    try:
        importlib.import_module(module)
    except ImportError:
        msg = f"{module} not installed (pip install -e '.[docs]')"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(msg)
        pytest.skip(msg)


@pytest.fixture(scope="module")
def site(tmp_path_factory, shared_data) -> Path:
    for module in ("sphinx", "furo", "myst_nb", "sphinxarg", "sphinx_autodoc_typehints", "sphinx-mathjax-offline"):
        _need(module)
    out = tmp_path_factory.mktemp("docs") / "html"
    env = dict(os.environ, HUMANPRED_DATA=str(shared_data), HUMANPRED_QUICK="1", OPENBLAS_NUM_THREADS="1")
    res = subprocess.run([sys.executable, "-m", "sphinx", "-W", "-b", "html", "docs", str(out)], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=1800)
    log = res.stdout + res.stderr
    assert res.returncode == 0, log[-6000:]
    sphinx_warnings = re.findall(r"^.*: (?:WARNING|ERROR|CRITICAL): .*$", log, flags=re.M)  # Sphinx's own format
    assert not sphinx_warnings, sphinx_warnings[:20]
    return out


def _inventory(site: Path) -> dict[str, str]:
    """objects.inv (format v2) as {name: domain:role}."""
    raw = (site / "objects.inv").read_bytes()
    header_end = 0
    for _ in range(4):  # four header lines, then zlib
        header_end = raw.index(b"\n", header_end) + 1
    assert raw.startswith(b"# Sphinx inventory version 2")
    entries = {}
    for line in zlib.decompress(raw[header_end:]).decode().splitlines():
        m = re.match(r"(.+?)\s+(\S+:\S+)\s+-?\d+\s+\S+\s+.*", line)
        if m:
            entries[m.group(1)] = m.group(2)
    return entries


def _resolve(dotted: str) -> bool:
    """Whether ``humanpred.a.b.C.d`` names something in this checkout (the docs build's own lookup)."""
    sys.path.insert(0, str(ROOT / "docs" / "_ext"))
    import humanpred_xref

    return humanpred_xref.locate(dotted) is not humanpred_xref.MISSING


def test_every_public_module_has_a_page_and_an_entry(site):
    sys.path.insert(0, str(ROOT / "docs" / "_ext"))
    import humanpred_api

    entries = humanpred_api.walk()
    inv = _inventory(site)
    names = {e.name for e in entries}
    assert {"humanpred.gp", "humanpred.gp.kernel", "humanpred.trajopt.problem", "humanpred.cli.app"} <= names
    for e in entries:
        assert inv.get(e.name) == "py:module", e.name
        assert (site / "api" / "generated" / f"{e.name}.html").is_file(), e.name
        for member, _ in e.members:
            assert f"{e.name}.{member}" in inv, f"{e.name}.{member} has no API entry"
        for _, full in e.elsewhere:
            assert full in inv, full


def test_every_public_name_of_the_design_has_an_api_entry(site):
    if not DESIGN.is_file():
        pytest.skip(f"{DESIGN} not here")
    inv = _inventory(site)
    named = sorted(set(re.findall(r"humanpred(?:\.[A-Za-z_]\w*)+", DESIGN.read_text())))
    existing = [n for n in named if _resolve(n)]
    assert {"humanpred.gp.TrajectoryGP", "humanpred.kinematics.HumanModel.load", "humanpred.predictors.get",
            "humanpred.trajopt.solve", "humanpred.data.synthetic_splines"} <= set(existing)
    missing = [n for n in existing if n not in inv]
    assert not missing, f"DESIGN.md names without an API entry: {missing}"
    # class names written bare (GPDynamics, TrajOptResult): an entry wherever the package defines them
    sys.path.insert(0, str(ROOT / "docs" / "_ext"))
    import humanpred_api

    modules = [importlib.import_module(e.name) for e in humanpred_api.walk()]
    words = set(re.findall(r"\b([A-Z]\w*[a-z]\w*)\b", DESIGN.read_text()))
    defined = {w for w in words for m in modules
               if inspect.isclass(getattr(m, w, None)) and getattr(m, w).__module__.startswith("humanpred")}
    assert {"HumanPredError", "GPDynamics", "TrajOptResult", "DifferentiableDynamics"} <= defined, defined
    entries = {name.rsplit(".", 1)[-1] for name in inv}
    assert not defined - entries, f"DESIGN.md classes without an API entry: {sorted(defined - entries)}"
    # the API entries carry their docstrings: the GP's mentions its shapes
    page = (site / "api" / "generated" / "humanpred.gp.html").read_text()
    assert "(N, T, d)" in page and "eq. (1)" in page


def test_every_subcommand_of_the_parser_is_in_the_cli_reference(site):
    import argparse

    from humanpred.cli.app import build_parser

    page = (site / "cli.html").read_text()
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    starts = {name: page.find(f'id="humanpred-{name}"') for name in sub.choices}
    assert all(i >= 0 for i in starts.values()), starts  # a section per subcommand
    ends = sorted([*starts.values(), len(page)])
    for name, parser in sub.choices.items():
        section = page[starts[name]:ends[ends.index(starts[name]) + 1]]
        for action in parser._actions:  # hidden ones (help=SUPPRESS: deprecated spellings) are not on the page
            hidden = isinstance(action, argparse._HelpAction) or action.help == argparse.SUPPRESS
            for flag in [] if hidden else action.option_strings:
                assert f"{flag}</kbd>" in section, f"humanpred {name} {flag}"


def _images(html: Path) -> list[Path]:
    srcs = re.findall(r'<img[^>]+src="([^"]+)"', html.read_text())
    return [(html.parent / s).resolve() for s in srcs if not s.startswith("data:")]


def test_notebooks_are_rendered_with_their_figures(site):
    import matplotlib.image as mpimg

    walkthrough = site / "notebooks" / "walkthrough.html"
    text = walkthrough.read_text()
    assert "SQP: success=" in text and "| quick |" in text  # printed by the executed cells
    images = _images(walkthrough)
    assert len(images) >= 2  # Theta (Fig. 4) and the predicted wrist paths
    for png in images:
        img = mpimg.imread(png)
        assert img.ndim == 3 and img[..., :3].std() > 0.05, png
    assert len(_images(site / "notebooks" / "reproduce.html")) > 5
    # the results page shows the committed figures
    assert {p.name for p in _images(site / "results.html")} >= {"fig6_hdm05.png", "fig4_theta_hdm05.png"}


def test_the_worked_examples_ran_and_show_their_figures(site):
    import matplotlib.image as mpimg

    printed = {"stream_replay": "predictions with a posterior", "dask_sweep": "the same per-step errors: True",
               "sparse_hdm05": "inside the 95 % region", "sqp_vs_slsqp": "slsqp  success="}
    for name, words in printed.items():
        page = site / "examples" / f"{name}.html"
        assert words in page.read_text(), name  # an executed cell's output
        images = _images(page)
        assert len(images) == 1, name
        img = mpimg.imread(images[0])
        assert img.ndim == 3 and img[..., :3].std() > 0.05, name


@pytest.mark.browser
@pytest.mark.parametrize("page", ["index.html", "api/generated/humanpred.gp.html"])
def test_pages_render_in_chromium(site, page, tmp_path):
    from test_viewer import _screenshot

    img = _screenshot(site / page, tmp_path)
    assert img.shape[:2] == (600, 800)
    ink = (img.min(-1) < 0.6).mean()  # text and figures: dark pixels on the light theme
    assert img.std() > 0.05 and 0.005 < ink < 0.6, (img.std(), ink)
    assert len(np.unique((img * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 50


def _visible_text(html: str) -> str:
    body = re.sub(r"<(script|style|mjx-assistive-mml)\b[^>]*>.*?</\1>", " ", html, flags=re.S | re.I)
    return re.sub(r"<[^>]+>", " ", body)


def test_the_results_are_rendered_from_the_result_files(site):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import report

    page = (site / "results.html").read_text()
    text = re.sub(r"\s+", " ", _visible_text(page))
    for name in ("paper_claims", "reproduce_hdm05", "trajopt_speed", "goal_inference", "fuzz"):
        first_row = report.table_markdown(name).splitlines()[2].strip("|").split("|")
        assert all(cell.strip().replace("**", "") in text for cell in first_row), (name, first_row)
        for stem in report.TABLES[name].sources:
            assert f"benchmarks/results/{stem}.json" in text, stem
    assert "{{" not in text and f"ja_trajopt / lin_pred = {report.values()['ratio_1s']}" in text
    assert (site / "design" / "state_variables.html").is_file()


@pytest.mark.browser
def test_the_method_page_renders_its_equations_with_no_network(site, tmp_path):
    from test_viewer import CHROMIUM_FLAGS, _chromium

    assert (site / "_static" / "mathjax" / "tex-chtml.js").is_file()  # served by the site, not a CDN
    offline = ["--host-resolver-rules=MAP * ~NOTFOUND", "--proxy-server=http://127.0.0.1:9",
               "--proxy-bypass-list=<-loopback>"]  # no name resolves and every request goes nowhere
    flags = [f for f in CHROMIUM_FLAGS if not f.startswith("--virtual-time-budget")]
    cmd = [_chromium(), *flags, *offline, "--virtual-time-budget=15000", f"--user-data-dir={tmp_path / 'profile'}",
           "--dump-dom", (site / "method.html").resolve().as_uri()]
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=tmp_path).stdout
    assert "<mjx-container" in dom, dom[-2000:]
    text = _visible_text(dom)
    assert "\\(" not in text and "\\[" not in text, [m.start() for m in re.finditer(r"\\\(", text)][:5]
