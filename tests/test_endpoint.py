"""humanpred.online.endpoint: the learned endpoint model, its storage, and the endpoint goal likelihood online."""

from __future__ import annotations

import json

import numpy as np
import pytest

from humanpred import predictors
from humanpred.cli.app import main as cli_main
from humanpred.data.sources import open_dataset
from humanpred.dynamics.gp import GPDynamics
from humanpred.errors import InputError
from humanpred.online import EndpointModel, OnlinePredictor, posterior
from humanpred.online.endpoint import ENDPOINT_KEY
from humanpred.online.goals import distractor_goals
from humanpred.online.replay import state_frames
from humanpred.representation import joint_positions

FPS = 120.0
IDENTITY = (np.zeros(3), np.eye(3))


def test_velocity_and_acceleration_are_exact_on_a_quadratic_path():
    t = np.arange(12) / FPS
    p0, v, a = np.array([0.1, -0.2, 0.3]), np.array([1.0, 0.5, -2.0]), np.array([3.0, -4.0, 9.8])
    w = p0 + np.outer(t, v) + 0.5 * np.outer(t * t, a)
    phi = EndpointModel(window=10).features(w, FPS)  # at the newest frame t[-1]
    np.testing.assert_allclose(phi[:3], v + a * t[-1], atol=1e-9)
    np.testing.assert_allclose(phi[3:], a, atol=1e-7)
    batch = EndpointModel(window=10).features(np.stack([w, 2 * w]), FPS)  # (..., n, 3) batches
    np.testing.assert_allclose(batch, np.stack([phi, 2 * phi]), atol=1e-9)


def _tracks(A: np.ndarray, rng: np.random.Generator, n: int = 40, noise: float = 0.0):
    """Random wrist tracks and, as goals, w_q + A^T phi_q at their last frame (+ noise)."""
    tracks, goals = [], []
    m = EndpointModel(window=10)
    for _ in range(n):
        t = np.arange(30) / FPS
        w = rng.normal(size=3) + np.outer(t, rng.normal(size=3)) + 0.5 * np.outer(t * t, 5 * rng.normal(size=3))
        tracks.append(w)
        goals.append(w[-1] + m.features(w, FPS) @ A + noise * rng.normal(size=3))
    return tracks, goals


def test_fit_recovers_a_linear_endpoint_map_and_its_residual_covariance():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(6, 3)) * np.array([0.2] * 3 + [0.01] * 3)[:, None]
    tracks, goals = _tracks(A, rng)
    # Each track's goal is exact only at its last frame, so fit on the frames that end there.
    m = EndpointModel(window=10, ridge=0.0).fit([w[-10:] for w in tracks], goals, FPS)
    np.testing.assert_allclose(m.coef_, A, atol=1e-8)
    assert m.n_samples_ == 40 and m.rms_m_ < 1e-8
    tracks, goals = _tracks(A, rng, n=4000, noise=0.05)
    noisy = EndpointModel(window=10, ridge=0.0).fit([w[-10:] for w in tracks], goals, FPS)
    np.testing.assert_allclose(noisy.cov_, 0.05**2 * np.eye(3), atol=3e-4)
    mu, _ = noisy.predict(tracks[0])
    d = np.stack([goals[0], mu + [0.3, 0, 0]])
    c = noisy.cost(tracks[0], d)
    np.testing.assert_allclose(c, 0.5 * np.einsum("ki,ij,kj->k", d - mu, np.linalg.inv(noisy.cov_), d - mu))
    assert c[0] < c[1]


def test_round_trip_through_json_and_damaged_dicts_are_refused():
    rng = np.random.default_rng(1)
    tracks, goals = _tracks(rng.normal(size=(6, 3)) * 0.01, rng, noise=0.01)
    m = EndpointModel().fit(tracks, goals, FPS)
    back = EndpointModel.from_dict(json.loads(json.dumps(m.to_dict())))
    np.testing.assert_array_equal(back.coef_, m.coef_)
    np.testing.assert_array_equal(back.cost(tracks[3], goals[:4]), m.cost(tracks[3], goals[:4]))
    bad = [{}, {**m.to_dict(), "format_version": 99}, {**m.to_dict(), "coef": [[1.0, 2.0]]},
           {**m.to_dict(), "cov": (-np.eye(3)).tolist()}, {**m.to_dict(), "fps": "fast"}]
    for d in bad:
        with pytest.raises(InputError, match="endpoint"):
            EndpointModel.from_dict(d, "endpoint model")
    with pytest.raises(InputError, match="not fitted"):
        EndpointModel().predict(tracks[0])
    with pytest.raises(InputError, match="window"):
        EndpointModel(window=2)
    with pytest.raises(InputError, match=r"n >= 10"):
        m.features(tracks[0][:5])


@pytest.fixture(scope="module")
def wrist_reaches() -> tuple:
    data = open_dataset("synthetic-reaches", "wrist", n_trajectories=12)
    p = predictors.get("gp_multistep", representation="wrist", max_windows=150, optimize=False)
    p.fit(data.trajectories[:9])
    end = EndpointModel().fit(data.trajectories[:9], data.goals[:9], data.fps)
    return p, end, data


def test_online_endpoint_posterior_is_the_models_formula_and_finds_the_true_goal(wrist_reaches):
    pred, end, data = wrist_reaches
    traj, goal = data.trajectories[10], data.goals[10]
    goals = distractor_goals(goal, 4, np.random.default_rng(3))
    online = OnlinePredictor(pred, goals=goals, fps=data.fps, reach_frame=IDENTITY, threaded=False, goal_every=4,
                             endpoint_model=end)
    assert online.goal_likelihood == "endpoint"
    out = [r for f, t in state_frames("wrist", traj, data.fps) if (r := online.push(f, t)) is not None]
    half = [r for r in out if r.goal_posterior is not None and r.frame >= len(traj) // 2][0]
    # the refresh came from the window of that prediction (goal_every == every)
    expected = posterior(end.cost(half.window, goals), np.zeros(5), np.full(5, 0.2), 1.0)
    np.testing.assert_allclose(half.goal_posterior, expected, rtol=1e-12)
    assert half.map_goal == 0
    both = OnlinePredictor(pred, goals=goals, fps=data.fps, reach_frame=IDENTITY, threaded=False, goal_every=4,
                           endpoint_model=end.to_dict(), goal_likelihood="endpoint+cost", tau=2.0)
    r = [r for f, t in state_frames("wrist", traj, data.fps) if (r := both.push(f, t)) is not None][half.frame // 4]
    v_q = both.goal_costs(r.window, goals)["cost"]
    np.testing.assert_allclose(r.goal_posterior, posterior(end.cost(r.window, goals) + v_q / 2.0, np.zeros(5),
                                                           np.full(5, 0.2), 1.0), rtol=1e-9)


def test_online_likelihood_choice_is_checked(wrist_reaches):
    pred, end, data = wrist_reaches
    goals = np.zeros((2, 3))
    assert OnlinePredictor(pred, goals=goals, fps=data.fps).goal_likelihood == "cost"  # no endpoint model
    with pytest.raises(InputError, match="needs an endpoint model"):
        OnlinePredictor(pred, goals=goals, fps=data.fps, goal_likelihood="endpoint")
    with pytest.raises(InputError, match="goal_likelihood must be one of"):
        OnlinePredictor(pred, goals=goals, fps=data.fps, goal_likelihood="psychic")
    with pytest.raises(InputError, match="fitted at 120 Hz, the dynamics at 60 Hz"):
        OnlinePredictor(pred, goals=goals, fps=60.0, endpoint_model=end)


def test_fit_stores_an_endpoint_model_for_reaching_data_and_stream_uses_it(tmp_path, capsys):
    model = tmp_path / "wrist.npz"
    assert cli_main(["fit", "--data", "synthetic-reaches", "--representation", "wrist", "--max-windows", "150",
                     "--max-iter", "3", "--gp", "exact", "--no-calibrate", "--out", str(model), "--quiet"]) == 0
    assert "endpoint model for goal inference" in capsys.readouterr().out
    stored = GPDynamics.load(model).extra_[ENDPOINT_KEY]
    end = EndpointModel.from_dict(stored)
    data = open_dataset("synthetic-reaches", "wrist")
    ref = EndpointModel().fit([joint_positions("wrist", Q)["wrist"] for Q in data.trajectories], data.goals,
                              data.fps)
    np.testing.assert_allclose(end.coef_, ref.coef_, rtol=1e-10)
    js = tmp_path / "s.json"
    assert cli_main(["stream", "--model", str(model), "--data", "synthetic-reaches", "--trajectory", "50",
                     "--distractors", "4", "--sync-goals", "--json", str(js), "--quiet"]) == 0
    assert "endpoint likelihood" in capsys.readouterr().out
    summary = json.loads(js.read_text())
    assert summary["goal_likelihood"] == "endpoint"
    assert int(np.argmax(summary["last_prediction"]["goal_posterior"])) == 0
