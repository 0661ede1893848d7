"""HumanModel: Pinocchio FK against yourdfpy, Jacobians against finite differences, structure checks,
and the URDF shipping inside a built wheel."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fdcheck import assert_jacobian

from humanpred.errors import HumanPredError, InputError, ModelFileError, ModelStructureError, UnknownNameError
from humanpred.kinematics.model import REQUIRED_FRAMES, HumanModel, default_urdf_path

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def model() -> HumanModel:
    return HumanModel.load()


def random_q(model: HumanModel, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(model.lower, model.upper)


def test_structure(model: HumanModel) -> None:
    assert model.nq == 17
    assert model.joint_types.count("revolute") == 12 and model.joint_types.count("prismatic") == 5
    assert len(model.joint_names) == 17 and model.lower.shape == model.upper.shape == (17,)
    assert np.all(model.lower < model.upper)
    for f in (*REQUIRED_FRAMES, "torso", "head", "hand"):
        assert f in model.frame_names
    assert model.urdf_path == default_urdf_path()
    assert model.joint_index("elbow_flexion_r") == model.joint_names.index("elbow_flexion_r")
    q = model.neutral()
    assert np.all(q == 0) and np.all(model.lower <= q) and np.all(q <= model.upper)


def test_neutral_is_standing_arm_down(model: HumanModel) -> None:
    q = model.neutral()
    p = {f: model.frame_position(f, q) for f in ("pelvis", "thorax", "shoulder", "elbow", "wrist", "head")}
    np.testing.assert_allclose(p["pelvis"], 0.0, atol=1e-12)
    assert p["head"][2] > p["thorax"][2] > p["elbow"][2] > p["wrist"][2]
    assert p["shoulder"][1] < -0.1  # right arm on the -y side
    np.testing.assert_allclose(p["elbow"][:2], p["shoulder"][:2], atol=1e-12)  # hanging straight down
    lengths = model.default_segment_lengths()
    np.testing.assert_allclose([lengths["upper_arm"], lengths["forearm"]], [0.186 * 1.75, 0.146 * 1.75])


def test_fk_matches_yourdfpy(model: HumanModel) -> None:
    yourdfpy = pytest.importorskip("yourdfpy")
    urdf = yourdfpy.URDF.load(str(model.urdf_path), load_meshes=False, build_collision_scene_graph=False)
    rng = np.random.default_rng(0)
    frames = ("pelvis", "thorax", "shoulder", "elbow", "wrist", "hand", "head")
    for _ in range(20):
        q = random_q(model, rng)
        urdf.update_cfg(dict(zip(model.joint_names, q, strict=True)))
        for f in frames:
            T = urdf.get_transform(frame_to=f, frame_from=urdf.base_link)
            np.testing.assert_allclose(model.frame_position(f, q), T[:3, 3], atol=1e-9, err_msg=f)
            np.testing.assert_allclose(model.frame_placement(f, q), T, atol=1e-9, err_msg=f)


@pytest.mark.parametrize("frame", ["pelvis", "thorax", "shoulder", "elbow", "wrist", "hand_tip"])
def test_frame_jacobian_matches_finite_differences(model: HumanModel, frame: str) -> None:
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = 0.8 * random_q(model, rng)
        J = model.frame_jacobian(frame, q)
        assert J.shape == (3, model.nq)
        assert_jacobian(lambda x, f=frame: model.frame_position(f, x), q, J, rtol=1e-6, atol=1e-8)
        P, Js = model.positions_and_jacobians([frame, "wrist"], q)
        np.testing.assert_allclose(Js[0], J, atol=1e-12)
        np.testing.assert_allclose(P[0], model.frame_position(frame, q), atol=1e-12)


def test_batch_fk_and_pelvis_coordinates(model: HumanModel) -> None:
    rng = np.random.default_rng(2)
    Q = np.array([random_q(model, rng) for _ in range(5)])
    P = model.frame_positions(Q)
    assert P.shape == (5, 3, 3)
    for i, q in enumerate(Q):
        for k, f in enumerate(("shoulder", "elbow", "wrist")):
            np.testing.assert_allclose(P[i, k], model.frame_position(f, q), atol=1e-12)
    Pp = model.frame_positions_in_pelvis(Q, ("wrist", "pelvis"))
    np.testing.assert_allclose(Pp[:, 1], 0.0, atol=1e-12)
    for i, q in enumerate(Q):
        T = model.frame_placement("pelvis", q)
        np.testing.assert_allclose(T[:3, :3] @ Pp[i, 0] + T[:3, 3], model.frame_position("wrist", q), atol=1e-12)
    # pelvis coordinates do not change when the whole body moves and turns
    Q2 = Q.copy()
    Q2[:, model.joint_index("pelvis_tx")] += 0.3
    Q2[:, model.joint_index("pelvis_yaw")] = np.clip(Q2[:, model.joint_index("pelvis_yaw")] + 0.5, -3.0, 3.0)
    np.testing.assert_allclose(model.frame_positions_in_pelvis(Q2), model.frame_positions_in_pelvis(Q), atol=1e-12)


def test_segment_length_joints(model: HumanModel) -> None:
    q = model.neutral()
    q[model.joint_index("upper_arm_length_r")] = 0.03
    q[model.joint_index("forearm_length_r")] = -0.02
    s, e, w = (model.frame_position(f, q) for f in ("shoulder", "elbow", "wrist"))
    d = model.default_segment_lengths()
    assert np.linalg.norm(e - s) == pytest.approx(d["upper_arm"] + 0.03)
    assert np.linalg.norm(w - e) == pytest.approx(d["forearm"] - 0.02)
    assert model.segment_lengths(q)["upper_arm"] == pytest.approx(d["upper_arm"] + 0.03)


def test_bad_inputs(model: HumanModel) -> None:
    with pytest.raises(UnknownNameError, match="wrist"):
        model.frame_position("wirst", model.neutral())
    with pytest.raises(UnknownNameError):
        model.joint_index("knee")
    with pytest.raises(InputError):
        model.frame_position("wrist", np.zeros(16))
    q = model.neutral()
    q[3] = np.nan
    with pytest.raises(InputError):
        model.frame_jacobian("wrist", q)
    with pytest.raises(InputError):
        model.frame_positions(np.zeros((4, 16)))


def test_wrong_urdf_raises_structure_error(tmp_path: Path) -> None:
    text = default_urdf_path().read_text()
    missing_frame = tmp_path / "no_thorax.urdf"
    missing_frame.write_text(text.replace('"thorax"', '"chest"'))
    with pytest.raises(ModelStructureError, match="thorax"):
        HumanModel.load(missing_frame)
    fewer = tmp_path / "fewer.urdf"
    start = text.index('<joint name="wrist_flexion_r"')
    stop = text.index("</joint>", start) + len("</joint>")
    fixed = text[start:stop].replace('type="revolute"', 'type="fixed"')
    fewer.write_text(text[:start] + fixed + text[stop:])
    with pytest.raises(ModelStructureError, match="16 DOF"):
        HumanModel.load(fewer)


def test_malformed_or_missing_urdf(tmp_path: Path) -> None:
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot")
    with pytest.raises(HumanPredError, match="bad.urdf"):
        HumanModel.load(bad)
    with pytest.raises(ModelFileError):
        HumanModel.load(tmp_path / "nope.urdf")


@pytest.mark.slow
def test_urdf_ships_in_wheel(tmp_path: Path) -> None:
    # build from a copy, so that the build does not write build/ or *.egg-info into the checkout
    src = tmp_path / "src"
    shutil.copytree(ROOT / "humanpred", src / "humanpred", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "models", src / "models", ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        if (ROOT / name).exists():
            shutil.copy(ROOT / name, src / name)
    out = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(tmp_path),
         str(src)],
        capture_output=True, text=True, timeout=300,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    wheels = list(tmp_path.glob("humanpred-*.whl"))
    assert wheels, "no wheel built"
    names = zipfile.ZipFile(wheels[0]).namelist()
    assert "humanpred/models/upper_body.urdf" in names
    assert "humanpred/models/README.md" in names
    assert not any(n.startswith("models/") for n in names), "models/ must install as humanpred.models only"
    # the installed package loads the one copy's bytes (models/upper_body.urdf at the repository root)
    target = tmp_path / "site"
    zipfile.ZipFile(wheels[0]).extractall(target)
    probe = ("import humanpred.kinematics as k; m = k.HumanModel.load(); "
             "print(k.default_urdf_path()); print(m.nq)")
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120,
                         cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(target)})
    assert run.returncode == 0, run.stderr[-2000:]
    installed, nq = run.stdout.split()
    assert Path(installed).resolve().is_relative_to(target.resolve()), installed
    assert Path(installed).read_bytes() == (ROOT / "models" / "upper_body.urdf").read_bytes()
    assert int(nq) == 17
    assert not list((ROOT / "humanpred").rglob("*.urdf")), "a second copy of the model under humanpred/"
