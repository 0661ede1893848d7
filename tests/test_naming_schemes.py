"""Each skeleton naming scheme on a small file with its names: the landmarks, the body's size, the axes."""

from __future__ import annotations

import argparse
import json
import warnings

import numpy as np
import pytest

from humanpred.data.clip_files import load_clips
from humanpred.data.loaders.bvh import load_bvh, write_example_bvh
from humanpred.data.loaders.landmark_map import MissingLandmarksError, parse_landmarks
from humanpred.data.loaders.names import naming_scheme
from humanpred.data.loaders.naming_options import add_naming_arguments, source_facts, source_facts_lines
from humanpred.data.loaders.text import load_joint_text
from humanpred.data.loaders.units import DetectedUnitWarning
from humanpred.errors import InputError

# CMU example joint -> the name another scheme gives it (copied from each scheme's specification,
# humanpred/data/loaders/names.py cites them)
UNITY = {"Hips": "Hips", "Spine": "Spine", "Spine1": "Chest", "Neck": "Neck", "Head": "Head",
         "RightShoulder": "RightShoulder", "RightArm": "RightUpperArm", "RightForeArm": "RightLowerArm",
         "RightHand": "RightHand", "LeftShoulder": "LeftShoulder", "LeftArm": "LeftUpperArm",
         "LeftForeArm": "LeftLowerArm", "LeftHand": "LeftHand", "RightUpLeg": "RightUpperLeg",
         "RightLeg": "RightLowerLeg", "RightFoot": "RightFoot", "RightToeBase": "RightToes",
         "LeftUpLeg": "LeftUpperLeg", "LeftLeg": "LeftLowerLeg", "LeftFoot": "LeftFoot", "LeftToeBase": "LeftToes"}
UNITY_SUFFIX = {"Hips": "Hips", "Spine": "Spine", "Spine1": "Chest", "Neck": "Neck", "Head": "Head",
                "RightShoulder": "Shoulder_R", "RightArm": "UpperArm_R", "RightForeArm": "LowerArm_R",
                "RightHand": "Hand_R", "LeftShoulder": "Shoulder_L", "LeftArm": "UpperArm_L",
                "LeftForeArm": "LowerArm_L", "LeftHand": "Hand_L", "RightUpLeg": "UpperLeg_R", "RightLeg": "LowerLeg_R",
                "RightFoot": "Foot_R", "RightToeBase": "Toes_R", "LeftUpLeg": "UpperLeg_L", "LeftLeg": "LowerLeg_L",
                "LeftFoot": "Foot_L", "LeftToeBase": "Toes_L"}
XSENS = {"Hips": "Pelvis", "Spine": "L5", "Spine1": "T8", "Neck": "Neck", "Head": "Head",
         "RightShoulder": "RightShoulder", "RightArm": "RightUpperArm", "RightForeArm": "RightForeArm",
         "RightHand": "RightHand", "LeftShoulder": "LeftShoulder", "LeftArm": "LeftUpperArm",
         "LeftForeArm": "LeftForeArm", "LeftHand": "LeftHand", "RightUpLeg": "RightUpperLeg",
         "RightLeg": "RightLowerLeg", "RightFoot": "RightFoot", "RightToeBase": "RightToe",
         "LeftUpLeg": "LeftUpperLeg", "LeftLeg": "LeftLowerLeg", "LeftFoot": "LeftFoot", "LeftToeBase": "LeftToe"}
OPTITRACK = {k: f"Skeleton1_{v}" for k, v in {
    "Hips": "Hip", "Spine": "Ab", "Spine1": "Chest", "Neck": "Neck", "Head": "Head", "RightShoulder": "RShoulder",
    "RightArm": "RUArm", "RightForeArm": "RFArm", "RightHand": "RHand", "LeftShoulder": "LShoulder",
    "LeftArm": "LUArm", "LeftForeArm": "LFArm", "LeftHand": "LHand", "RightUpLeg": "RThigh", "RightLeg": "RShin",
    "RightFoot": "RFoot", "RightToeBase": "RToe", "LeftUpLeg": "LThigh", "LeftLeg": "LShin", "LeftFoot": "LFoot",
    "LeftToeBase": "LToe"}.items()}
BIOVISION = {"Spine1": "Chest", "RightShoulder": "RightCollar", "RightArm": "RightUpArm", "RightForeArm": "RightLowArm",
             "LeftShoulder": "LeftCollar", "LeftArm": "LeftUpArm", "LeftForeArm": "LeftLowArm"}
BIPED = {k: f"Bip01 {v}" for k, v in {
    "Hips": "Pelvis", "Spine": "Spine", "Spine1": "Spine1", "Neck": "Neck", "Head": "Head",
    "RightShoulder": "R Clavicle", "RightArm": "R UpperArm", "RightForeArm": "R Forearm", "RightHand": "R Hand",
    "LeftShoulder": "L Clavicle", "LeftArm": "L UpperArm", "LeftForeArm": "L Forearm", "LeftHand": "L Hand",
    "RightUpLeg": "R Thigh", "RightLeg": "R Calf", "RightFoot": "R Foot", "RightToeBase": "R Toe0",
    "LeftUpLeg": "L Thigh", "LeftLeg": "L Calf", "LeftFoot": "L Foot", "LeftToeBase": "L Toe0"}.items()}
MIXAMO = {k: f"mixamorig:{k}" for k in UNITY}

SKELETON_SCHEMES = [("CMU/Mixamo", {}), ("CMU/Mixamo", MIXAMO), ("Biovision", BIOVISION),
                    ("3ds Max Biped", BIPED), ("Unity humanoid", UNITY), ("Unity humanoid (_R/_L)", UNITY_SUFFIX),
                    ("Xsens MVN", XSENS), ("OptiTrack Motive", OPTITRACK)]


@pytest.mark.parametrize(("scheme", "names"), SKELETON_SCHEMES, ids=[f"{s}-{i}" for i, (s, _) in
                                                                      enumerate(SKELETON_SCHEMES)])
def test_bvh_scheme_gives_the_arm_joint_centres(tmp_path, scheme, names):
    clip = load_bvh(write_example_bvh(tmp_path / "clip.bvh", names=names))
    n = {k: names.get(k, k) for k in UNITY}
    assert clip.provenance["scheme"] == scheme
    # the upper-arm bone is the shoulder joint centre, never the clavicle ("shoulder"/"collar" bones)
    assert clip.landmarks == {"pelvis": n["Hips"], "thorax": n["Neck"], "shoulder": n["RightArm"],
                              "elbow": n["RightForeArm"], "wrist": n["RightHand"], "lshoulder": n["LeftArm"],
                              "rhip": n["RightUpLeg"], "lhip": n["LeftUpLeg"]}
    upper = np.linalg.norm(clip.landmark("elbow") - clip.landmark("shoulder"), axis=1)
    fore = np.linalg.norm(clip.landmark("wrist") - clip.landmark("elbow"), axis=1)
    np.testing.assert_allclose(upper, 0.3, atol=1e-6)
    np.testing.assert_allclose(fore, 0.26, atol=1e-6)


def test_unity_humanoid_bvh_at_30_hz_has_a_persons_size_and_stands_up(tmp_path):
    clip = load_bvh(write_example_bvh(tmp_path / "unity.bvh", names=UNITY_SUFFIX, fps=30.0, n_frames=40))
    assert clip.fps == pytest.approx(30.0, rel=1e-6)
    assert clip.provenance["unit"].startswith("centimetres")
    first = clip.positions[0]
    height = first[clip.joint_names.index("Head"), 2] - first[clip.joint_names.index("Toes_R"), 2]
    assert height == pytest.approx(1.46, abs=1e-6)  # toes (0.03 m) to head (1.49 m), metres
    assert clip.landmark("thorax")[0, 2] > clip.landmark("pelvis")[0, 2]  # z up
    left = clip.landmark("lshoulder")[0] - clip.landmark("shoulder")[0]
    assert left[1] > 0.3 and abs(left[0]) < 1e-9  # y left


@pytest.mark.parametrize("file_axes", [np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]]),  # Z up
                                       np.diag([-1.0, 1, 1]),  # mirrored (left-handed) Y up
                                       np.array([[1.0, 0, 0], [0, 0, 1], [0, 1, 0]])])  # mirrored Z up
def test_up_axis_and_handedness_detected_from_the_rest_pose(tmp_path, file_axes):
    ref = load_bvh(write_example_bvh(tmp_path / "ref.bvh"))
    clip = load_bvh(write_example_bvh(tmp_path / "other.bvh", file_axes=file_axes))
    np.testing.assert_allclose(clip.positions, ref.positions, atol=1e-9)
    assert ("left-handed" in clip.provenance["axes"]) == (np.linalg.det(file_axes) < 0)
    z_up = load_clips(tmp_path / "other.bvh", up="z")[0]  # given: the file's axes kept as the world's
    assert "axes=z_up" in z_up.provenance["axes"]


# ---- Kinect text files: the person faces the sensor ----------------------------------------------------
BODY = {  # world: x forward, y left, z up, metres
    "pelvis": (0, 0, 1.0), "mid": (0, 0, 1.2), "spine_shoulder": (0, 0, 1.45), "neck": (0, 0, 1.52),
    "head": (0, 0, 1.65), "rshoulder": (0, -0.18, 1.42), "relbow": (0, -0.18, 1.12), "rwrist": (0, -0.18, 0.86),
    "lshoulder": (0, 0.18, 1.42), "lelbow": (0, 0.18, 1.12), "lwrist": (0, 0.18, 0.86),
    "rhip": (0, -0.09, 0.95), "lhip": (0, 0.09, 0.95), "rknee": (0, -0.09, 0.5), "rankle": (0, -0.09, 0.08),
    "rfoot": (0.12, -0.09, 0.03),
}
KINECT_V2 = {"pelvis": "SpineBase", "mid": "SpineMid", "spine_shoulder": "SpineShoulder", "neck": "Neck",
             "head": "Head", "rshoulder": "ShoulderRight", "relbow": "ElbowRight", "rwrist": "WristRight",
             "lshoulder": "ShoulderLeft", "lelbow": "ElbowLeft", "lwrist": "WristLeft", "rhip": "HipRight",
             "lhip": "HipLeft", "rknee": "KneeRight", "rankle": "AnkleRight", "rfoot": "FootRight"}
AZURE = {"pelvis": "PELVIS", "mid": "SPINE_NAVEL", "spine_shoulder": "SPINE_CHEST", "neck": "NECK", "head": "HEAD",
         "rshoulder": "SHOULDER_RIGHT", "relbow": "ELBOW_RIGHT", "rwrist": "WRIST_RIGHT",
         "lshoulder": "SHOULDER_LEFT", "lelbow": "ELBOW_LEFT", "lwrist": "WRIST_LEFT", "rhip": "HIP_RIGHT",
         "lhip": "HIP_LEFT", "rknee": "KNEE_RIGHT", "rankle": "ANKLE_RIGHT", "rfoot": "FOOT_RIGHT"}
# world -> camera of a sensor 2 m in front of the person: Kinect v2 camera space is x to the sensor's left, y up,
# z away from it; Azure Kinect's depth camera x right, y down, z away (millimetres)
V2_CAMERA = np.array([[0.0, -1, 0], [0, 0, 1], [-1, 0, 0]])
AZURE_CAMERA = np.array([[0.0, 1, 0], [0, 0, -1], [-1, 0, 0]])


def _kinect_csv(path, names, camera, scale, n_frames=20):
    cols = [f"{names[k]}_{a}" for k in BODY for a in "xyz"]
    rows = []
    for f in range(n_frames):
        vals = []
        for k, p in BODY.items():
            p = np.array(p, dtype=float) + (np.array([0.002 * f, 0, 0]) if k == "rwrist" else 0.0)
            vals += list((camera @ p + np.array([0, 0, 2.0])) / scale)
        rows.append(",".join(f"{v:.6f}" for v in vals))
    path.write_text(",".join(cols) + "\n" + "\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize(("names", "camera", "scale", "scheme", "unit"),
                         [(KINECT_V2, V2_CAMERA, 1.0, "Kinect v2", "metres"),
                          (AZURE, AZURE_CAMERA, 0.001, "Azure Kinect", "millimetres")])
def test_kinect_csv_landmarks_units_and_axes(tmp_path, names, camera, scale, scheme, unit):
    clip = load_joint_text(_kinect_csv(tmp_path / "k.csv", names, camera, scale), fps=30.0)
    assert clip.provenance["scheme"] == scheme and clip.provenance["unit"].startswith(unit)
    assert clip.landmarks["shoulder"] == names["rshoulder"] and clip.landmarks["wrist"] == names["rwrist"]
    thorax = names["spine_shoulder"] if scheme == "Kinect v2" else names["neck"]  # the base of the neck
    assert clip.landmarks["pelvis"] == names["pelvis"] and clip.landmarks["thorax"] == thorax
    upper = np.linalg.norm(clip.landmark("elbow") - clip.landmark("shoulder"), axis=1)
    np.testing.assert_allclose(upper, 0.3, atol=1e-5)
    head = clip.joint(names["head"])[0] - clip.landmark("pelvis")[0]
    np.testing.assert_allclose(head, [0, 0, 0.65], atol=1e-5)  # up is z
    left = clip.landmark("lshoulder")[0] - clip.landmark("shoulder")[0]
    np.testing.assert_allclose(left, [0, 0.36, 0], atol=1e-5)  # the person's left is y
    toe = clip.joint(names["rfoot"])[0] - clip.joint(names["rankle"])[0]
    assert toe[0] > 0.1  # forward is x: a right-handed camera stays right-handed


# ---- a user's name map ------------------------------------------------------------------------------------
ODD = {k: f"{k.lower()}_jnt" for k in UNITY}  # a rig no scheme knows: rightarm_jnt, rightforearm_jnt, ...


def test_missing_landmarks_say_what_was_found_and_how_to_name_them(tmp_path):
    from humanpred.data.mocap import build_dataset

    path = write_example_bvh(tmp_path / "odd.bvh", names=ODD)
    clips = load_clips(path)
    assert clips[0].provenance["scheme"] == "generic"
    with pytest.raises(MissingLandmarksError) as err:
        build_dataset(clips, "arm", reaches=False)
    text = str(err.value)
    assert "no landmark(s) shoulder, elbow, wrist" in text and "rightforearm_jnt" in text  # names found
    assert "'arm' representation needs: shoulder, elbow, wrist" in text
    assert "--landmarks shoulder=rightarm_jnt,elbow=rightforearm_jnt,wrist=righthand_jnt" in text  # the fix
    fix = text.split("--landmarks ")[1].split(" ")[0]
    ds = build_dataset(load_clips(path, landmarks=fix), "arm", reaches=False)
    assert len(ds.trajectories) == 1 and ds.trajectories[0].shape[1] == 9


def test_landmark_map_spellings(tmp_path):
    want = {"wrist": "r_hand_jnt", "elbow": "r_forearm_jnt"}
    assert parse_landmarks("wrist=r_hand_jnt, elbow=r_forearm_jnt") == want
    (tmp_path / "map.json").write_text(json.dumps(want))
    (tmp_path / "map.txt").write_text("# my rig\nwrist r_hand_jnt\nelbow = r_forearm_jnt\n")
    assert parse_landmarks(tmp_path / "map.json") == want and parse_landmarks(str(tmp_path / "map.txt")) == want
    with pytest.raises(InputError, match="unknown landmark 'hand'.*wrist"):
        parse_landmarks("hand=r_hand_jnt")
    with pytest.raises(InputError, match="not a file, and not landmark=NAME"):
        parse_landmarks(str(tmp_path / "absent.txt"))
    clip = load_bvh(write_example_bvh(tmp_path / "cmu.bvh"), landmarks={"wrist": "righthand_end"})
    assert clip.landmarks["wrist"] == "RightHand_end"  # matched ignoring case and separators
    with pytest.raises(InputError, match="no joint 'RHand'.*closest: RightHand"):
        load_bvh(tmp_path / "cmu.bvh", landmarks="wrist=RHand")
    p = argparse.ArgumentParser()
    add_naming_arguments(p)
    assert p.parse_args(["--landmarks", "wrist=X", "--up", "z"]).up == "z"
    with pytest.raises(SystemExit):
        p.parse_args(["--landmarks", "palm=X"])


def test_generic_names_still_guessed():
    assert naming_scheme(["RShoulder", "RElbow", "RWrist", "Neck", "MidHip"]) == (
        "generic", {"shoulder": "RShoulder", "elbow": "RElbow", "wrist": "RWrist", "thorax": "Neck",
                    "pelvis": "MidHip"})


# ---- the unit, once per source ---------------------------------------------------------------------------
def test_detected_unit_is_reported_once_per_source_naming_the_option(tmp_path):
    for k in range(3):
        write_example_bvh(tmp_path / f"clip{k}.bvh", metres_per_unit=0.0254 / 0.45, n_frames=30)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        clips = load_clips(tmp_path)
    units = [w for w in caught if issubclass(w.category, DetectedUnitWarning)]
    assert len(clips) == 3 and len(units) == 1, [str(w.message) for w in caught]
    text = str(units[0].message)
    assert text.startswith(f"{tmp_path} (3 file(s)): units taken as CMU ASF units") and "--units" in text
    facts = source_facts(clips)
    assert facts["scheme"] == {"CMU/Mixamo": 3} and facts["fps"] == {"120 Hz": 3}
    lines = source_facts_lines(facts)
    assert lines[0] == "naming scheme: CMU/Mixamo" and any(ln.startswith("unit: CMU ASF units") for ln in lines)
