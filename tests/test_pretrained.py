"""The pretrained models of models/pretrained (benchmarks/build_pretrained.py) and the one model resolver
(humanpred.dynamics.pretrained.resolve_model): names load wherever a model file does, a file of that name wins,
the shipped files match their recipe (settings, training windows' hash, predictions on 10 windows) without a
refit, and an installed wheel carries them."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from humanpred.dynamics.gp import GPDynamics
from humanpred.dynamics.pretrained import PretrainedModelNotice, pretrained_dir, pretrained_models, resolve_model
from humanpred.errors import ModelFileError

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
NAMES = ("hdm05-wrist", "hdm05-arm", "hdm05-joint_angles")
MAX_BYTES = 3 * 2**20


def test_the_three_models_ship_with_cards_and_manifests():
    known = pretrained_models()
    assert set(NAMES) <= set(known), sorted(known)
    for name in NAMES:
        m = known[name]
        assert m.path.stat().st_size <= MAX_BYTES, (name, m.path.stat().st_size)
        text = m.card.read_text(encoding="utf-8")
        for needed in ("CC BY-SA 3.0", "Documentation Mocap Database HDM05", "Leave-one-class-out",
                       "describe the recipe", "python benchmarks/build_pretrained.py", m.manifest["training_windows"]
                       ["sha256"]):
            assert needed in text, (name, needed)
        assert m.manifest["command"].startswith("python benchmarks/build_pretrained.py")


def test_a_sparse_model_file_keeps_no_training_windows():
    dyn = GPDynamics.load(pretrained_models()["hdm05-wrist"].path)
    assert dyn.gp == "sparse" and dyn.gp_.X_train_ is None
    with np.load(pretrained_models()["hdm05-wrist"].path) as z:
        assert not any("train" in k for k in z.files), z.files
    assert dyn.training_windows_["n"] == dyn.n_windows_ > 40_000


def test_a_name_resolves_to_the_packaged_file_and_says_so(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.warns(PretrainedModelNotice, match="hdm05-arm: using the pretrained model"):
        assert resolve_model("hdm05-arm") == pretrained_models()["hdm05-arm"].path
    (tmp_path / "hdm05-arm").write_bytes(b"mine")  # an existing file of that name wins
    with pytest.warns(PretrainedModelNotice, match="using the file .*not the pretrained model"):
        assert resolve_model("hdm05-arm") == Path("hdm05-arm")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a plain path says nothing
        assert resolve_model(tmp_path / "hdm05-arm") == tmp_path / "hdm05-arm"
    with pytest.raises(ModelFileError, match="no such file, and no pretrained model .*hdm05-wrist"):
        resolve_model("hdm05-wirst")


def test_every_loading_path_takes_a_name(capsys):
    from humanpred.cli.app import main
    from humanpred.online.predictor import OnlinePredictor

    with pytest.warns(PretrainedModelNotice):
        online = OnlinePredictor("hdm05-arm")
    assert online.representation == "arm" and online.fps == 120.0
    with pytest.warns(PretrainedModelNotice):
        assert GPDynamics.load("hdm05-joint_angles").extra_["representation"] == "joint_angles"
    assert main(["models"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in NAMES) and "MB" in out


def test_predict_by_name(tmp_path, hdm05_dir, capsys):
    from humanpred.cli.app import main

    clip = sorted(hdm05_dir.rglob("*.amc"))[0]
    out = tmp_path / "p.npz"
    code = main(["predict", "--model", "hdm05-wrist", "--data", str(clip), "--at", "0.5s", "--goal-from-data",
                 "--out", str(out)])
    assert code == 0 and out.is_file()
    assert "using the pretrained model" in capsys.readouterr().err


@pytest.mark.parametrize("name", NAMES)
def test_the_shipped_file_matches_its_recipe(name, shared_data):
    """CI: the settings fit would choose for the recipe's data, the hash of the windows it would train on, and the
    predictions on the manifest's 10 windows, all without refitting."""
    import build_pretrained as bp

    from humanpred.data.windows import make_windows
    from humanpred.dynamics.gp_file import windows_record
    from humanpred.dynamics.presets import resolve_preset, training_windows

    model = pretrained_models()[name]
    dyn = GPDynamics.load(model.path)
    rep = bp.RECIPES[name]
    data = bp.recipe_data(rep)
    settings = resolve_preset("default", rep, training_windows(data.trajectories, dyn.history), dyn.history)
    assert dyn.extra_["gp_settings"] == settings.to_dict() == model.manifest["gp_settings"]
    win = make_windows(data.trajectories, dyn.history, 1, n_windows=settings.max_windows, seed=0)
    record = windows_record(win.past, win.future[:, 0, :])
    assert record == dyn.training_windows_ == model.manifest["training_windows"], (
        f"{name}: the recipe's training windows changed; rebuild with python benchmarks/build_pretrained.py")
    got = bp.check_predictions(dyn, bp.check_windows(data, dyn.history))
    want = model.manifest["check_predictions"]
    np.testing.assert_allclose(got["mean"], want["mean"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(got["var"], want["var"], rtol=1e-7, atol=1e-15)


@pytest.mark.slow
def test_an_installed_wheel_loads_a_model_by_name(tmp_path):
    """Build the wheel from a copy of this tree, install it (unpacked, no dependencies, no index) beside the test
    environment's packages, and load a pretrained model by name from the installed copy."""
    src = tmp_path / "src"
    for folder in ("humanpred", "models"):
        shutil.copytree(ROOT / folder, src / folder, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    out = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
                          "-q", "-w", str(tmp_path), str(src)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    wheel = next(tmp_path.glob("humanpred-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    assert {f"humanpred/models/pretrained/{n}.{ext}" for n in NAMES for ext in ("npz", "md", "json")} <= set(names)
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    code = ("import humanpred, warnings\n"
            "from humanpred.dynamics.gp import GPDynamics\n"
            "from humanpred.dynamics.pretrained import pretrained_dir\n"
            "warnings.simplefilter('ignore')\n"
            "dyn = GPDynamics.load('hdm05-wrist')\n"
            "print(humanpred.__file__, pretrained_dir(), dyn.extra_['representation'])\n")
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(site)},
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    module, folder, rep = run.stdout.split()
    assert Path(module).resolve().is_relative_to(site.resolve()), module
    assert Path(folder).resolve().is_relative_to(site.resolve()) and rep == "wrist", run.stdout


def test_manifests_are_json_with_a_command():
    for name in NAMES:
        manifest = json.loads((pretrained_dir() / f"{name}.json").read_text())
        assert isinstance(manifest["command"], str) and manifest["name"] == name
