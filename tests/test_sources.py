"""Data sources: class folders with skeletons in ../asf, several sources in one dataset, motion classes."""

from __future__ import annotations

import csv
import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from humanpred.data import Dataset, Source, concatenate_datasets, load_clips, open_dataset
from humanpred.data.clip import motion_class_from_name, source_class
from humanpred.errors import InputError, UnknownNameError

ROTATE = "rotateArmsBothBackward1Reps"  # the smallest hdm05_more class: 16 clips, 1,742 frames


def test_class_folder_finds_skeletons_in_parent_asf(hdm05_more_dir: Path):
    # a class folder of AMC files whose ASF files sit in ../asf
    clips = load_clips(hdm05_more_dir / ROTATE)
    assert len(clips) == 16
    assert {c.actor for c in clips} == {"bd", "bk", "dg", "mm", "tr"}
    # each clip uses its own actor's skeleton: the trunk length differs between actors
    by_actor = {c.actor: c for c in clips}
    ups = {a: float(abs(c.landmark("thorax")[0][2] - c.landmark("pelvis")[0][2])) for a, c in by_actor.items()}
    assert len({round(v, 4) for v in ups.values()}) > 1


def test_motion_class_from_names_and_folders(tmp_path: Path):
    assert motion_class_from_name("HDM_bd_grabHighR_001_120") == "grabHighR"
    assert motion_class_from_name("HDM_tr_elbowToKnee1RepsLelbowStart_027_120_reach1") == "elbowToKnee1RepsLelbowStart"
    assert motion_class_from_name("trial1") == "" and motion_class_from_name("HDM_bd") == ""
    (tmp_path / "Task2").mkdir()
    (tmp_path / "Task2" / "trial1.txt").write_text("x")
    assert source_class(tmp_path / "Task2") == "Task2" and source_class(tmp_path / "Task2" / "trial1.txt") == "Task2"


@pytest.fixture(scope="module")
def mixed(hdm05_dir: Path, hdm05_more_dir: Path) -> Dataset:
    """grabHighR reaches + one hdm05_more class as whole clips, wrist."""
    return open_dataset([Source(hdm05_dir), Source(hdm05_more_dir / ROTATE, whole_clips=True)], "wrist")


def test_reaches_and_whole_clips_in_one_dataset(mixed: Dataset, hdm05_dir: Path, hdm05_more_dir: Path, tmp_path):
    counts = Counter(mixed.classes)
    assert counts == {"grabHighR": 29, ROTATE: 16}
    # whole clips: one trajectory of every frame of each clip; reaches: a segment shorter than its clip
    frames = {r["clip"].removesuffix(".amc"): int(r["frames"])
              for r in csv.DictReader((hdm05_more_dir / "clips_summary.csv").open()) if r["class"] == ROTATE}
    for name, cls, t in zip(mixed.names, mixed.classes, mixed.trajectories, strict=True):
        if cls == ROTATE:
            assert len(t) == frames[name]
    reach = open_dataset(hdm05_dir, "wrist")
    assert [len(t) for t in mixed.trajectories[:29]] == [len(t) for t in reach.trajectories]
    assert reach.classes == ["grabHighR"] * 29  # the single-source call still works, and carries classes
    # the standard split by actor applies to every source
    assert mixed.meta["test_actors"] == ["mm", "tr"]
    train, test = mixed.split_by_actor(mixed.meta["test_actors"])
    assert set(test.classes) == set(train.classes) == {"grabHighR", ROTATE}
    assert set(test.actors) == {"mm", "tr"} and not set(train.actors) & {"mm", "tr"}
    assert len(mixed.meta["sources"]) == 2 and mixed.meta["sources"][1]["reaches"] is False
    # leave one class out
    assert set(mixed.select_classes(exclude=[ROTATE]).classes) == {"grabHighR"}
    with pytest.raises(UnknownNameError, match="grabHighR"):
        mixed.select_classes(exclude=["squat"])
    # classes survive save/load; a file written before classes existed loads, classes from the names
    back = Dataset.load(mixed.save(tmp_path / "mixed.npz"))
    assert back.classes == mixed.classes
    z = dict(np.load(tmp_path / "mixed.npz"))
    header = json.loads(str(z["header"][()]))
    del header["classes"]
    z["header"] = np.array(json.dumps(header))
    np.savez(tmp_path / "old.npz", **z)
    assert Dataset.load(tmp_path / "old.npz").classes == mixed.classes


def test_sources_must_share_fps_and_representation(mixed: Dataset, hdm05_dir: Path, tmp_path: Path):
    arm = tmp_path / "arm.npz"
    open_dataset(hdm05_dir / "grabHighR" / "HDM_bd_grabHighR_001_120.amc", "arm").save(arm)
    with pytest.warns(UserWarning, match="ignored"), pytest.raises(InputError, match="representation 'arm'.*'wrist'"):
        open_dataset([Source(hdm05_dir), Source(arm)], "wrist")
    slow = Dataset("wrist", [t[::4] for t in mixed.trajectories[:3]], 30.0, list(mixed.state_names))
    with pytest.raises(InputError, match=r"is at 30 Hz but .* is at 120 Hz"):
        concatenate_datasets([mixed, slow], ["hdm", "slow"])
    with pytest.raises(InputError, match="no such file"):
        open_dataset([Source(hdm05_dir), Source(tmp_path / "nope", whole_clips=True)], "wrist")
    with pytest.raises(InputError, match="no data sources"):
        open_dataset([], "wrist")


def test_mixed_split_keeps_each_sources_side(mixed: Dataset):
    synth = open_dataset("synthetic-reaches", "wrist", n_trajectories=12)
    assert set(synth.classes) == {"synthetic-reaches"}
    both = concatenate_datasets([mixed, synth.__class__(**{**synth.__dict__, "fps": mixed.fps})], ["hdm", "syn"])
    assert "test_actors" not in both.meta
    test = set(both.meta["test_names"])
    hdm_test = {n for n, a in zip(mixed.names, mixed.actors, strict=True) if a in ("mm", "tr")}
    assert hdm_test <= test  # HDM05 still split by actor
    syn_test = test - hdm_test
    assert 0 < len(syn_test) < 12  # the synthetic source split 70/30 within itself
    assert len(set(both.names)) == len(both)
    # the data layer's standard split is the evaluation's
    from humanpred.data.dataset import standard_test_indices
    from humanpred.evaluation.runner import standard_split

    for ds in (mixed, synth, both):
        idx, desc = standard_test_indices(ds)
        _, test_side, split = standard_split(ds)
        assert [ds.names[i] for i in idx] == test_side.names and desc["kind"] == split["kind"]


def test_cli_evaluate_and_fit_with_several_sources(hdm05_dir: Path, hdm05_more_dir: Path, tmp_path: Path, capsys):
    from humanpred.cli.app import main

    out = tmp_path / "res.json"
    rc = main(["evaluate", "--data", str(hdm05_dir), "--clips", str(hdm05_more_dir / ROTATE), "--representation",
               "wrist", "--methods", "vel_pred", "--horizon", "5", "--test-windows", "20", "--quiet",
               "--json", str(out)])
    assert rc == 0
    res = json.loads(out.read_text())
    assert res["config"]["split"] == {"kind": "actor", "test": ["mm", "tr"]}
    (name,) = [k for k in res if k != "config"]
    assert "--clips" in name and ROTATE in name
    # --test-clips: train on grabHighR reaches, test on whole clips of a class never trained on
    rc = main(["evaluate", "--data", str(hdm05_dir), "--test-clips", str(hdm05_more_dir / ROTATE),
               "--representation", "wrist", "--methods", "vel_pred", "--horizon", "5", "--test-windows", "20",
               "--quiet", "--json", str(out)])
    assert rc == 0 and json.loads(out.read_text())["config"]["split"]["kind"] == "given"
    # fit on whole clips alone; no source at all is refused with a message
    model = tmp_path / "m.npz"
    assert main(["fit", "--clips", str(hdm05_more_dir / ROTATE), "--representation", "wrist", "--out", str(model),
                 "--max-windows", "60", "--max-iter", "3", "--gp", "exact", "--no-calibrate", "--quiet"]) == 0
    assert model.is_file()
    assert main(["fit", "--representation", "wrist", "--out", str(model)]) == 2
    assert "--clips PATH" in capsys.readouterr().err


@pytest.mark.slow
def test_all_of_hdm05_more_as_whole_clips(hdm05_more_dir: Path):
    summary = list(csv.DictReader((hdm05_more_dir / "clips_summary.csv").open()))
    ds = open_dataset(Source(hdm05_more_dir, whole_clips=True), "wrist")
    assert len(ds) == len(summary) == 212
    assert sum(len(t) for t in ds.trajectories) == sum(int(r["frames"]) for r in summary) == 46157
    assert Counter(ds.classes) == Counter(r["class"] for r in summary)
    assert ds.meta["test_actors"] == ["mm", "tr"] and "CC BY-SA" in ds.meta["licence"]


def test_reproduce_takes_several_sources(hdm05_more_dir: Path, monkeypatch):
    import argparse

    from humanpred.cli.reproduce import _spec, add_parser
    from humanpred.evaluation.reproduce import dataset_label

    monkeypatch.setenv("HUMANPRED_DATA", str(hdm05_more_dir.parent))
    parser = argparse.ArgumentParser()
    add_parser(parser.add_subparsers())
    assert _spec(parser.parse_args(["reproduce", "--out", "x"])) == "synthetic-reaches"
    assert _spec(parser.parse_args(["reproduce", "--data", "hdm05", "--out", "x"])) == "hdm05"
    spec = _spec(parser.parse_args(["reproduce", "--data", "hdm05", "--clips", str(hdm05_more_dir / ROTATE),
                                    "--out", "x"]))
    assert spec == [Source(str(hdm05_more_dir.parent / "hdm05_reach")), Source(str(hdm05_more_dir / ROTATE), True)]
    assert dataset_label(spec) == f"hdm05_reach + {ROTATE} (clips)"


@pytest.mark.slow
def test_whole_clips_in_joint_angles_go_through_ik_and_are_cached(hdm05_more_dir: Path, tmp_path: Path, monkeypatch):
    pytest.importorskip("pinocchio")
    monkeypatch.setenv("HUMANPRED_CACHE", str(tmp_path))
    src = Source(hdm05_more_dir / ROTATE, whole_clips=True)
    ds = open_dataset(src, "joint_angles")
    assert len(ds) == 16 and ds.dim == 17 and set(ds.classes) == {ROTATE}
    assert sum(len(t) for t in ds.trajectories) == 1742
    assert ds.meta["ik_median_residual_mm"]["wrist"] < 20.0 and len(ds.meta["ik"]) == 16
    (cached,) = tmp_path.glob("dataset_joint_angles_*.npz")
    again = open_dataset(src, "joint_angles")  # read from the cache: the same trajectories
    assert again.classes == ds.classes
    np.testing.assert_array_equal(again.trajectories[5], ds.trajectories[5])
    assert cached.stat().st_mtime_ns == next(tmp_path.glob("dataset_joint_angles_*.npz")).stat().st_mtime_ns


def test_units_per_source_and_on_the_command_line(tmp_path: Path, monkeypatch):
    import argparse
    import warnings

    from humanpred.cli.sources import add_source_arguments, sources
    from humanpred.data.loaders.bvh import write_example_bvh

    monkeypatch.setenv("HUMANPRED_CACHE", str(tmp_path / "cache"))
    bvh = write_example_bvh(tmp_path / "cm.bvh")  # centimetres, detected
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # an explicit unit: no detection warning
        base = open_dataset(Source(bvh, whole_clips=True), "arm")
        given = open_dataset([Source(bvh, whole_clips=True, units="cm")], "arm")
        double = open_dataset([Source(bvh, whole_clips=True, units=0.02)], "arm")
        default = open_dataset([Source(bvh, whole_clips=True)], "arm", units=0.02)  # open_dataset's, for the rest
    np.testing.assert_array_equal(given.trajectories[0], base.trajectories[0])
    np.testing.assert_allclose(double.trajectories[0], 2 * base.trajectories[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(default.trajectories[0], double.trajectories[0])
    with pytest.raises(InputError, match=r"--clips .*cm\.bvh: units='feet' is not a unit; give one of m, cm"):
        Source(bvh, whole_clips=True, units="feet")

    p = argparse.ArgumentParser()
    add_source_arguments(p, "synthetic-reaches")
    assert sources(p.parse_args(["--data", str(bvh)])) == str(bvh)
    (src,) = sources(p.parse_args(["--data", str(bvh), "--units", "0.02"]))
    assert src == Source(str(bvh), units="0.02")
