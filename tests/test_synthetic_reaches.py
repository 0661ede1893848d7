"""synthetic_reaches: shapes, determinism, goals, consistency of the three representations."""

from __future__ import annotations

import numpy as np
import pytest

from humanpred.data.synthetic.reaches import minimum_jerk, rest_posture, synthetic_reaches
from humanpred.errors import InputError, UnknownNameError
from humanpred.kinematics.model import HumanModel

N = 12


@pytest.fixture(scope="module")
def model() -> HumanModel:
    return HumanModel.load()


@pytest.fixture(scope="module")
def reps() -> dict:
    return {r: synthetic_reaches(N, seed=3, representation=r) for r in ("joint_angles", "wrist", "arm")}


def test_shapes_and_metadata(reps: dict, model: HumanModel) -> None:
    ja, wr, arm = reps["joint_angles"], reps["wrist"], reps["arm"]
    assert len(ja) == len(wr) == len(arm) == N
    assert ja.state_names == model.joint_names and ja.dim == 17
    assert wr.state_names == ["wrist_x", "wrist_y", "wrist_z"]
    assert arm.state_names == [f"{j}_{c}" for j in ("shoulder", "elbow", "wrist") for c in "xyz"]
    for d in reps.values():
        assert d.fps == 120.0 and d.meta["source"] == "synthetic-reaches" and d.meta["seed"] == 3
        assert d.meta["test_actors"] == ["s4", "s5"]
        assert set(d.actors) == {"s1", "s2", "s3", "s4", "s5"}
        assert all(g.shape == (3,) for g in d.goals)
        train, test = d.split_by_actor(d.meta["test_actors"])
        assert len(train) + len(test) == N
    for a, b, c in zip(ja.trajectories, wr.trajectories, arm.trajectories, strict=True):
        assert a.shape[0] == b.shape[0] == c.shape[0]
        # duration (0.8-1.4 s) plus two holds of 0.1-0.25 s at 120 Hz
        assert 0.95 * 120 <= a.shape[0] <= 1.95 * 120
        assert np.all(a >= model.lower - 1e-12) and np.all(a <= model.upper + 1e-12)


def test_deterministic_and_seeded() -> None:
    a = synthetic_reaches(6, seed=11, representation="wrist")
    b = synthetic_reaches(6, seed=11, representation="wrist")
    c = synthetic_reaches(6, seed=12, representation="wrist")
    for x, y in zip(a.trajectories, b.trajectories, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.allclose(a.goals[0], c.goals[0])


def test_goals_are_final_wrist_and_fk_consistent(reps: dict, model: HumanModel) -> None:
    ja, wr, arm = reps["joint_angles"], reps["wrist"], reps["arm"]
    noise = wr.meta["noise_m"]
    for Q, W, A, g in zip(ja.trajectories, wr.trajectories, arm.trajectories, ja.goals, strict=True):
        fk = model.frame_positions(Q, ("wrist",))[:, 0]
        np.testing.assert_allclose(fk[-1], g, atol=1e-12)  # goal = final (noise-free) wrist position
        dev = W - fk
        assert np.abs(dev).max() < 6 * noise and 0.5 * noise < dev.std() < 1.5 * noise
        np.testing.assert_allclose(A[:, 6:9], fk, atol=6 * noise)  # pelvis frame = reach frame here
        fk_arm = model.frame_positions_in_pelvis(Q).reshape(len(Q), 9)
        assert np.abs(A - fk_arm).max() < 6 * noise
    for d in (wr, ja):
        np.testing.assert_allclose(np.array(d.goals), np.array(ja.goals))


def test_reaches_are_reaches(reps: dict, model: HumanModel) -> None:
    ja = reps["joint_angles"]
    assert ja.meta["max_tracking_error_m"] < 2e-3
    for Q, g in zip(ja.trajectories, ja.goals, strict=True):
        W = model.frame_positions(Q, ("wrist",))[:, 0]
        assert 0.25 <= g[0] <= 0.65 and -0.5 <= g[1] <= 0.15 and 0.05 <= g[2] <= 0.65  # in front of the body
        assert np.linalg.norm(W[-1] - W[0]) > 0.2
        v = np.linalg.norm(np.diff(W, axis=0), axis=1) * ja.fps
        assert v[:5].max() < 0.05 and v[-5:].max() < 0.05  # holds at both ends
        assert 0.3 < v.max() < 3.0
        assert np.abs(np.diff(Q, axis=0)).max() < 0.05  # joint angles smooth at 120 Hz


def test_minimum_jerk_and_rest(model: HumanModel) -> None:
    s = minimum_jerk(np.linspace(0, 1, 101))
    assert s[0] == 0 and s[-1] == pytest.approx(1.0) and s[50] == pytest.approx(0.5)
    assert np.all(np.diff(s) >= 0)
    q = rest_posture(model)
    w = model.frame_position("wrist", q)
    assert w[2] < 0.1 and w[1] < -0.15  # hand down at the right side


def test_bad_arguments() -> None:
    with pytest.raises(UnknownNameError):
        synthetic_reaches(2, representation="hand")
    with pytest.raises(InputError):
        synthetic_reaches(0)
    with pytest.raises(InputError):
        synthetic_reaches(2, duration_s=(1.0, 0.5))
