"""benchmarks/report.py: every results table of the site and of README.md comes from benchmarks/results/*.json.

A number changed in a copy of a result file changes the rendered table; a table checked into README.md that
differs from its files fails; the pages name only tables and numbers the report has; no hand-typed results table
is left on the site's pages.
"""

from __future__ import annotations

import json
import re
import shutil
import sys
from pathlib import Path

import pytest
from conftest import ROOT

sys.path.insert(0, str(ROOT / "benchmarks"))
import report  # noqa: E402

DOCS = ROOT / "docs"
README = ROOT / "README.md"
# pages of other owners' making that quote the results in their own way
NOT_GENERATED = {"guides/online.md", "cli.md"}


def _pages() -> list[Path]:
    return [p for p in DOCS.rglob("*.md") if "_build" not in p.parts and "api" not in p.parts]


@pytest.fixture
def results(tmp_path: Path) -> Path:
    """A copy of benchmarks/results/*.json to change numbers in."""
    out = tmp_path / "results"
    out.mkdir()
    for path in report.RESULTS.glob("*.json"):
        shutil.copy(path, out / path.name)
    return out


def _edit(results: Path, stem: str, change) -> None:
    path = results / f"{stem}.json"
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


def test_every_result_file_records_the_command_that_wrote_it():
    files = sorted(report.RESULTS.glob("*.json"))
    assert len(files) > 20
    missing = [p.name for p in files if not str(json.loads(p.read_text()).get("command", "")).strip()]
    assert not missing, f"result files without a 'command': {missing}"


@pytest.mark.parametrize("name", sorted(report.TABLES))
def test_every_table_renders_with_its_files_and_commands(name):
    text = report.render(name)
    table = report.table_markdown(name)
    assert text.startswith(table) and table.count("\n") >= 2 and "|---|" in table
    rows = [line for line in table.splitlines()[2:] if line.startswith("|")]
    assert rows and all(line.count("|") == table.splitlines()[0].count("|") for line in rows), name
    for stem in report.TABLES[name].sources:
        assert f"benchmarks/results/{stem}.json" in text
        assert json.loads((report.RESULTS / f"{stem}.json").read_text())["command"] in text


def test_a_changed_number_changes_the_rendered_tables(results):
    before = {name: report.table_markdown(name, results) for name in ("reproduce_hdm05", "paper_claims", "fuzz")}
    assert "0.0831 ± 0.0053" in before["reproduce_hdm05"]  # vel_pred's wrist on HDM05, as committed

    def wrist(data):
        data["fig6_arm"]["hdm05_grabHighR (arm)"]["vel_pred"]["wrist"]["mean"] = 0.4321
        data["claims"][0]["evidence"][0]["b_mean"] = 0.777
    _edit(results, "reproduce_hdm05", wrist)
    _edit(results, "fuzz", lambda d: d["parsers"]["bvh"]["counts"].update(crash=3))
    after = {name: report.table_markdown(name, results) for name in before}
    assert "0.4321 ± 0.0053" in after["reproduce_hdm05"] and "0.0831 ± 0.0053" not in after["reproduce_hdm05"]
    assert "wrist 0.033 vs 0.777 m" in after["paper_claims"]
    assert re.search(r"\| bvh \|.*\| 3 \| 0 \|$", after["fuzz"], flags=re.M)
    assert report.values(results)["fuzz_failures"] == "3"  # the numbers quoted in prose follow too
    assert report.table_markdown("demo", results) == report.table_markdown("demo")  # untouched files: same tables


def test_the_claims_table_follows_the_one_second_study(results):
    _edit(results, "reach_1s_hdm05_grabHighR", lambda d: d["results"]["ja_trajopt"]["wrist"].update(mean=0.5))
    row = next(line for line in report.table_markdown("paper_claims", results).splitlines() if line.startswith("| 1 s"))
    assert "wrist 0.500 vs 0.316 m" in row and row.endswith("| no |")


def test_the_tables_checked_into_the_readme_equal_their_files():
    checked = report.readme_tables(README.read_text())
    assert "paper_claims" in checked, "README.md lost its claims table (<!-- results-table: paper_claims -->)"
    for name, table in checked.items():
        assert table == report.table_markdown(name), (
            f"README.md's table {name!r} differs from benchmarks/results: run python benchmarks/report.py "
            "--write-readme")
    assert report.main(["--check-readme"]) == 0


def test_a_readme_table_that_differs_from_its_files_is_caught(results, capsys):
    _edit(results, "generalisation_fit_wrist",
          lambda d: d["results"]["wrist"]["left out squat1Reps"]["default"].update({"gp_multistep/vel_pred": 1.25}))
    assert report.main(["--check-readme", "--results", str(results)]) == 1
    assert "paper_claims" in capsys.readouterr().out
    fresh = report.readme_tables(report.refresh_readme(README.read_text(), results))["paper_claims"]
    assert "(worst class 1.25)" in fresh and "(worst class 1.26)" not in fresh


def test_a_missing_or_incomplete_file_is_named(results):
    (results / "fuzz.json").unlink()
    with pytest.raises(report.ReportError, match=r"fuzz\.json: no such result file"):
        report.render("fuzz", results)
    _edit(results, "scheduler_workers", lambda d: d.pop("best_ja_trajopt_s"))
    with pytest.raises(report.ReportError, match="scheduler_workers.*best_ja_trajopt_s"):
        report.table_markdown("scheduler_workers", results)
    with pytest.raises(report.ReportError, match="no results table 'nope'"):
        report.table_markdown("nope")


def test_the_pages_name_only_tables_and_numbers_the_report_has():
    values = report.values()
    used_tables, used_values = set(), set()
    for page in [*_pages(), README]:
        text = page.read_text()
        used_tables |= set(re.findall(r"```\{results-table\} (\w+)", text))
        used_values |= set(re.findall(r"\{\{ (\w+) \}\}", text))
    used_tables |= set(report.readme_tables(README.read_text()))
    assert used_tables <= set(report.TABLES), used_tables - set(report.TABLES)
    assert used_values <= set(values), used_values - set(values)
    assert not set(report.TABLES) - used_tables, f"tables no page shows: {set(report.TABLES) - used_tables}"
    assert not set(values) - used_values, f"numbers no page quotes: {set(values) - used_values}"


def test_no_results_table_is_typed_into_the_pages():
    number = re.compile(r"^\s*\**[-+]?\.?\d|±")  # a cell that starts with a number, or mean ± SEM
    typed = []
    for page in [*_pages(), README]:
        rel = page.relative_to(DOCS).as_posix() if page != README else "README.md"
        if rel in NOT_GENERATED:
            continue
        body = re.sub(r"<!-- results-table: \w+ -->.*?<!-- /results-table -->", "", page.read_text(), flags=re.S)
        body = re.sub(r"```.*?```", "", body, flags=re.S)  # code and program output
        for line in body.splitlines():
            cells = [c for c in line.strip().strip("|").split("|")] if line.lstrip().startswith("|") else []
            if any(number.search(c) for c in cells[1:]):
                typed.append(f"{rel}: {line.strip()[:80]}")
    assert not typed, "results typed by hand (render them with {results-table}):\n" + "\n".join(typed)


def test_the_readme_links_are_relative_and_resolve():
    links = re.findall(r"\]\(([^)\s]+)\)", README.read_text())
    assert len(links) >= 10 and not [u for u in links if "://" in u], links  # relative: host and site alike
    missing = [u for u in links if not (ROOT / u.split("#")[0]).exists()]
    assert not missing, f"README.md links to files that are not here: {missing}"
