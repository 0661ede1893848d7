"""The results tables of the documentation, rendered from the files the benchmarks write (benchmarks/results/).

Every table on the site's results and design-notes pages, and the claims table of README.md, is a function of
result files, each of which records the command that wrote it and its configuration. The docs build renders
them through the ``results-table`` directive (docs/_ext/humanpred_results.py) and quotes single numbers in prose
through :func:`values` (MyST substitutions), so no number on a page is typed by hand.

    python benchmarks/report.py                  # every table, as Markdown
    python benchmarks/report.py --check-readme   # exit status 1 when a table in README.md differs from its files
    python benchmarks/report.py --write-readme   # rewrite README.md's tables from the files
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))  # report_tables.py, also when loaded by path
from report_tables import TABLES, percent  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
README = Path(__file__).resolve().parents[1] / "README.md"


class ReportError(Exception):
    """A result file is missing or lacks what a table reads from it."""


def load(stem: str, results_dir: Path = RESULTS) -> dict[str, Any]:
    """The parsed ``results_dir / f"{stem}.json"``."""
    path = Path(results_dir) / f"{stem}.json"
    if not path.is_file():
        raise ReportError(f"{path}: no such result file; run the benchmark that writes it (see its command)")
    return json.loads(path.read_text())


def _reader(results_dir: Path) -> Callable[[str], dict]:
    cache: dict[str, dict] = {}

    def read(stem: str) -> dict:
        if stem not in cache:
            cache[stem] = load(stem, results_dir)
        return cache[stem]
    return read


def _markdown(head: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows])


_CONFIG_SKIP = {"out", "machine", "note", "quick", "python", "numpy", "sklearn", "complete", "merged_from", "V_g"}


def _configuration(res: Mapping[str, Any]) -> str:
    """The scalar settings a result file records (its ``config``, else its top level), as ``key=value``."""
    config = res.get("config") if isinstance(res.get("config"), Mapping) else res
    items = [f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in config.items()
             if k not in _CONFIG_SKIP and k != "command" and isinstance(v, (str, int, float, bool))
             and not (isinstance(v, str) and len(v) > 60)]
    return ", ".join(items[:14])


def table_markdown(name: str, results_dir: Path = RESULTS) -> str:
    """Table ``name`` of :data:`TABLES` as a Markdown table, from the files under ``results_dir``."""
    if name not in TABLES:
        raise ReportError(f"no results table {name!r}; the tables are: {', '.join(TABLES)}")
    try:
        return _markdown(*TABLES[name].build(_reader(Path(results_dir))))
    except (KeyError, StopIteration, TypeError) as exc:
        raise ReportError(f"results table {name!r}: its files {TABLES[name].sources} lack {exc!s}; "
                          "rerun the benchmark that writes them") from exc


def render(name: str, results_dir: Path = RESULTS) -> str:
    """Table ``name`` and below it, for each file it reads, the file, the command that wrote it and its
    configuration (Markdown)."""
    table = table_markdown(name, results_dir)
    read = _reader(Path(results_dir))
    notes = []
    for stem in TABLES[name].sources:
        res = read(stem)
        config = res.get("config") if isinstance(res.get("config"), Mapping) else {}
        command = res.get("command") or config.get("command", "(not recorded)")
        notes.append(f"`benchmarks/results/{stem}.json`, written by `{command}`; {_configuration(res)}")
    return table + "\n\n" + "\n\n".join(f"<small>{n}</small>" for n in notes)


def sources(name: str, results_dir: Path = RESULTS) -> list[Path]:
    """The files table ``name`` reads (for the docs build's dependency tracking)."""
    return [Path(results_dir) / f"{stem}.json" for stem in TABLES[name].sources]


def _trajopt_row(r: Callable[[str], dict], stem: str, data: str, method: str, n: int = 300) -> dict:
    return next(e for e in r(stem)["results"] if e["data"] == data and e["method"] == method and e["N"] == n)


def _values(r: Callable[[str], dict]) -> dict[str, str]:
    hdm_ja = _trajopt_row(r, "trajopt_speed", "hdm05_grabHighR", "ja_trajopt")
    synth_ja = _trajopt_row(r, "trajopt_speed", "synthetic-reaches", "ja_trajopt")
    d120 = _trajopt_row(r, "trajopt_speed_d120", "hdm05_grabHighR", "ja_trajopt")
    long = r("reach_1s_hdm05_grabHighR")["results"]
    fz = r("fuzz")["parsers"].values()
    bad = sum(e["counts"][k] for e in fz for k in ("other_exception", "crash", "hang"))
    return {
        "sqp_speedup": f"{hdm_ja['slsqp']['time_median_s'] / hdm_ja['sqp']['time_median_s']:.0f}x",
        "sqp_median_s": f"{hdm_ja['sqp']['time_median_s']:.2f} s",
        "noise_strict_synth": percent(synth_ja["sqp"]["strict"]),
        "noise_converged_synth": percent(synth_ja["sqp"]["converged"]),
        "d120_converged": percent(d120["sqp"]["converged"]),
        "d120_median_s": f"{d120['sqp']['time_median_s']:.1f} s",
        "ratio_1s": f"{long['ja_trajopt']['wrist']['mean'] / long['lin_pred']['wrist']['mean']:.2f}",
        "success_1s": percent(long["ja_trajopt"]["trajopt_success_rate"]),
        "fuzz_inputs": f"{sum(e['inputs'] for e in fz):,}",
        "fuzz_parsers": str(len(fz)),
        "fuzz_failures": str(bad),
        "dask_speedup": f"{r('scheduler_workers')['speed_up_vs_1_worker']['Dask LocalCluster, 2 workers']:.2f}x",
        "demo_wall_s": f"{r('demo')['config']['wall_time_s']:.0f} s",
        "sparse_fit_s": f"{r('sparse_gp_speed')['fit']['fit_s']:.0f} s",
        "sparse_n": f"{r('sparse_gp_speed')['fit']['N']:,}",
    }


def values(results_dir: Path = RESULTS) -> dict[str, str]:
    """Single numbers quoted in the documentation's prose, by name (``{{ sqp_speedup }}`` in a page)."""
    try:
        return _values(_reader(Path(results_dir)))
    except (KeyError, StopIteration, TypeError, ZeroDivisionError) as exc:
        raise ReportError(f"a number quoted in the documentation lacks {exc!s} in benchmarks/results") from exc


_README_BLOCK = re.compile(r"(<!-- results-table: (\w+) -->\n)(.*?)(\n<!-- /results-table -->)", flags=re.S)


def readme_tables(text: str) -> dict[str, str]:
    """The tables checked into a README text, by name: the blocks between ``<!-- results-table: NAME -->`` and
    ``<!-- /results-table -->``."""
    return {m.group(2): m.group(3).strip() for m in _README_BLOCK.finditer(text)}


def refresh_readme(text: str, results_dir: Path = RESULTS) -> str:
    """``text`` with each checked-in table replaced by the one its result files give."""
    return _README_BLOCK.sub(lambda m: m.group(1) + table_markdown(m.group(2), results_dir) + m.group(4), text)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--results", type=Path, default=RESULTS, help="folder of result files")
    ap.add_argument("--check-readme", action="store_true", help="fail when README.md's tables differ")
    ap.add_argument("--write-readme", action="store_true", help="rewrite README.md's tables")
    args = ap.parse_args(argv)
    if args.check_readme or args.write_readme:
        text = README.read_text()
        fresh = refresh_readme(text, args.results)
        if args.write_readme:
            README.write_text(fresh)
            return 0
        stale = [n for n, t in readme_tables(text).items() if t != readme_tables(fresh)[n]]
        print("README.md tables up to date" if not stale else f"README.md tables differ from their files: {stale}")
        return 1 if stale else 0
    for name in TABLES:
        print(f"## {name}\n\n{render(name, args.results)}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
