"""docs/architecture.md: its plug-in examples run as written (in a child process: the example registers a
predictor), and the module map names every module of the package."""

from __future__ import annotations

import os
import re
import subprocess
import sys

from conftest import ROOT

PAGE = ROOT / "docs" / "architecture.md"


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def test_the_plug_in_examples_run(tmp_path):
    blocks = _python_blocks(PAGE.read_text(encoding="utf-8"))
    assert len(blocks) == 5  # the shared GP, a cost term, a dynamics model, a predictor, a loader
    script = tmp_path / "examples.py"
    script.write_text("\n\n".join(blocks) + "\nprint('examples ok')\n", encoding="utf-8")
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    res = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0 and "examples ok" in res.stdout, res.stderr[-3000:]


def test_the_module_map_names_every_module():
    text = PAGE.read_text(encoding="utf-8")
    missing = []
    for path in sorted((ROOT / "humanpred").rglob("*.py")):
        if path.name in ("__init__.py", "__main__.py"):
            continue
        if f"`{path.name}`" not in text and f"`{path.stem}`" not in text and f"{path.name}" not in text:
            missing.append(str(path.relative_to(ROOT)))
    assert not missing, f"docs/architecture.md does not name {missing}"
