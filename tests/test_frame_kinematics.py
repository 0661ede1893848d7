"""The inner-loop kinematics of the IK: FrameKinematics (positions and free-column Jacobians from live views of
Pinocchio's data) against Pinocchio's own frame Jacobians and finite differences, FrameProblem's solver outputs,
and segment_lengths_from_distances against fit_segment_lengths."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from fdcheck import assert_jacobian

from humanpred.kinematics.frame_problem import FrameProblem
from humanpred.kinematics.ik import choose_free_joints, fit_segment_lengths, segment_lengths_from_distances
from humanpred.kinematics.model import FrameKinematics, HumanModel

FRAMES = ("pelvis", "thorax", "shoulder", "elbow", "wrist")


@pytest.fixture(scope="module")
def model() -> HumanModel:
    return HumanModel.load()


def reference(model: HumanModel, ids: list[int], q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (k, 3) and LOCAL_WORLD_ALIGNED position Jacobians (k, 3, nq), frame by frame from Pinocchio."""
    data = model.model.createData()
    pin.computeJointJacobians(model.model, data, q)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    P = np.array([pin.updateFramePlacement(model.model, data, f).translation for f in ids])
    J = np.array([pin.getFrameJacobian(model.model, data, f, lwa)[:3] for f in ids])
    return P, J


@pytest.mark.parametrize("frames", [FRAMES, ("wrist", "pelvis"), ("elbow",)])
def test_frame_kinematics_is_pinocchio_bit_for_bit(model: HumanModel, frames: tuple[str, ...]) -> None:
    ids = model.frame_ids(frames)
    cols = np.array([0, 1, 2, 3, 5, 8, 9, 10, 11, 13])
    fk_all, fk_cols = model.frame_kinematics(ids), model.frame_kinematics(ids, cols)
    assert isinstance(fk_cols, FrameKinematics) and model.frame_kinematics(ids, cols) is fk_cols  # kept
    rng = np.random.default_rng(4)
    for _ in range(20):
        q = rng.uniform(model.lower, model.upper)
        P_ref, J_ref = reference(model, ids, q)
        P, J = fk_all.positions_and_jacobians(q)
        assert J.shape == (3 * len(ids), model.nq)
        np.testing.assert_array_equal(P, P_ref)
        np.testing.assert_array_equal(J, J_ref.reshape(-1, model.nq))
        P, J = fk_cols.positions_and_jacobians(q)
        np.testing.assert_array_equal(J, J_ref[:, :, cols].reshape(-1, cols.size))
        np.testing.assert_array_equal(fk_cols.positions(q), P_ref)
        # the public methods: the same values, in new arrays
        P2, J2 = model.positions_and_jacobians_at_ids(ids, q)
        np.testing.assert_array_equal(P2, P_ref)
        np.testing.assert_array_equal(J2, J_ref)
        np.testing.assert_array_equal(model.positions_at_ids(ids, q), P_ref)
        np.testing.assert_array_equal(model.positions_and_jacobians(frames, q)[1], J_ref)
    q2 = rng.uniform(model.lower, model.upper)
    P2, J2 = model.positions_and_jacobians_at_ids(ids, q2)
    kept = J2.copy()
    model.positions_and_jacobians_at_ids(ids, q)  # a later call does not overwrite the arrays handed out
    np.testing.assert_array_equal(J2, kept)


def test_frame_kinematics_matches_finite_differences(model: HumanModel) -> None:
    ids = model.frame_ids(FRAMES)
    cols = np.array(choose_free_joints(model, list(FRAMES)))
    fk = model.frame_kinematics(ids, cols)
    rng = np.random.default_rng(5)
    for _ in range(3):
        q = 0.8 * rng.uniform(model.lower, model.upper)

        def flat_positions(x: np.ndarray, q: np.ndarray = q) -> np.ndarray:
            qq = q.copy()
            qq[cols] = x
            return fk.positions(qq).reshape(-1).copy()

        _, J = fk.positions_and_jacobians(q)
        assert_jacobian(flat_positions, q[cols], J.copy(), rtol=1e-6, atol=1e-8)


def test_frame_problem_outputs(model: HumanModel) -> None:
    names = list(FRAMES)
    ids = model.frame_ids(names)
    free = np.array(choose_free_joints(model, names))
    rows = np.flatnonzero([model.joint_types[i] == "revolute" for i in free])
    rng = np.random.default_rng(6)
    q_true = np.clip(0.3 * rng.uniform(model.lower, model.upper), model.lower, model.upper)
    target = model.positions_at_ids(ids, q_true) + rng.normal(0, 0.005, (len(ids), 3))
    mask = np.array([True, True, False, True, True])
    for weights in (np.ones(len(ids)), np.array([1.0, 0.5, 1.0, 2.0, 1.0])):
        prob = FrameProblem(model, ids, weights, free, rows, 1e-3, 0.01)
        q0 = model.neutral()
        prob.set_frame(q0, target, mask, q0, q0)
        x, converged, nfev = prob.solve_lm(q0[free], model.lower[free], model.upper[free], 100)
        assert converged and 1 < nfev <= 100
        q = q0.copy()
        q[free] = x
        np.testing.assert_array_equal(prob.q, q)
        np.testing.assert_allclose(prob.errors_, model.positions_at_ids(ids, q)[mask] - target[mask], atol=1e-15)
        assert np.abs(prob.errors_).max() < 0.02
        assert 0.0 < prob.mu_


def test_segment_lengths_from_distances_is_fit_segment_lengths(model: HumanModel) -> None:
    rng = np.random.default_rng(7)
    P = {f: rng.normal(0, 0.2, (30, 3)) for f in ("shoulder", "elbow", "wrist")}
    P["elbow"][3] = np.nan
    d = {"upper_arm": np.linalg.norm(P["elbow"] - P["shoulder"], axis=1),
         "forearm": np.linalg.norm(P["wrist"] - P["elbow"], axis=1)}
    lengths, note = fit_segment_lengths(model, P)
    lengths2, note2 = segment_lengths_from_distances(model, d)
    np.testing.assert_array_equal(lengths, lengths2)
    assert note == note2 and "clipped" in note  # random points: lengths outside the model's range
    only = {"shoulder": P["shoulder"], "elbow": P["elbow"]}
    (a, note_a), (b, note_b) = (fit_segment_lengths(model, only),
                                segment_lengths_from_distances(model, {"upper_arm": d["upper_arm"]}))
    np.testing.assert_array_equal(a, b)
    assert note_a == note_b and "forearm length not fitted" in note_a


def test_stream_ik_residual_and_calibration(model: HumanModel) -> None:
    from humanpred.online.reach_frame import IK_LANDMARKS, StreamIK

    rng = np.random.default_rng(8)
    ik = StreamIK(model, fps=10.0, calibration_s=1.0)
    ids = model.frame_ids(IK_LANDMARKS)
    q_true = np.clip(0.2 * rng.uniform(model.lower, model.upper), model.lower, model.upper)
    seen = []
    for i in range(6):
        P = model.positions_at_ids(ids, q_true) + rng.normal(0, 0.003, (len(ids), 3))
        if i == 2:
            P[3] = np.nan  # no elbow in this frame
        frame = {f: P[k] for k, f in enumerate(IK_LANDMARKS)}
        seen.append(P)
        q, info = ik.solve(frame)
        assert q is not None
        ok = np.isfinite(P).all(axis=1)
        expected = np.linalg.norm(model.positions_at_ids(ids, q)[ok] - P[ok], axis=1).max()
        assert info["residual_m"] == pytest.approx(expected, abs=1e-15)
        S = np.array(seen)
        lengths, note = fit_segment_lengths(model, {f: S[:, k] for k, f in enumerate(IK_LANDMARKS)})
        np.testing.assert_array_equal(ik.q_ref[model.length_indices], lengths)
        assert ik.note == note and not ik.calibrated
