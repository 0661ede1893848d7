"""benchmarks/trajopt_peers.py: eq. (5) rebuilt in CasADi equals TrajOptProblem's (cost and gradient), and its
--quick run solves the same problems by IPOPT to the SQP's optimum. Runs only where CasADi is installed."""

from __future__ import annotations

import dataclasses
import importlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("casadi")

from humanpred.data.sources import open_dataset  # noqa: E402
from humanpred.data.windows import make_windows  # noqa: E402
from humanpred.dynamics.gp import GPDynamics  # noqa: E402
from humanpred.evaluation.runner import standard_split  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def peers(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    for name in ("trajopt_peers", "trajopt_speed"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    return importlib.import_module("trajopt_peers")


@pytest.fixture(scope="module")
def arm_data():
    train, test, _ = standard_split(open_dataset("synthetic-reaches", "arm", seed=0), 0)
    return train, make_windows(test.trajectories, 10, 8, 2, 0)


@pytest.mark.parametrize("encoding, mean", [("absolute", "zero"), ("relative", "linear"), ("relative", "zero")])
def test_casadi_cost_and_gradient_equal_the_problem_s(peers, arm_data, encoding, mean):
    train, wins = arm_data
    dyn = GPDynamics(history=10, max_windows=30, window_encoding=encoding, mean=mean,
                     gp_options={"max_iter": 3}).fit(train.trajectories)
    problems = [peers.speed._problem(dyn, peers.METHOD, wins.past[b], wins.future[b]) for b in range(2)]
    ex = peers.export_gp(dyn)
    nlp = peers.build_nlp(problems[0], ex)
    rng = np.random.default_rng(1)
    for pb in problems:  # one graph, the windows as parameters
        worst = peers.check_agreement(pb, nlp, rng, 2, 1e-7)
        assert worst["cost_rel"] <= 1e-7 and worst["grad_rel"] <= 1e-7
    wrong = peers.build_nlp(problems[0], dataclasses.replace(ex, alpha1=1.01 * ex.alpha1))
    with pytest.raises(AssertionError, match="differs from TrajOptProblem"):
        peers.check_agreement(problems[0], wrong, rng, 1, 1e-7)


def test_quick_run_reaches_the_sqp_optimum_and_writes_its_rows(peers, tmp_path):
    out = tmp_path / "peers.json"
    result = peers.main(["--quick", "--out", str(out)])
    saved = json.loads(out.read_text())
    assert saved["command"] == saved["config"]["command"] == f"python benchmarks/trajopt_peers.py --quick --out {out}"
    assert [r["solver"] for r in saved["rows"]] == ["sqp", "ipopt_exact", "ipopt_lbfgs"]
    assert saved["rows"] == json.loads(json.dumps(result["rows"]))
    for row in saved["rows"]:
        assert row["D"] == 10 and row["n"] == 2 and row["success"] == 1.0
        assert max(a["grad_rel"] for a in row["agreement"]) <= 1e-7
        for s in row["solves"]:
            assert s["violation"] <= 1e-6
            assert abs(s["cost_rel_to_sqp"]) <= 1e-6
    exact = saved["rows"][1]["solves"]
    assert all(s["meets_sqp_test"] and s["max_state_diff_to_sqp"] < 1e-4 for s in exact)
    assert "| ipopt_exact |" in saved["markdown"]


def test_a_sparse_gp_is_refused(peers, arm_data):
    from humanpred.errors import InputError

    dyn = GPDynamics(history=10, gp="sparse", n_inducing=10, gp_options={"max_iter": 2}).fit(arm_data[0].trajectories)
    with pytest.raises(InputError, match="exact GP"):
        peers.export_gp(dyn)
