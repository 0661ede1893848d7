import json
import re
import subprocess
import sys

import numpy as np
import pytest

from humanpred.cli.app import build_parser, main


def test_every_command_has_help_with_an_example(capsys):
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert {"demo", "fit", "predict", "evaluate"} <= set(sub.choices)
    for name, p in sub.choices.items():
        assert re.search(r"examples?:", p.epilog or ""), name
        assert "humanpred " + name.split()[0] in p.epilog


def test_console_script_runs():
    out = subprocess.run([sys.executable, "-m", "humanpred.cli", "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and "humanpred" in out.stdout


@pytest.mark.slow
def test_demo_writes_results_and_figure(tmp_path, capsys):
    rc = main(["demo", "--out", str(tmp_path), "--quiet", "--max-windows", "150", "--test-windows", "6"])
    assert rc == 0
    res = json.loads((tmp_path / "results.json").read_text())
    name = next(k for k in res if k != "config")
    assert name == "synthetic-reaches (joint_angles)"
    assert set(res[name]) == {"zero_vel", "vel_pred", "lin_pred", "ja_multistep", "ja_trajopt"}
    for joint in ("shoulder", "elbow", "wrist"):
        assert len(res[name]["ja_trajopt"][joint]["per_step_mean"]) == 30
    # lin_pred and ja_trajopt get the true wrist at the last step as their goal and meet it
    assert res[name]["ja_trajopt"]["wrist"]["per_step_mean"][-1] < 1e-4
    assert (tmp_path / "per_step_error.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    page = (tmp_path / "prediction.html").read_text()
    assert "<html" in page.lower() and len(page) > 10_000
    assert "| ja_trajopt |" in capsys.readouterr().out


def test_demo_on_the_papers_1d_data(tmp_path, capsys):
    rc = main(["demo", "--data", "synthetic", "--out", str(tmp_path), "--quiet", "--max-windows", "120",
               "--test-windows", "20"])
    assert rc == 0
    res = json.loads((tmp_path / "results.json").read_text())
    assert set(res["synthetic"]) == {"zero_vel", "vel_pred", "lin_pred", "gp_multistep", "gp_trajopt"}
    assert not (tmp_path / "prediction.html").exists()  # no skeleton to show for 1-D data


def test_evaluate_fit_predict(tmp_path, capsys):
    js = tmp_path / "e.json"
    assert main(["evaluate", "--data", "synthetic", "--methods", "vel_pred,gp_multistep", "--horizon", "10",
                 "--max-windows", "100", "--test-windows", "30", "--json", str(js), "--quiet"]) == 0
    assert json.loads(js.read_text())["config"]["horizon"] == 10
    model = tmp_path / "m.npz"
    assert main(["fit", "--data", "synthetic", "--out", str(model), "--max-windows", "100", "--quiet",
                 "--max-iter", "30"]) == 0
    assert "Theta" in capsys.readouterr().out
    past = tmp_path / "past.csv"
    np.savetxt(past, np.linspace(0, 0.5, 10)[:, None], delimiter=",")
    pred = tmp_path / "p.npz"
    assert main(["predict", "--model", str(model), "--past", str(past), "--horizon", "12", "--out", str(pred),
                 "--json", str(tmp_path / "p.json")]) == 0
    with np.load(pred) as z:
        assert z["states"].shape == (12, 1) and np.all(np.isfinite(z["states"]))
    assert len(json.loads((tmp_path / "p.json").read_text())["states"]) == 12


def test_fit_with_a_sparse_gp_and_a_prior_mean(tmp_path, capsys, sparse_gp_file):
    from humanpred.dynamics.gp import GPDynamics
    from humanpred.gp.sparse import SparseTrajectoryGP

    model = tmp_path / "s.npz"
    assert main(["fit", "--data", "synthetic-reaches", "--representation", "wrist", "--gp", "sparse",
                 "--n-inducing", "30", "--max-iter", "5", "--no-calibrate", "--out", str(model), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "sparse GP, M=30, prior mean linear" in out  # auto: the linear prior for the wrist
    assert "evidence lower bound" in out and "nan" not in out.split("evidence lower bound")[1].split("(")[0]
    dyn = GPDynamics.load(model)
    assert isinstance(dyn.gp_, SparseTrajectoryGP) and dyn.gp_.inducing_.shape[0] == 30 and dyn.mean == "linear"
    assert not dyn.calibrate
    assert main(["fit", "--data", "synthetic", "--mean", "constant_velocity", "--max-windows", "60", "--max-iter",
                 "5", "--out", str(tmp_path / "c.npz"), "--quiet"]) == 0
    c = GPDynamics.load(tmp_path / "c.npz")
    assert c.mean == "constant_velocity" and c.gp == "exact" and not c.calibrate  # 1-D data: the paper's GP
    # the default preset (--gp auto, --calibrate auto): wrist data with more windows than presets.SPARSE_ABOVE
    # (tests/conftest.py's sparse_gp_file is that fit)
    model_k, printed = sparse_gp_file
    assert "calibrated on" in printed
    k = GPDynamics.load(model_k)
    assert isinstance(k.gp_, SparseTrajectoryGP) and k.n_windows_ > 300
    assert k.calibrate and k.calibration_.info["n_folds"] >= 2 and 0 <= k.calibration_.residual_weight <= 1
    assert k.calibration_.info["objective"] == "balanced" and k.calibration_folds is None  # the wrist's (presets)
    # --max-windows caps the GP's windows before the exact/sparse switch: 300 windows take the exact GP
    assert main(["fit", "--data", "synthetic-reaches", "--representation", "wrist", "--no-calibrate", "--max-windows",
                 "300", "--max-iter", "3", "--out", str(tmp_path / "x.npz"), "--quiet"]) == 0
    x = GPDynamics.load(tmp_path / "x.npz")
    assert x.gp == "exact" and x.n_windows_ == 300
    assert main(["fit", "--data", "synthetic", "--n-inducing", "0", "--out", str(tmp_path / "z.npz")]) == 2
    assert "--n-inducing must be >= 1" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["evaluate", "--data", "synthetic", "--methods", "nope"], "unknown method 'nope'"),
        (["evaluate", "--data", "/no/such/file", "--methods", "vel_pred"], "no such file"),
        (["predict", "--model", "/no/model.npz", "--past", "x.npy", "--out", "o.npz"], "no such file"),
    ],
)
def test_bad_input_gives_one_line_and_status_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_evaluate_model_scores_the_windows_predict_gives(tmp_path, capsys):
    """evaluate --model: gp_multistep's errors are those of `humanpred predict` on the same windows."""
    from humanpred.representation import joint_positions

    model = tmp_path / "m.npz"
    assert main(["fit", "--data", "synthetic-reaches", "--representation", "wrist", "--no-calibrate", "--max-windows",
                 "200", "--max-iter", "10", "--out", str(model), "--quiet"]) == 0
    js = tmp_path / "e.json"
    assert main(["evaluate", "--model", str(model), "--data", "synthetic-reaches", "--methods",
                 "vel_pred,gp_multistep", "--horizon", "12", "--test-windows", "3", "--json", str(js), "--quiet"]) == 0
    res = json.loads(js.read_text())
    config = res["config"]
    assert config["representation"] == "wrist" and config["history"] == 10 and config["model"] == str(model)
    assert config["gp_settings"]["preset"] == "default" and config["gp_settings"]["overrides"] == [
        "max_windows", "calibrate", "gp_options"]
    errors = []
    for k, window in enumerate(config["test_windows"]):
        pred = tmp_path / f"p{k}.npz"
        assert main(["predict", "--model", str(model), "--data", "synthetic-reaches", "--trajectory",
                     window["trajectory"], "--at", str(window["frame"]), "--horizon", "12", "--out", str(pred)]) == 0
        with np.load(pred) as z:
            truth = joint_positions("wrist", z["truth"])["wrist"]
            errors.append(np.linalg.norm(z["wrist_position"] - truth, axis=1))
    scored = res["synthetic-reaches"]["gp_multistep"]["wrist"]["per_step_mean"]
    np.testing.assert_allclose(scored, np.mean(errors, axis=0), rtol=1e-9, atol=1e-12)
    assert main(["evaluate", "--model", str(model), "--data", "synthetic-reaches", "--history", "5"]) == 2
    assert "--history 5 differs from the model's 10" in capsys.readouterr().err
    assert main(["evaluate", "--model", str(model), "--data", "synthetic-reaches", "--gp", "sparse"]) == 2
    assert "--gp applies to fitting" in capsys.readouterr().err


def test_fit_and_evaluate_build_the_same_gp(tmp_path, sparse_gp_file):
    """Without --model, evaluate's GP methods get the GP that fit builds from the same training data."""
    from conftest import SPARSE_FIT_OPTIONS

    from humanpred.dynamics.gp import GPDynamics

    common = list(SPARSE_FIT_OPTIONS)
    model = sparse_gp_file[0]  # humanpred fit with the same options (tests/conftest.py)
    js = tmp_path / "e.json"
    assert main(["evaluate", *common, "--test-data", "synthetic-reaches", "--methods", "gp_multistep",
                 "--horizon", "5", "--test-windows", "2", "--json", str(js)]) == 0
    fitted = GPDynamics.load(model)
    evaluated = json.loads(js.read_text())["config"]["gp_settings"]["gp_multistep"]
    assert evaluated == fitted.extra_["gp_settings"]
    assert evaluated["gp"] == "sparse" and evaluated["calibrate"] and evaluated["mean"] == "linear"  # the preset
    assert fitted.gp == "sparse" and fitted.calibrate and fitted.calibration_objective == "balanced"
