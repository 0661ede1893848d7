"""Loaders other than ASF/AMC: ICL text (NaN gaps), CSV, BVH (bvhio round trip), humoro HDF5, C3D; gaps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from humanpred.data import fill_nan_gaps, load_bvh, load_c3d, load_clips, load_humoro_hdf5, load_joint_text
from humanpred.errors import InputError, ParseError

ICL_NAN_TRIAL = Path("icl_human_assembly_arm") / "Task3" / "Human2" / "trial2.txt"


# ---- gaps ----------------------------------------------------------------------------------------
def test_fill_nan_gaps_interpolates_short_and_splits_long():
    x = np.arange(40, dtype=float)[:, None] * np.ones((1, 3))
    x[5:8] = np.nan  # 3 frames: filled
    x[20:35] = np.nan  # 15 frames: split
    x[0, 1] = np.nan  # a leading NaN cannot be interpolated
    filled, segs = fill_nan_gaps(x, max_gap_frames=5)
    np.testing.assert_allclose(filled[5:8, 0], [5, 6, 7])
    assert segs == [(1, 20), (35, 40)]
    for a, b in segs:
        assert np.all(np.isfinite(filled[a:b]))


def test_icl_loader_with_nan_gaps(shared_data: Path):
    path = shared_data / ICL_NAN_TRIAL
    with pytest.raises(InputError, match="fps"):
        load_joint_text(path)
    clip = load_joint_text(path, fps=30)
    assert clip.n_joints == 6 and clip.fps == 30.0 and clip.actor == "Human2"
    assert clip.landmarks["wrist"] == "RWrist" and clip.landmarks["shoulder"] == "RShoulder"
    assert np.isnan(clip.joint("RWrist")).any()  # two dropout frames
    assert np.isnan(clip.joint("RShoulder")).all()  # written as 0 0 0 on every frame
    pieces = fill_nan_gaps(clip, joints=["RWrist", "RElbow"])
    assert len(pieces) == 1 and pieces[0].n_frames == clip.n_frames
    assert np.all(np.isfinite(pieces[0].landmark("wrist")))
    # camera (y down) -> world z up: shoulders are above the wrists on average
    assert np.nanmean(clip.joint("LShoulder")[:, 2]) > np.nanmean(clip.joint("LWrist")[:, 2])
    # a gap too long to fill splits the clip
    assert fill_nan_gaps(clip, joints=["RShoulder"]) == []


def test_csv_with_header_and_errors(tmp_path: Path):
    p = tmp_path / "arm.csv"
    rng = np.random.default_rng(0)
    data = rng.normal(size=(20, 9))
    header = "RShoulder_x,RShoulder_y,RShoulder_z,RElbow_x,RElbow_y,RElbow_z,RWrist_x,RWrist_y,RWrist_z"
    p.write_text(header + "\n" + "\n".join(",".join(f"{v:.6f}" for v in row) for row in data) + "\n")
    clip = load_joint_text(p, fps=50)
    assert clip.joint_names == ["RShoulder", "RElbow", "RWrist"]
    np.testing.assert_allclose(clip.joint("RWrist"), data[:, 6:9], atol=1e-6)  # header files: world axes
    assert set(clip.landmarks) == {"shoulder", "elbow", "wrist"}
    np.testing.assert_allclose(load_joint_text(p, fps=50, units="mm").joint("RWrist"), data[:, 6:9] * 1e-3, atol=1e-9)
    np.testing.assert_allclose(load_clips(p, fps=50, units=0.01)[0].joint("RWrist"), data[:, 6:9] * 0.01, atol=1e-8)
    with pytest.raises(InputError, match=r"units='feet' is not a unit; give one of m, cm, mm, inch, cmu"):
        load_clips(p, fps=50, units="feet")

    bad = tmp_path / "bad.csv"
    lines = p.read_text().splitlines()
    bad.write_text("\n".join(lines[:5] + [lines[5].replace(lines[5].split(",")[2], "abc")] + lines[6:]))
    with pytest.raises(ParseError, match=r"bad\.csv, line 6: non-numeric value 'abc'"):
        load_joint_text(bad, fps=50)
    bad.write_text("\n".join(lines[:3] + [",".join(lines[3].split(",")[:-1])] + lines[4:]))
    with pytest.raises(ParseError, match=r"line 4: 8 values; expected 9"):
        load_joint_text(bad, fps=50)
    bad.write_text("")
    with pytest.raises(ParseError, match="empty"):
        load_joint_text(bad, fps=50)


# ---- BVH -----------------------------------------------------------------------------------------
def _write_bvh_with_bvhio(path: Path, n_frames: int = 6):
    import bvhio
    import glm
    from bvhio import Joint, Transform

    root = Joint("Hips", restPose=Transform(position=(0, 100, 0)))
    chain = [root]
    for name, off in [
        ("Spine", (0, 20, 0)),
        ("RightShoulder", (-15, 25, 0)),
        ("RightElbow", (-28, 0, 0)),
        ("RightWrist", (-25, 0, 0)),
    ]:
        j = Joint(name, restPose=Transform(position=off))
        chain[-1].attach(j, keep=None)
        chain.append(j)
    rng = np.random.default_rng(1)
    for f in range(n_frames):
        for j in chain:
            shift = glm.vec3(*rng.uniform(-5, 5, 3)) if j is root else glm.vec3(0)
            rot = glm.quat(glm.radians(glm.vec3(*rng.uniform(-40, 40, 3))))
            j.setKeyframe(f, Transform(position=j.RestPose.Position + shift, rotation=rot), keep=None)
    bvhio.writeHierarchy(str(path), root, 1 / 120, n_frames - 1)
    return bvhio.readAsHierarchy(str(path))


def test_bvh_round_trip_via_bvhio(tmp_path: Path):
    p = tmp_path / "arm.bvh"
    hier = _write_bvh_with_bvhio(p)
    clip = load_bvh(p, units="m", axes="z_up")
    assert clip.fps == pytest.approx(120.0)
    assert clip.joint_names[:5] == ["Hips", "Spine", "RightShoulder", "RightElbow", "RightWrist"]
    worst = 0.0
    for f in range(clip.n_frames):
        hier.loadPose(f)
        for j, _, _ in hier.layout():
            worst = max(worst, float(np.abs(clip.joint(j.Name)[f] - np.array(j.PositionWorld)).max()))
    assert worst < 1e-3  # file units (cm); bvhio computes in float32
    # default: centimetres, Y up -> metres, z up
    m = load_bvh(p)
    np.testing.assert_allclose(m.joint("Hips")[:, 2], clip.joint("Hips")[:, 1] * 0.01)
    assert m.landmarks["wrist"] == "RightWrist"


def test_bvh_malformed(tmp_path: Path):
    p = tmp_path / "arm.bvh"
    _write_bvh_with_bvhio(p)
    lines = p.read_text().splitlines()
    motion = next(i for i, ln in enumerate(lines) if ln.startswith("Frame Time")) + 1
    bad = tmp_path / "bad.bvh"
    short = lines.copy()
    short[motion + 1] = " ".join(short[motion + 1].split()[:-2])
    bad.write_text("\n".join(short) + "\n")
    with pytest.raises(ParseError, match=rf"bad\.bvh, line {motion + 2}: frame 1: \d+ values"):
        load_bvh(bad)
    nonnum = lines.copy()
    nonnum[motion] = nonnum[motion].replace(nonnum[motion].split()[3], "oops", 1)
    bad.write_text("\n".join(nonnum) + "\n")
    with pytest.raises(ParseError, match="non-numeric"):
        load_bvh(bad)
    bad.write_text("\n".join(lines[:-2]) + "\n")
    with pytest.raises(ParseError, match="truncated"):
        load_bvh(bad)
    bad.write_text("")
    with pytest.raises(ParseError, match="empty"):
        load_bvh(bad)
    bad.write_text("\n".join(lines[:3]) + "\n")
    with pytest.raises(ParseError):
        load_bvh(bad)


# ---- humoro HDF5 ---------------------------------------------------------------------------------
def test_humoro_hdf5_round_trip(tmp_path: Path):
    from humanpred.data.loaders.humoro import write_humoro_hdf5

    rng = np.random.default_rng(2)
    desc = ["baseTransX", "baseTransY", "baseTransZ", "baseRotZ", "rShoulderRotX", "rElbowRotY"]
    data = rng.normal(size=(300, len(desc)))
    segs = [("null", 0, 40), ("reaching", 40, 160), ("null", 160, 200), ("reachingR", 200, 300)]
    write_humoro_hdf5(
        tmp_path / "mocap.hdf5",
        data,
        desc,
        fixed={"rUpperArmLength": 0.3},
        segments=segs,
        segment_path=tmp_path / "segment.hdf5",
    )
    clip = load_humoro_hdf5(tmp_path / "mocap.hdf5")  # segment.hdf5 found beside it
    assert clip.fps == 120.0 and clip.channel_names == desc
    np.testing.assert_array_equal(clip.channels, data)
    assert clip.segments == segs and clip.n_joints == 0
    (c2,) = load_clips(tmp_path)  # the folder: segment.hdf5 is not a clip
    assert c2.segments == segs
    import h5py

    with h5py.File(tmp_path / "other.hdf5", "w") as f:
        f.create_dataset("points", data=data)
    with pytest.raises(ParseError, match="no 'data' dataset"):
        load_humoro_hdf5(tmp_path / "other.hdf5")


# ---- C3D -----------------------------------------------------------------------------------------
def test_c3d_markers(tmp_path: Path):
    ezc3d = pytest.importorskip("ezc3d")
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100]
    c["parameters"]["POINT"]["LABELS"]["value"] = ("RWRA", "RWRB", "RELB")
    pts = np.ones((4, 3, 25))
    pts[:3] = np.random.default_rng(3).uniform(0, 1000, size=(3, 3, 25))
    c["data"]["points"] = pts
    c.write(str(tmp_path / "t.c3d"))
    clip = load_c3d(tmp_path / "t.c3d", virtual={"RWrist": ["RWRA", "RWRB"]})
    assert clip.fps == 100.0 and clip.joint_names[:4] == ["RWRA", "RWRB", "RELB", "RWrist"]
    np.testing.assert_allclose(clip.joint("RELB"), pts[:3, 2].T * 0.001, atol=1e-6)  # mm -> m
    np.testing.assert_allclose(clip.joint("RWrist"), 0.5 * (pts[:3, 0] + pts[:3, 1]).T * 0.001, atol=1e-6)
    # Plug-in Gait labels: the wrist centre is the mean of WRA and WRB, the elbow the ELB marker
    assert clip.landmarks["wrist"] == "wrist_centre" and clip.provenance["scheme"] == "Plug-in Gait"
    np.testing.assert_allclose(clip.landmark("wrist"), clip.joint("RWrist"), atol=1e-12)
    given = load_c3d(tmp_path / "t.c3d", virtual={"RWrist": ["RWRA", "RWRB"]}, landmarks="wrist=RWrist")
    assert given.landmarks["wrist"] == "RWrist"
    in_cm = load_c3d(tmp_path / "t.c3d", units="cm")  # overrides POINT:UNITS
    np.testing.assert_allclose(in_cm.joint("RELB"), pts[:3, 2].T * 0.01, atol=1e-6)
    (tmp_path / "junk.c3d").write_bytes(b"not a c3d file at all")
    with pytest.raises(ParseError):
        load_c3d(tmp_path / "junk.c3d")
