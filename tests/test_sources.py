"""Data sources: class folders with skeletons in ../asf, several sources in one dataset, motion classes."""

from __future__ import annotations

from pathlib import Path

from humanpred.data.mocap import load_clips


def test_class_folder_finds_skeletons_in_parent_asf(hdm05_more_dir: Path):
    # issue 14 case 16: a class folder of AMC files whose ASF files sit in ../asf
    clips = load_clips(hdm05_more_dir / "rotateArmsBothBackward1Reps")
    assert len(clips) == 16
    assert {c.actor for c in clips} == {"bd", "bk", "dg", "mm", "tr"}
    # each clip uses its own actor's skeleton: the bone lengths differ between actors
    by_actor = {c.actor: c for c in clips}
    assert all(Path(c.source).suffix == ".amc" for c in clips)
    ups = {a: float(abs(c.landmark("thorax")[0][2] - c.landmark("pelvis")[0][2])) for a, c in by_actor.items()}
    assert len({round(v, 4) for v in ups.values()}) > 1
