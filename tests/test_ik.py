"""fit_ik: recovers joint angles and segment lengths from FK-generated joint centres."""

from __future__ import annotations

import numpy as np
import pytest

from humanpred.errors import InputError, UnknownNameError
from humanpred.kinematics.ik import IKResult, fit_ik, fit_segment_lengths
from humanpred.kinematics.model import HumanModel
from humanpred.kinematics.tracking import track_frame

FRAMES = ("pelvis", "thorax", "shoulder", "elbow", "wrist")


@pytest.fixture(scope="module")
def model() -> HumanModel:
    return HumanModel.load()


def smooth_trajectory(model: HumanModel, n: int, seed: int, *, trunk: bool = True) -> np.ndarray:
    """A smooth joint trajectory (n, nq) inside the limits, with fixed random segment lengths."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n)[:, None]
    span = np.minimum(model.upper - model.lower, 2.0)
    mid = 0.5 * (model.lower + model.upper)
    mid[:3] = 0.0
    a, b = rng.uniform(-0.2, 0.2, (2, model.nq)) * span
    Q = mid * 0.3 + a * np.sin(2 * np.pi * t + rng.uniform(0, 6, model.nq)) + b * t
    Q[:, :3] *= 0.3
    for name in ("upper_arm_length_r", "forearm_length_r"):
        Q[:, model.joint_index(name)] = rng.uniform(-0.05, 0.05)
    Q[:, model.joint_index("elbow_flexion_r")] = 0.4 + 1.0 * t[:, 0]
    if not trunk:
        for name in ("pelvis_yaw", "torso_flexion", "torso_lateral_bending", "torso_axial_rotation",
                     "clavicle_elevation_r", "clavicle_protraction_r", "pronation_r", "wrist_flexion_r"):
            Q[:, model.joint_index(name)] = 0.0
    return np.clip(Q, model.lower + 1e-3, model.upper - 1e-3)


def targets_of(model: HumanModel, Q: np.ndarray, frames=FRAMES) -> dict[str, np.ndarray]:
    P = model.frame_positions(Q, frames)
    return {f: P[:, k] for k, f in enumerate(frames)}


def test_fit_recovers_positions_lengths_within_limits(model: HumanModel) -> None:
    Q = smooth_trajectory(model, 120, seed=0)
    res = fit_ik(model, targets_of(model, Q))
    assert isinstance(res, IKResult)
    assert res.q.shape == Q.shape and res.success and res.n_failed == 0
    for f in FRAMES:
        assert res.residual_mm[f].shape == (120,)
        assert np.nanmax(res.residual_mm[f]) < 1.0, (f, np.nanmax(res.residual_mm[f]))
    true = model.segment_lengths(Q[0])
    for k in ("upper_arm", "forearm"):
        assert res.segment_lengths[k] == pytest.approx(true[k], abs=1e-9)
    assert np.all(res.q >= model.lower - 1e-12) and np.all(res.q <= model.upper + 1e-12)
    # identifiable joints come back (trunk axial rotation vs pelvis yaw vs clavicle protraction is not)
    for name in ("pelvis_tx", "pelvis_ty", "pelvis_tz", "elbow_flexion_r", "upper_arm_length_r"):
        j = model.joint_index(name)
        np.testing.assert_allclose(res.q[:, j], Q[:, j], atol=2e-3, err_msg=name)
    med = res.median_residual_mm()
    assert set(med) == set(FRAMES) and all(v < 0.2 for v in med.values())
    assert "IK fit: 120 frames" in res.summary()
    assert res.to_json()["n_frames"] == 120


def test_fit_recovers_joint_angles(model: HumanModel) -> None:
    # trunk at rest: every joint that moves a target is identifiable, so q itself comes back
    # (trunk axial rotation and clavicle protraction move the shoulder almost alike: with the default
    # posture weight the split drifts by a few mrad, with a tiny one it comes back tightly, except
    # for pelvis yaw against torso axial rotation at zero flexion, an exact redundancy: only their sum)
    Q = smooth_trajectory(model, 80, seed=3, trunk=False)
    yaw, axial = model.joint_index("pelvis_yaw"), model.joint_index("torso_axial_rotation")
    rest = [j for j in range(model.nq) if j not in (yaw, axial)]
    for weight, atol in ((1e-3, 5e-3), (1e-6, 1e-4)):
        res = fit_ik(model, targets_of(model, Q), posture_weight=weight)
        assert res.success
        msg = f"posture_weight {weight}"
        np.testing.assert_allclose(res.q[:, rest], Q[:, rest], atol=atol, err_msg=msg)
        np.testing.assert_allclose(res.q[:, yaw] + res.q[:, axial], Q[:, yaw] + Q[:, axial], atol=atol)
        assert max(np.nanmax(r) for r in res.residual_mm.values()) < 0.1


def test_arm_only_targets(model: HumanModel) -> None:
    Q = smooth_trajectory(model, 60, seed=4, trunk=False)
    frames = ("shoulder", "elbow", "wrist")
    res = fit_ik(model, targets_of(model, Q, frames))
    assert res.success
    assert "torso_flexion" not in res.free_joints and "pelvis_tx" in res.free_joints
    assert "pronation_r" not in res.free_joints  # does not move the wrist centre
    assert max(np.nanmax(r) for r in res.residual_mm.values()) < 1.0
    j = model.joint_index("elbow_flexion_r")
    np.testing.assert_allclose(res.q[:, j], Q[:, j], atol=1e-3)


def test_nan_frames_and_lengths(model: HumanModel) -> None:
    Q = smooth_trajectory(model, 40, seed=5)
    tg = targets_of(model, Q)
    tg["wrist"][10] = np.nan  # one target missing in one frame
    for f in FRAMES:
        tg[f][20] = np.nan  # a frame with nothing
    res = fit_ik(model, tg)
    assert res.n_failed == 1 and list(res.failed_frames) == [20] and not res.success
    assert np.isnan(res.residual_mm["wrist"][10]) and res.residual_mm["elbow"][10] < 1.0
    assert np.all(np.isfinite(res.q))
    lengths, note = fit_segment_lengths(model, {"shoulder": tg["shoulder"], "elbow": tg["elbow"]})
    assert "forearm length not fitted" in note
    assert lengths[0] == pytest.approx(Q[0, model.joint_index("upper_arm_length_r")], abs=1e-9)


def test_fixed_lengths_from_q0(model: HumanModel) -> None:
    Q = smooth_trajectory(model, 10, seed=6)
    q0 = model.neutral()
    res = fit_ik(model, targets_of(model, Q), fit_lengths=False, q0=q0)
    assert res.segment_lengths == pytest.approx(model.default_segment_lengths())


def test_bad_targets(model: HumanModel) -> None:
    with pytest.raises(UnknownNameError, match="wrist"):
        fit_ik(model, {"wirst": np.zeros((3, 3))})
    with pytest.raises(InputError):
        fit_ik(model, {"wrist": np.zeros((3, 2))})
    with pytest.raises(InputError):
        fit_ik(model, {"wrist": np.zeros((3, 3)), "elbow": np.zeros((4, 3))})
    with pytest.raises(InputError):
        fit_ik(model, {})


def test_track_frame_follows_a_path(model: HumanModel) -> None:
    q0 = model.neutral()
    q0[model.joint_index("elbow_flexion_r")] = 0.5
    w0 = model.frame_position("wrist", q0)
    s = np.linspace(0, 1, 150)[:, None]
    path = w0 + s * np.array([0.35, 0.05, 0.35])
    arm = ["shoulder_flexion_r", "shoulder_abduction_r", "shoulder_rotation_r", "elbow_flexion_r"]
    Q = track_frame(model, "wrist", path, q0, free_joints=arm)
    W = model.frame_positions(Q, ("wrist",))[:, 0]
    assert np.abs(W - path).max() < 1e-3
    assert np.abs(np.diff(Q, axis=0)).max() < 0.05
