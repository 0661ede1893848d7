"""The representation registry: one frozen description per state space, and the helpers that read it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from humanpred import representation as rp
from humanpred.errors import InputError, UnknownNameError


def test_registry_is_the_one_list_of_names():
    from humanpred.data.dataset import REPRESENTATIONS
    from humanpred.data.mocap import MOCAP_REPRESENTATIONS

    assert rp.REPRESENTATION_NAMES == REPRESENTATIONS == ("state", "wrist", "arm", "joint_angles")
    assert MOCAP_REPRESENTATIONS == ("wrist", "arm", "joint_angles")
    assert {name: r.dim for name, r in rp.REGISTRY.items()} == {"state": None, "wrist": 3, "arm": 9, "joint_angles": 17}
    for name, rep in rp.REGISTRY.items():
        assert rep.name == name and rp.get_representation(name) is rep
        if rep.state_names is not None:
            assert len(rep.state_names) == rep.dim
    with pytest.raises(dataclasses.FrozenInstanceError):
        rp.REGISTRY["arm"].dim = 3  # type: ignore[misc]
    with pytest.raises(TypeError):
        rp.REGISTRY["arm"].joint_slices["wrist"] = slice(0, 3)  # type: ignore[index]
    with pytest.raises(UnknownNameError, match="valid names: state, wrist, arm, joint_angles"):
        rp.get_representation("elbow")
    with pytest.raises(UnknownNameError):
        rp.check_representation(None)  # type: ignore[arg-type]


def test_joint_angles_dim_is_the_models_nq():
    from humanpred.kinematics.model import ARM_FRAMES, EXPECTED_NQ

    assert rp.JOINT_ANGLES_DIM == EXPECTED_NQ and rp.ARM_JOINTS == ARM_FRAMES


def test_slices_goals_and_positions():
    arm = rp.get_representation("arm")
    assert arm.state_names[:4] == ("shoulder_x", "shoulder_y", "shoulder_z", "elbow_x")
    assert arm.upper_arm_slices == (slice(0, 3), slice(3, 6))
    assert rp.get_representation("wrist").upper_arm_slices is None
    assert rp.goal_slice("state", 4) == slice(0, 4) and rp.goal_slice("wrist", 3) == slice(0, 3)
    assert rp.goal_slice("arm", 9) == slice(6, 9) and rp.goal_slice("joint_angles", 17) is None
    states = np.arange(2 * 5 * 9, dtype=float).reshape(2, 5, 9)
    pos = rp.joint_positions("arm", states)
    assert list(pos) == ["shoulder", "elbow", "wrist"]
    np.testing.assert_array_equal(pos["elbow"], states[..., 3:6])
    np.testing.assert_array_equal(rp.goal_of("arm", states[0, -1]), states[0, -1, 6:9])
    np.testing.assert_array_equal(rp.goal_of("state", states[0]), states[0])
    assert rp.joint_names("wrist") == ("wrist",) and rp.joint_names("joint_angles") == rp.ARM_JOINTS
    with pytest.raises(InputError, match="arm states need 9 columns"):
        rp.joint_positions("arm", np.zeros((4, 3)))
    with pytest.raises(InputError, match="wrist states need 3 columns"):
        rp.get_representation("wrist").check_dim(9)


def test_joint_angle_positions_go_through_fk():
    model = rp.default_model()
    rng = np.random.default_rng(0)
    Q = model.clip_to_limits(rng.normal(scale=0.3, size=(3, model.nq)))
    pos = rp.joint_positions("joint_angles", Q)
    for k, q in enumerate(Q):
        for j in rp.ARM_JOINTS:
            np.testing.assert_allclose(pos[j][k], model.frame_position(j, q), atol=1e-12)
    np.testing.assert_allclose(rp.goal_of("joint_angles", Q[1]), model.frame_position("wrist", Q[1]), atol=1e-12)
    with pytest.raises(InputError, match="need 17 columns"):
        rp.goal_of("joint_angles", np.zeros(5))


def test_trajopt_frame_coords_agree_with_the_registry():
    from humanpred.trajopt.terms import frame_coords

    for name, rep in rp.REGISTRY.items():
        assert frame_coords(name) == dict(rep.joint_slices)
