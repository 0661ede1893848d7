"""Frame rates end to end: a 30 Hz BVH predicted by a 120 Hz model (resampled) and viewed with its ground truth,
a CMU-style 120.0005 Hz file taken by a 120 Hz model, ``--fps`` refused on files with a rate unless
``--override-fps``, ``rate=`` / ``--rate`` on sources and ``data convert``, and ``--horizon`` in seconds."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from humanpred.cli import main
from humanpred.cli.common import steps_or_seconds
from humanpred.data.dataset import Dataset, concatenate_datasets
from humanpred.data.loaders.bvh import write_example_bvh
from humanpred.data.rates import format_rate, stores_rate
from humanpred.data.resample import resample
from humanpred.data.sources import Source, open_dataset
from humanpred.errors import InputError

CMU_FRAME_TIME = ".0083333"  # what CMU's BVH conversions write: 120.0005 Hz


@pytest.fixture(scope="module")
def wrist_model(tmp_path_factory) -> Path:
    """A small 120 Hz wrist model (exact GP on 60 windows of synthetic reaches; T = 10), saved as ``fit`` saves."""
    from humanpred.dynamics.gp import GPDynamics

    data = open_dataset("synthetic-reaches", "wrist", n_trajectories=6)
    dyn = GPDynamics(history=10, max_windows=60, gp="exact", calibrate=False, gp_options={"max_iter": 5})
    dyn.fit(data.trajectories)
    path = tmp_path_factory.mktemp("model") / "wrist120.npz"
    dyn.save(path, extra={"representation": "wrist", "fps": data.fps, "state_names": data.state_names})
    return path


def _cmu_bvh(path: Path) -> Path:
    """The example BVH with CMU's 7-digit frame time (120.0005 Hz)."""
    write_example_bvh(path, fps=120.0)
    lines = [f"Frame Time: {CMU_FRAME_TIME}" if ln.startswith("Frame Time:") else ln
             for ln in path.read_text().splitlines()]
    path.write_text("\n".join(lines) + "\n")
    return path


def _header(path: Path) -> dict:
    with np.load(path) as z:
        return json.loads(str(z["header"][()]))


def test_a_30hz_bvh_predicts_against_a_120hz_model_and_views_its_truth(wrist_model, tmp_path, capsys):
    bvh = write_example_bvh(tmp_path / "reach30.bvh", fps=30.0, n_frames=60)  # CMU names, reach from frame 20
    pred = tmp_path / "p.npz"
    assert main(["predict", "--model", str(wrist_model), "--data", str(bvh), "--at", "0.5s", "--horizon", "1s",
                 "--out", str(pred)]) == 0
    assert "frame 15 at 30 Hz, resampled" in capsys.readouterr().out
    header = _header(pred)
    assert (header["fps"], header["horizon"], header["horizon_s"]) == (120.0, 120, 1.0)
    src = header["source"]
    assert (src["frame"], src["input_frame"], src["trajectory"]) == (60, 15, "reach30")
    assert src["input_fps"] == pytest.approx(30.0) and src["resample"]["fps_out"] == 120.0
    ds30 = open_dataset(bvh, "wrist", reaches=False)  # Frame Time 0.03333333: 30.0000003 Hz
    clip30, clip120 = ds30.trajectories[0], resample(ds30.trajectories[0], ds30.fps, 120.0)
    with np.load(pred) as z:
        assert z["states"].shape == (120, 3) and z["states_input_grid"].shape == (30, 3)
        np.testing.assert_allclose(z["times"], np.arange(1, 121) / 120.0)
        np.testing.assert_allclose(z["times_input_grid"], np.arange(1, 31) / 30.0, atol=1e-6)
        # the input's frames are every 4th model frame: the interpolated prediction goes through those states
        np.testing.assert_allclose(z["states_input_grid"], z["states"][3::4], atol=1e-6)
        np.testing.assert_allclose(z["truth_input_grid"], clip30[16:46])
        np.testing.assert_allclose(z["truth"], clip120[61:181])
        np.testing.assert_allclose(z["past"], clip120[51:61])
        assert z["wrist_position_input_grid"].shape == (30, 3)
        truth = z["truth"]
    page = tmp_path / "p.html"
    assert main(["view", "--html", str(page), "--prediction", str(pred), "--robot", "none"]) == 0
    err = capsys.readouterr().err
    assert "reach30 frames 51-181 at 120 Hz (frame 15 at 30 Hz)" in err and "not found" not in err
    from humanpred.cli.view import build_scene

    args = argparse.Namespace(prediction=str(pred), data=None, representation=None, seed=0, robot="none")
    np.testing.assert_allclose(build_scene(args).truth, truth)


def test_view_finds_the_truth_of_a_whole_clip_prediction_at_the_models_rate(wrist_model, tmp_path, capsys):
    bvh = write_example_bvh(tmp_path / "late_reach.bvh", fps=120.0, n_frames=200)  # the reach starts at frame 20
    pred = tmp_path / "p.npz"
    assert main(["predict", "--model", str(wrist_model), "--data", str(bvh), "--at", "40", "--out", str(pred)]) == 0
    assert _header(pred)["source"]["resample"] is None
    page = tmp_path / "p.html"
    assert main(["view", "--html", str(page), "--prediction", str(pred), "--data", str(bvh), "--robot",
                 "none"]) == 0
    assert "late_reach frames 31-71 at 120 Hz" in capsys.readouterr().err


def test_a_cmu_120_0005_hz_file_is_accepted_by_a_120_hz_model(wrist_model, tmp_path, capsys):
    bvh = _cmu_bvh(tmp_path / "cmu.bvh")
    ds = open_dataset(bvh, "wrist", reaches=False)
    assert ds.fps == pytest.approx(1 / 0.0083333) and format_rate(ds.fps) == "120.0005 Hz"
    ref = open_dataset(write_example_bvh(tmp_path / "exact.bvh"), "wrist", reaches=False)
    assert concatenate_datasets([ref, ds]).fps == ref.fps  # one rate: the first source's
    pred = tmp_path / "p.npz"
    assert main(["predict", "--model", str(wrist_model), "--data", str(bvh), "--at", "60", "--out", str(pred)]) == 0
    assert "resampled" not in capsys.readouterr().out
    assert _header(pred)["source"]["resample"] is None
    with np.load(pred) as z:  # passed through untouched
        np.testing.assert_array_equal(z["past"], ds.trajectories[0][51:61])
        np.testing.assert_array_equal(z["truth"], ds.trajectories[0][61:91])
        np.testing.assert_allclose(z["states_input_grid"], z["states"], atol=1e-12)


def test_fps_on_a_file_with_a_rate_needs_override_fps(wrist_model, tmp_path, capsys):
    bvh = write_example_bvh(tmp_path / "r.bvh", fps=120.0)
    pred = tmp_path / "p.npz"
    argv = ["predict", "--model", str(wrist_model), "--data", str(bvh), "--at", "60", "--fps", "30", "--out",
            str(pred)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "stores its own frame rate" in err and "--override-fps" in err and "--rate 30" in err
    assert not pred.exists()
    assert main([*argv, "--override-fps"]) == 0  # relabelled as 30 Hz, then resampled to the model's 120 Hz
    assert _header(pred)["source"]["input_fps"] == 30.0 and _header(pred)["source"]["resample"]["fps_in"] == 30.0
    assert main(["data", "convert", str(bvh), "--representation", "wrist", "--fps", "30", "--out",
                 str(tmp_path / "d.npz")]) == 2
    assert "stores its own frame rate" in capsys.readouterr().err
    with pytest.raises(InputError, match="stores its own frame rate"):
        open_dataset(bvh, "wrist", fps=30)
    with pytest.raises(InputError, match="stores its own frame rate"):
        open_dataset("synthetic-reaches", "wrist", fps=30)
    assert open_dataset("synthetic-reaches", "wrist", fps=30, override_fps=True, n_trajectories=4).fps == 30.0
    csv = tmp_path / "t.csv"
    np.savetxt(csv, np.zeros((5, 3)), delimiter=",")
    assert stores_rate(bvh) and not stores_rate(csv)


def test_rate_resamples_sources_before_windowing(tmp_path):
    base = open_dataset("synthetic-reaches", "wrist", n_trajectories=4)
    same = open_dataset("synthetic-reaches", "wrist", n_trajectories=4, rate=120.0)
    assert "resample" not in same.meta  # one rate: untouched
    assert all(np.array_equal(a, b) for a, b in zip(base.trajectories, same.trajectories, strict=True))
    slow = open_dataset("synthetic-reaches", "wrist", n_trajectories=4, rate=30.0)
    assert slow.fps == 30.0 and slow.meta["resample"]["cutoff_hz"] == pytest.approx(12.0)
    for a, b in zip(base.trajectories, slow.trajectories, strict=True):
        np.testing.assert_allclose(b, resample(a, 120.0, 30.0))
    mixed = open_dataset([Source("synthetic-reaches", rate=60.0), Source(write_example_bvh(tmp_path / "x.bvh",
                          fps=30.0))], "wrist", rate=60.0, n_trajectories=4)
    assert mixed.fps == 60.0
    with pytest.raises(InputError, match="is at 30 Hz but .* is at 120 Hz"):
        open_dataset(["synthetic-reaches", str(tmp_path / "x.bvh")], "wrist", n_trajectories=4)
    out = tmp_path / "d30.npz"
    assert main(["data", "convert", str(write_example_bvh(tmp_path / "y.bvh", n_frames=200)), "--representation",
                 "wrist", "--whole-clips", "--rate", "30", "--out", str(out)]) == 0
    converted = Dataset.load(out)
    assert converted.fps == 30.0 and converted.meta["resample"]["fps_in"] == pytest.approx(120.0)
    assert len(converted.trajectories[0]) == 50


def test_horizon_in_steps_or_seconds(wrist_model, tmp_path, capsys):
    parse = steps_or_seconds("--horizon")
    assert parse("1s").frames(30.0) == 30 and parse("0.25s").frames(120.0005) == 30 and parse("12").frames(None) == 12
    assert parse("1s").describe(30.0) == "30 steps (1 s)"
    with pytest.raises(argparse.ArgumentTypeError, match="frames .* or of seconds"):
        parse("one second")
    with pytest.raises(InputError, match="frame rate is not known"):
        parse("1s").frames(None)
    with pytest.raises(SystemExit):
        main(["predict", "--model", str(wrist_model), "--past", "x.npy", "--horizon", "soon", "--out", "p.npz"])
    assert "--horizon: must be a number of frames" in capsys.readouterr().err
