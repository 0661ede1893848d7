"""Datasets from clips (reach frame, representations, split, save/load) and the `data` CLI functions."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from humanpred.data import Dataset, build_dataset, load_clips, load_dataset
from humanpred.data.mocap import reach_frame, to_reach_frame
from humanpred.errors import InputError

FEW = ["HDM_bd_grabHighR_001_120", "HDM_bk_grabHighR_005_120", "HDM_mm_grabHighR_017_120", "HDM_tr_grabHighR_023_120"]


@pytest.fixture(scope="module")
def few_clips(hdm05_dir: Path):
    return [load_clips(hdm05_dir / "grabHighR" / f"{n}.amc")[0] for n in FEW]


def test_reach_frame_axes(few_clips):
    clip = few_clips[0]
    origin, R, how = reach_frame(clip, 0)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    assert "pelvis" in how and "lhip" in how
    local = {k: to_reach_frame(clip.landmark(k)[0], origin, R) for k in ("pelvis", "lhip", "rhip", "thorax")}
    np.testing.assert_allclose(local["pelvis"], 0, atol=1e-12)
    assert local["lhip"][1] > 0 > local["rhip"][1]  # y left
    assert local["thorax"][2] > 0.3  # z up


def test_wrist_and_arm_datasets(few_clips, tmp_path: Path):
    wrist = build_dataset(few_clips, "wrist")
    arm = build_dataset(few_clips, "arm")
    assert len(wrist) == len(arm) == 4 and wrist.dim == 3 and arm.dim == 9
    assert wrist.state_names == ["wrist_x", "wrist_y", "wrist_z"]
    assert arm.state_names[:3] == ["shoulder_x", "shoulder_y", "shoulder_z"]
    assert wrist.fps == 120.0 and wrist.actors == ["bd", "bk", "mm", "tr"] and wrist.names == FEW
    assert wrist.meta["test_actors"] == ["mm", "tr"] and "CC BY-SA 3.0" in wrist.meta["licence"]
    for t, w, g in zip(arm.trajectories, wrist.trajectories, wrist.goals, strict=True):
        np.testing.assert_allclose(t[:, 6:9], w)
        np.testing.assert_allclose(g, w[-1])
        assert np.all(np.isfinite(t))
        # the goal is up and in front of the pelvis, on the right
        assert g[0] > 0.3 and g[2] > 0.4 and g[1] < 0.1
        # the shoulder stays near its place in the pelvis frame: right side, ~0.4-0.6 m up
        assert np.all(t[:, 1] < 0) and 0.3 < np.median(t[:, 2]) < 0.7
    train, test = wrist.split_by_actor(wrist.meta["test_actors"])
    assert set(train.actors) == {"bd", "bk"} and set(test.actors) == {"mm", "tr"}
    out = arm.save(tmp_path / "arm.npz")
    back = load_dataset(out)
    assert back.representation == "arm" and len(back) == 4
    np.testing.assert_array_equal(back.trajectories[2], arm.trajectories[2])
    whole = build_dataset(few_clips[:1], "wrist", reaches=False)
    assert len(whole.trajectories[0]) == few_clips[0].n_frames


def test_icl_wrist_dataset_is_finite_and_arm_is_skipped(shared_data: Path):
    path = shared_data / "icl_human_assembly_arm" / "Task3" / "Human2" / "trial2.txt"
    clips = load_clips(path, fps=30)
    ds = build_dataset(clips, "wrist", reaches=False)
    assert len(ds) == 1 and np.all(np.isfinite(ds.trajectories[0])) and "MIT" in ds.meta["licence"]
    assert "shoulder-midpoint" in ds.meta["frame"] or "world axes" in ds.meta["frame"]
    with pytest.raises(InputError, match="no finite shoulder/elbow/wrist"):
        build_dataset(clips, "arm", reaches=False)


def test_joint_angle_dataset(few_clips):
    pytest.importorskip("pinocchio")
    ds = build_dataset(few_clips[:1], "joint_angles")
    from humanpred.kinematics.model import HumanModel

    model = HumanModel.load()
    assert ds.dim == model.nq == 17 and ds.state_names == list(model.joint_names)
    res = ds.meta["ik_median_residual_mm"]
    assert set(res) == {"pelvis", "thorax", "shoulder", "elbow", "wrist"}
    assert res["wrist"] < 20.0
    # FK of the fitted angles lands near the wrist trajectory (the goal is the wrist at the reach end)
    q_end = ds.trajectories[0][-1]
    assert np.linalg.norm(model.frame_position("wrist", q_end) - ds.goals[0]) < 0.03


@pytest.mark.slow
def test_data_info_lists_29_clips_and_5_actors(hdm05_dir: Path, tmp_path: Path):
    from humanpred.cli.data import add_parser, data_info, format_info

    info = data_info(hdm05_dir)
    assert info["n_clips"] == 29 and info["n_actors"] == 5 and info["fps"] == [120.0]
    assert set(info["actors"]) == {"bd", "bk", "dg", "mm", "tr"}
    assert info["n_frames"] == 7506
    assert all(c["reaches"] for c in info["clips"])
    assert "29 clips" in format_info(info)
    parser = argparse.ArgumentParser(prog="humanpred")
    add_parser(parser.add_subparsers(dest="command"))
    out = tmp_path / "info.json"
    args = parser.parse_args(["data", "info", str(hdm05_dir), "--json", str(out)])
    assert args.func(args) == 0 and json.loads(out.read_text())["n_clips"] == 29


def test_data_convert_command(hdm05_dir: Path, tmp_path: Path, capsys):
    from humanpred.cli.data import add_parser

    parser = argparse.ArgumentParser(prog="humanpred")
    add_parser(parser.add_subparsers(dest="command"))
    out = tmp_path / "w.npz"
    src = hdm05_dir / "grabHighR" / f"{FEW[0]}.amc"
    args = parser.parse_args(["data", "convert", str(src), "--representation", "wrist", "--out", str(out)])
    assert args.func(args) == 0
    assert Dataset.load(out).representation == "wrist"
    bad = parser.parse_args(["data", "convert", str(tmp_path / "nope"), "--representation", "arm", "--out", str(out)])
    assert bad.func(bad) == 2 and "no such file" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parser.parse_args(["data", "convert", "x", "--help"])
    assert "example" in capsys.readouterr().out
