"""`humanpred reproduce --quick`: what it writes (keys, shapes, finite numbers, figures that open), matched
windows across representations, parallel = serial trajectory optimisation, the CLI."""

from __future__ import annotations

import argparse
import json
import math

import matplotlib.image as mpimg
import numpy as np
import pytest

from humanpred import cli
from humanpred.cli import reproduce as cli_reproduce
from humanpred.errors import InputError, UnknownNameError
from humanpred.evaluation.figures import claims, compare
from humanpred.evaluation.parallel import Executor
from humanpred.evaluation.reproduce import ReproduceConfig, fit_gp_methods, load_reaches, resolve_data
from humanpred.evaluation.runner import matched_windows, predict_windows, standard_split

SEVEN = {"vel_pred", "lin_pred", "lstm", "gp_multistep", "gp_trajopt", "ja_multistep", "ja_trajopt"}


def _main(argv: list[str]) -> int:
    return cli.main(argv)


def _finite(obj) -> bool:
    if isinstance(obj, dict):
        return all(_finite(v) for v in obj.values())
    if isinstance(obj, list):
        return all(_finite(v) for v in obj)
    return not isinstance(obj, float) or math.isfinite(obj)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    rc = _main(["reproduce", "--quick", "--data", "synthetic-reaches", "--out", str(out), "--quiet", "--jobs", "2",
                "--seed", "3"])
    assert rc == 0
    return out, json.loads((out / "results.json").read_text())


@pytest.mark.slow
def test_results_json_layout(quick_run):
    _, res = quick_run
    assert {"fig4_theta", "fig5_training_size", "fig6_arm", "reach_1s", "claims", "config", "figures"} <= set(res)
    assert _finite(res)
    cfg = ReproduceConfig.sized(quick=True)
    assert res["config"]["seed"] == 3 and res["config"]["quick"] is True and res["config"]["jobs"] == 2
    assert res["config"]["preset"] == "default"
    assert {s["gp"] for s in res["config"]["gp_settings"].values()} == {"exact"}
    assert set(res["config"]["gp_settings"]) == {"gp_multistep", "gp_trajopt", "ja_multistep", "ja_trajopt"}
    for exp in ("fig4_theta", "fig5_training_size", "fig6_arm", "reach_1s"):
        assert res[exp]["config"]["seed"] == 3 and res[exp]["config"]["seeds"]["windows"] == 3

    theta = np.array(res["fig4_theta"]["synthetic-reaches (joint_angles)"]["theta"])
    assert theta.shape == (cfg.history, 17) and np.all(theta >= 0)

    fig6 = res["fig6_arm"]["synthetic-reaches (arm)"]
    assert set(fig6) == SEVEN
    for method, entry in fig6.items():
        for joint in ("shoulder", "elbow", "wrist"):
            s = entry[joint]
            assert len(s["per_step_mean"]) == len(s["per_step_sem"]) == cfg.horizon, (method, joint)
            assert s["n_windows"] == cfg.n_test_windows and len(s["per_window_mean"]) == cfg.n_test_windows
            assert s["mean"] >= 0 and np.isclose(s["mean"], np.mean(s["per_step_mean"]))
    for method in ("gp_trajopt", "ja_trajopt"):  # a fraction of the windows, errors counted among the failures
        rate, errors = fig6[method]["trajopt_success_rate"], fig6[method]["trajopt_solver_errors"]
        assert np.isclose(rate * cfg.n_test_windows, round(rate * cfg.n_test_windows))
        assert errors <= round((1 - rate) * cfg.n_test_windows)
    assert "trajopt_success_rate" not in fig6["gp_multistep"]
    # goal-informed methods end at the goal (the true wrist at the last step) up to the solver tolerance
    assert fig6["lin_pred"]["wrist"]["per_step_mean"][-1] < 1e-9
    assert res["fig6_arm"]["config"]["split"] == {"kind": "actor", "test": ["s4", "s5"]}

    for name in ("synthetic (state)", "synthetic-reaches (wrist)"):
        sweep = res["fig5_training_size"][name]
        assert sweep["sizes"] == list(cfg.sizes)
        joint = "state" if "state" in name else "wrist"
        for size in cfg.sizes:
            row = sweep["results"][str(size)]
            assert {"vel_pred", "lin_pred", "lstm", "gp_multistep", "gp_trajopt"} == set(row)
            assert all(len(row[m][joint]["per_step_mean"]) == cfg.horizon for m in row)

    long = res["reach_1s"]
    assert long["config"]["horizon"] == cfg.long_horizon and long["config"]["goal"] == "last_step"
    assert long["config"]["n_windows"] == cfg.n_long_windows <= long["config"]["n_windows_available"]
    assert {"ja_trajopt", "lin_pred"} <= set(long["synthetic-reaches"])
    assert len(long["synthetic-reaches"]["ja_trajopt"]["wrist"]["per_step_mean"]) == cfg.long_horizon

    assert [c["claim"] for c in res["claims"]][:2] == ["gp_multistep beats vel_pred", "gp_trajopt beats lin_pred"]
    assert all(isinstance(c["holds"], bool) and c["evidence"] for c in res["claims"])
    # the claims' evidence is the paired comparison of the per-window errors in the results
    first = res["claims"][0]["evidence"][0]
    a, b = fig6["gp_multistep"]["wrist"], fig6["vel_pred"]["wrist"]
    assert first["dataset"] == "synthetic-reaches (arm)"
    assert (first["a_mean"], first["b_mean"]) == (a["mean"], b["mean"])
    assert np.isclose(first["paired_diff_mean"], np.mean(a["per_window_mean"]) - np.mean(b["per_window_mean"]))


def test_compare_and_claims_on_known_numbers():
    def entry(errors):  # per-window mean wrist errors
        e = np.asarray(errors, dtype=float)
        return {"wrist": {"mean": float(e.mean()), "sd": float(e.std(ddof=1)), "per_window_mean": e.tolist()}}

    better, worse = entry([0.10, 0.20, 0.30, 0.40]), entry([0.21, 0.29, 0.42, 0.48])
    c = compare(better, worse, "wrist")
    # paired differences -0.11, -0.09, -0.12, -0.08: mean -0.1, SD 0.0182574..., SEM = SD / 2
    assert c["holds"] is True and c["n_windows"] == 4 and c["significant"] is True
    assert np.isclose(c["paired_diff_mean"], -0.1) and np.isclose(c["paired_diff_sem"], 0.018257418583505537 / 2)
    assert compare(worse, better, "wrist")["holds"] is False
    noisy = compare(entry([0.1, 0.5, 0.1, 0.5]), entry([0.5, 0.1, 0.5, 0.11]), "wrist")
    assert noisy["holds"] is True and noisy["significant"] is False  # a lower mean, but within 2 SEM
    rows = claims({"fig6_arm": {"d (arm)": {"gp_multistep": worse, "vel_pred": better}, "config": {}}})
    first = rows[0]
    assert first["claim"] == "gp_multistep beats vel_pred" and first["holds"] is False
    assert [e["dataset"] for e in first["evidence"]] == ["d (arm)"]
    assert all(r["holds"] is None and r["evidence"] == [] for r in rows[1:])  # methods not in these results


@pytest.mark.slow
def test_figures_and_markdown(quick_run):
    out, res = quick_run
    expected = {"fig4_theta.png", "fig6_arm_per_joint.png", "reach_1s_per_step.png", "fig7_reach_1s_example0.png",
                "fig5_training_size_state.png", "fig5_training_size_wrist.png"}
    assert expected <= set(res["figures"])
    for name in res["figures"]:
        img = mpimg.imread(out / name)
        assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100, name
    md = (out / "results.md").read_text()
    for text in ("## Claims", "| gp_multistep beats vel_pred |", "| ja_trajopt |", "0.078", "0.087", "n=10"):
        assert text in md
    assert not list(out.glob(".*")), "temporary files left behind"


def test_same_reaches_give_same_windows():
    reaches = load_reaches("synthetic-reaches", seed=0)
    tests = {rep: standard_split(d, 0)[1] for rep, d in reaches.items()}
    wins = matched_windows(tests, 10, 30, 25, seed=5)
    assert len({len(w) for w in wins.values()}) == 1 and len(wins["arm"]) == 25
    # the arm windows are the FK of the joint-angle windows (same frames), up to the data's IK residual
    from humanpred.representation import joint_positions

    fk = joint_positions("joint_angles", wins["joint_angles"].future)["wrist"]
    assert np.abs(fk - wins["arm"].future[..., 6:9]).max() < 0.02
    shuffled = {"arm": tests["arm"], "wrist": tests["wrist"].subset(list(range(len(tests["wrist"])))[::-1])}
    with pytest.raises(InputError, match="differ"):
        matched_windows(shuffled, 10, 30, 25, seed=5)


def test_parallel_trajopt_matches_serial():
    data = load_reaches("synthetic-reaches", seed=0)["wrist"]
    train, test, _ = standard_split(data, 0)
    cfg = ReproduceConfig.sized(quick=True)
    opt = fit_gp_methods(train, 30, cfg)["gp_trajopt"]
    wins = matched_windows({"wrist": test}, 10, 20, 6, seed=1)["wrist"]
    goals = wins.future[:, -1, :]
    serial, s1 = predict_windows(opt, wins.past, goals, 20)
    with Executor(jobs=2):
        parallel, s2 = predict_windows(opt, wins.past, goals, 20)
    assert serial.shape == (6, 20, 3)
    np.testing.assert_array_equal(parallel, serial)  # the same bits: one task a window, single-threaded BLAS
    assert s1 == s2
    # the statistics are those of the solver results, window by window
    results = [opt.predict_result(p, 20, g) for p, g in zip(wins.past, goals, strict=True)]
    np.testing.assert_array_equal(serial, np.stack([r.states for r in results]))
    assert s1["trajopt_success_rate"] == np.mean([r.solver.success for r in results])
    assert np.isclose(s1["trajopt_max_violation_mean"], np.mean([r.solver.constraint_violation["max"]
                                                                  for r in results]))


def test_the_preset_sets_the_gp_of_the_experiments():
    data = load_reaches("synthetic-reaches", seed=0)["wrist"]
    train = standard_split(data, 0)[0]
    default = fit_gp_methods(train, 30, ReproduceConfig.sized(quick=True))["gp_multistep"]
    paper = fit_gp_methods(train, 30, ReproduceConfig.sized(quick=True, preset="paper"))["gp_multistep"]
    assert (default.dynamics.window_encoding, default.dynamics.mean) == ("relative", "linear")
    assert (paper.dynamics.window_encoding, paper.dynamics.mean) == ("absolute", "zero")
    for fitted in (default, paper):  # both: the exact GP on the experiment's training size, uncalibrated
        assert fitted.dynamics.gp == "exact" and not fitted.dynamics.calibrate and fitted.dynamics.n_windows_ == 30
    assert paper.gp_settings_.preset == "paper" and default.gp_settings_.overrides[:2] == ("gp", "max_windows")
    with pytest.raises(UnknownNameError, match="preset"):
        ReproduceConfig.sized(preset="fast")


@pytest.mark.slow
def test_hdm05_reaches_and_split(hdm05_dir, monkeypatch):
    monkeypatch.setenv("HUMANPRED_DATA", str(hdm05_dir.parent))
    assert resolve_data("hdm05") == str(hdm05_dir)
    reaches = load_reaches(resolve_data("hdm05"))
    assert len(reaches["arm"]) == 29
    tests = {rep: standard_split(d, 0)[1] for rep, d in reaches.items()}
    assert sorted(set(tests["arm"].actors)) == ["mm", "tr"]
    wins = matched_windows(tests, 10, 120, None, seed=0)
    assert len(wins["arm"]) == sum(max(0, len(t) - 130 + 1) for t in tests["arm"].trajectories) > 0


def test_cli_help_and_errors(capsys, tmp_path):
    parser = argparse.ArgumentParser(prog="humanpred")
    p = cli_reproduce.add_parser(parser.add_subparsers(dest="command"))
    assert p.epilog.startswith("example:") and "humanpred reproduce --quick" in p.epilog
    args = parser.parse_args(["reproduce", "--out", str(tmp_path)])
    assert (args.data, args.jobs, args.seed, args.quick) == ("synthetic-reaches", 1, 0, False)
    assert callable(args.func)
    assert cli.main(["reproduce", "--out", str(tmp_path), "--jobs", "0"]) == 2
    assert cli.main(["reproduce", "--out", str(tmp_path), "--data", str(tmp_path / "missing")]) == 2
    assert "error" in capsys.readouterr().err
