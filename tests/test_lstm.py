"""LSTMDynamics: learning, rollouts, determinism, save/load, early stopping, bad inputs, missing torch."""

from __future__ import annotations

import importlib
import sys

import numpy as np
import pytest

from humanpred.errors import (
    HumanPredError,
    InputError,
    MissingDependencyError,
    ModelFileError,
    NotFittedError,
    UnknownNameError,
)

torch = pytest.importorskip("torch")
torch.set_num_threads(1)

from humanpred.dynamics.lstm import LSTMDynamics  # noqa: E402

T = 10


def sinusoids(n: int, seed: int, length: int = 80) -> list[np.ndarray]:
    """n trajectories (length, 2): sines of random frequency (rad/frame), phase and amplitude."""
    rng = np.random.default_rng(seed)
    t = np.arange(length)[:, None]
    out = []
    for _ in range(n):
        w, ph, a = rng.uniform(0.25, 0.6, 2), rng.uniform(0, 2 * np.pi, 2), rng.uniform(0.5, 1.5, 2)
        out.append(a * np.sin(w * t + ph))
    return out


def windows_of(trajs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    W = np.concatenate([np.stack([a[i : i + T] for i in range(len(a) - T)]) for a in trajs])
    S = np.concatenate([a[T:] for a in trajs])
    return W, S


SMALL = dict(history=T, hidden_size=16, batch_size=64, lr=1e-2, seed=0)


@pytest.fixture(scope="module")
def fitted() -> LSTMDynamics:
    return LSTMDynamics(epochs=40, patience=50, **SMALL).fit(sinusoids(12, seed=0))


@pytest.mark.slow
def test_learns_sinusoids_better_than_zero_change_and_constant_velocity(fitted: LSTMDynamics) -> None:
    W, S = windows_of(sinusoids(4, seed=1))  # held-out trajectories
    err = np.linalg.norm(fitted.predict_next(W)[0] - S, axis=1).mean()
    zero_change = np.linalg.norm(W[:, -1] - S, axis=1).mean()
    const_vel = np.linalg.norm(2 * W[:, -1] - W[:, -2] - S, axis=1).mean()
    assert err < 0.4 * zero_change
    assert err < const_vel
    h = fitted.history_
    assert h["split"] == "trajectory" and h["n_val_windows"] > 0
    assert len(h["train_loss"]) == len(h["val_loss"]) == h["n_epochs"]
    assert h["val_loss"][h["best_epoch"]] == min(h["val_loss"])
    assert h["time_s"] > 0


@pytest.mark.slow
def test_rollout_shapes_and_consistency(fitted: LSTMDynamics) -> None:
    trajs = sinusoids(3, seed=2)
    past = np.stack([a[:T] for a in trajs])  # (3, T, 2)
    out = fitted.rollout_batch(past, 7)[0]
    assert out.shape == (3, 7, 2) and out.dtype == np.float64 and np.all(np.isfinite(out))
    single = fitted.rollout(trajs[0][:15], 7)[0]  # a longer past: its last T states are used
    assert single.shape == (7, 2)
    np.testing.assert_allclose(fitted.rollout(trajs[0][5:15], 7)[0], single)
    np.testing.assert_allclose(fitted.rollout(past[1], 7)[0], out[1], rtol=1e-6, atol=1e-6)
    # the first step is predict_next; the second is predict_next on the window with it appended (eq. 4)
    np.testing.assert_allclose(out[:, 0], fitted.predict_next(past)[0], rtol=1e-6, atol=1e-6)
    w2 = np.concatenate([past[:, 1:], out[:, :1]], axis=1)
    np.testing.assert_allclose(out[:, 1], fitted.predict_next(w2)[0], rtol=1e-6, atol=1e-6)
    assert fitted.rollout(past[0], 0)[0].shape == (0, 2)
    assert fitted.predict_next(np.empty((0, T, 2)))[0].shape == (0, 2)


def test_same_seed_same_weights_other_seed_differs() -> None:
    data = sinusoids(4, seed=3, length=40)
    kw = dict(SMALL, epochs=3, patience=5)
    a = LSTMDynamics(**kw).fit(data)
    b = LSTMDynamics(**kw).fit(data)
    c = LSTMDynamics(**dict(kw, seed=1)).fit(data)
    sa, sb, sc = a.net_.state_dict(), b.net_.state_dict(), c.net_.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert not all(torch.equal(sa[k], sc[k]) for k in sa)
    assert a.history_["train_loss"] == b.history_["train_loss"]


def test_fit_leaves_global_torch_rng_alone() -> None:
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    LSTMDynamics(**dict(SMALL, epochs=1)).fit(sinusoids(2, seed=4, length=30))
    assert torch.equal(torch.rand(3), expected)


@pytest.mark.parametrize("encoding", ["relative", "absolute"])
def test_save_load_round_trip_is_exact(tmp_path, encoding: str) -> None:
    data = sinusoids(3, seed=5, length=40)
    m = LSTMDynamics(**dict(SMALL, epochs=2, window_encoding=encoding)).fit(data)
    path = m.save(tmp_path / "lstm.npz")
    m2 = LSTMDynamics.load(path)
    assert m2.get_config() == m.get_config()
    assert m2.history_["train_loss"] == m.history_["train_loss"]
    W, _ = windows_of(data)
    np.testing.assert_array_equal(m2.predict_next(W)[0], m.predict_next(W)[0])
    np.testing.assert_array_equal(m2.rollout_batch(W[:5], 12)[0], m.rollout_batch(W[:5], 12)[0])
    # no pickle inside: the archive loads with allow_pickle=False
    with np.load(path, allow_pickle=False) as z:
        assert all(z[k].dtype != object for k in z.files)


def test_early_stopping_on_a_plateau() -> None:
    # a random walk: the next change is unpredictable, so the validation loss stops improving at once
    rng = np.random.default_rng(6)
    walks = [np.cumsum(rng.normal(size=(60, 1)), axis=0) for _ in range(5)]
    m = LSTMDynamics(**dict(SMALL, epochs=200, patience=3)).fit(walks)
    h = m.history_
    assert h["stopped_early"] and h["n_epochs"] < 200
    assert h["n_epochs"] == h["best_epoch"] + 1 + 3
    assert h["val_loss"][h["best_epoch"]] == min(h["val_loss"])


def test_window_split_with_few_trajectories_and_no_validation(capsys) -> None:
    data = sinusoids(2, seed=7, length=40)
    m = LSTMDynamics(**dict(SMALL, epochs=2, verbose=True)).fit(data)
    assert "lstm fit" in capsys.readouterr().err  # the tqdm bar over epochs
    assert m.history_["split"] == "window"
    assert m.history_["n_train_windows"] + m.history_["n_val_windows"] == 60
    m0 = LSTMDynamics(**dict(SMALL, epochs=2, val_fraction=0.0, max_windows=25)).fit(data)
    assert m0.history_["split"] == "none" and m0.history_["val_loss"] == []
    assert m0.history_["n_train_windows"] == 25


@pytest.mark.slow
def test_bad_inputs_raise_clear_errors(fitted: LSTMDynamics, tmp_path) -> None:
    with pytest.raises(NotFittedError, match="call fit"):
        LSTMDynamics().predict_next(np.zeros((1, T, 2)))[0]
    with pytest.raises(NotFittedError):
        LSTMDynamics().rollout(np.zeros((T, 2)), 3)[0]
    with pytest.raises(NotFittedError):
        LSTMDynamics().save(tmp_path / "x.npz")
    m = LSTMDynamics(**dict(SMALL, epochs=1))
    good = sinusoids(1, seed=8, length=30)[0]
    bad_nan = good.copy()
    bad_nan[3, 1] = np.nan
    for trajs, pattern in [
        ([], "non-empty"),
        (good, "list of"),
        ([good[:, 0]], "shape"),
        ([good, good[:, :1]], "1 dimensions"),
        ([bad_nan], "NaN"),
        ([good.copy() * np.inf], "NaN or inf"),
        ([good[:T]], "history \\+ 1"),
        ([[["a", "b"]] * 20], "numeric"),
    ]:
        with pytest.raises(InputError, match=pattern):
            m.fit(trajs)
    with pytest.raises(InputError, match=r"\(N, 10, 2\)"):
        fitted.predict_next(np.zeros((4, T - 1, 2)))[0]
    with pytest.raises(InputError):
        fitted.predict_next(np.zeros((4, T, 3)))[0]
    with pytest.raises(InputError, match="NaN"):
        fitted.predict_next(np.full((1, T, 2), np.nan))[0]
    with pytest.raises(InputError):
        fitted.rollout(np.zeros((T - 1, 2)), 3)[0]
    with pytest.raises(InputError):
        fitted.rollout(np.zeros((T, 2)), -1)[0]
    with pytest.raises(InputError):
        fitted.rollout_batch(np.zeros((T, 2)), 3)[0]
    for kwargs in [
        dict(history=0),
        dict(epochs=0),
        dict(lr=-1.0),
        dict(val_fraction=1.0),
        dict(seed=-1),
        dict(hidden_size=2.5),
        dict(batch_size=True),
    ]:
        with pytest.raises(InputError):
            LSTMDynamics(**kwargs)
    with pytest.raises(UnknownNameError, match="absolute, relative"):
        LSTMDynamics(window_encoding="delta")


@pytest.mark.slow
def test_corrupt_or_newer_file_raises_model_file_error(fitted: LSTMDynamics, tmp_path) -> None:
    import json

    from humanpred._io import atomic_savez

    with pytest.raises(ModelFileError, match="no such file"):
        LSTMDynamics.load(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file")
    with pytest.raises(ModelFileError, match="not a readable"):
        LSTMDynamics.load(junk)
    path = fitted.save(tmp_path / "ok.npz")
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(str(arrays["header"][()]))
    newer = dict(arrays, header=np.array(json.dumps(dict(header, format_version=99))))
    atomic_savez(tmp_path / "newer.npz", newer)
    with pytest.raises(ModelFileError, match="newer"):
        LSTMDynamics.load(tmp_path / "newer.npz")
    other = dict(arrays, header=np.array(json.dumps(dict(header, format="humanpred.gp"))))
    atomic_savez(tmp_path / "other.npz", other)
    with pytest.raises(ModelFileError, match="expected 'humanpred.lstm_dynamics'"):
        LSTMDynamics.load(tmp_path / "other.npz")
    missing = {k: v for k, v in arrays.items() if k != "norm__in_std_"}
    atomic_savez(tmp_path / "incomplete.npz", missing)
    with pytest.raises(ModelFileError, match="incomplete"):
        LSTMDynamics.load(tmp_path / "incomplete.npz")
    wrong = dict(
        arrays, header=np.array(json.dumps(dict(header, config=dict(header["config"], hidden_size=8))))
    )
    atomic_savez(tmp_path / "wrong.npz", wrong)
    with pytest.raises(ModelFileError, match="do not fit"):
        LSTMDynamics.load(tmp_path / "wrong.npz")


def test_import_without_torch_and_clear_error_on_fit(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "torch", None)  # `import torch` now raises ImportError
    monkeypatch.delitem(sys.modules, "humanpred.dynamics.lstm", raising=False)
    lstm = importlib.import_module("humanpred.dynamics.lstm")
    m = lstm.LSTMDynamics(history=T)
    with pytest.raises(MissingDependencyError, match=r'pip install "humanpred\[lstm\]"') as info:
        m.fit(sinusoids(1, seed=9, length=30))
    assert isinstance(info.value, HumanPredError) and isinstance(info.value, ImportError)


def test_lstm_is_a_dynamics_without_variance(fitted: LSTMDynamics) -> None:
    from humanpred.dynamics.base import DifferentiableDynamics, Dynamics

    fresh = LSTMDynamics(history=T)
    assert isinstance(fresh, Dynamics) and not isinstance(fresh, DifferentiableDynamics)
    assert fresh.dim_ is None and not fresh.is_fitted
    mean, var = fitted.predict_next(np.zeros((3, T, 2)))
    assert mean.shape == (3, 2) and var is None
    assert fitted.rollout(np.zeros((T, 2)), 4)[1] is None
    with pytest.raises(TypeError):  # the window encoding has one name
        LSTMDynamics(representation="absolute")
