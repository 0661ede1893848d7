"""The README's walkthrough, run as written: a new user's path fit -> predict -> view -> stream.

The commands are parsed from the blocks marked ``<!-- walkthrough -->`` (bash: the README's, on the built-in
synthetic reaches, and the HDM05 one of docs/guides/own_mocap.md) and ``<!-- python-walkthrough -->`` (Python, the
README's), run in a temporary folder, and their outputs checked. Only ``../shared/data`` is replaced by the data
folder of this machine (HUMANPRED_DATA).
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT

README = ROOT / "README.md"
GUIDE = ROOT / "docs" / "guides" / "own_mocap.md"


def _blocks(marker: str, lang: str, page: Path = README) -> list[str]:
    return re.findall(rf"<!-- {marker} -->\s*```{lang}\n(.*?)\n```", page.read_text(), flags=re.S)


def _outputs(cmd: str) -> list[str]:
    args = shlex.split(cmd)
    return [args[i + 1] for i, a in enumerate(args[:-1]) if a in ("--out", "--html", "--json")]


def _check_output(path: Path) -> None:
    assert path.is_file() and path.stat().st_size > 0, f"{path.name} was not written"
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(str(z["header"][()]))
            if "states" in z.files:
                assert np.all(np.isfinite(z["states"])) and z["states"].shape[0] == header["horizon"]
    elif path.suffix == ".json":
        json.loads(path.read_text())
    elif path.suffix == ".html":
        text = path.read_text()
        assert "<html" in text.lower() and "http://" not in text.split("<script", 1)[0]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    return env


@pytest.mark.slow
@pytest.mark.parametrize("block", range(2), ids=["synthetic-reaches", "hdm05"])
def test_cli_walkthrough_runs_as_written(block, tmp_path, shared_data):
    blocks = _blocks("walkthrough", "bash") + _blocks("walkthrough", "bash", GUIDE)
    assert len(blocks) == 2, "one walkthrough block in the README, one in docs/guides/own_mocap.md"
    lines = [c for c in blocks[block].splitlines() if c.strip()]
    if block == 0:  # the README's: the whole path in one block
        assert [c.split()[1] for c in lines] == ["fit", "predict", "view", "stream"], lines
    for line in lines:
        assert line.startswith("humanpred "), line
        cmd = line.replace("../shared/data", str(shared_data))
        out = subprocess.run(cmd, shell=True, cwd=tmp_path, env=_env(), capture_output=True, text=True,
                             timeout=600)
        assert out.returncode == 0, f"{line}\n{out.stdout[-2000:]}\n{out.stderr[-3000:]}"
        for name in _outputs(line):
            _check_output(tmp_path / name)
        if " predict " in f" {line} ":
            assert "predicted 30 states" in out.stdout and "trajopt: success=" in out.stdout
        if " stream " in f" {line} ":
            summary = json.loads((tmp_path / "stream.json").read_text())
            assert len(summary["goals"]) == 5  # the true goal and --distractors 4
            last = summary["last_prediction"]  # --json keeps summaries; --out holds every prediction
            assert last["ok"] and len(last["goal_posterior"]) == 5, last
            assert abs(sum(last["goal_posterior"]) - 1) < 1e-6, last


@pytest.mark.slow
def test_python_walkthrough_runs_as_written(tmp_path, monkeypatch):
    (code,) = _blocks("python-walkthrough", "python")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)  # noqa: S102 - the README's own example
    assert namespace["future"].shape == (30, 17)
    assert namespace["result"].constraint_violation["max"] < 1e-6 and namespace["result"].success
    _check_output(tmp_path / "prediction.html")
