import numpy as np
import pytest

from humanpred.data import make_windows, split_indices, synthetic_dataset, synthetic_splines
from humanpred.errors import InputError


def test_splines_follow_the_paper_recipe():
    trajs = synthetic_splines(20, seed=3, n_values=8)
    assert len(trajs) == 20
    for t in trajs:
        assert t.shape == (7 * 50 + 1, 1)
        knots = t[::50, 0]  # every 50th sample is a drawn value
        assert np.all(np.isin(np.round(knots, 12), [0.0, 0.3, 0.8, 1.0]))
    # seeded: same seed same data, other seed other data
    np.testing.assert_array_equal(synthetic_splines(3, 1)[2], synthetic_splines(3, 1)[2])
    assert not np.array_equal(synthetic_splines(1, 1)[0], synthetic_splines(1, 2)[0])


def test_splines_are_cubic_between_knots():
    t = synthetic_splines(1, seed=0, n_values=6)[0][:, 0]
    seg = t[50:101]
    x = np.arange(51.0)
    coeffs = np.polyfit(x, seg, 3)
    np.testing.assert_allclose(np.polyval(coeffs, x), seg, atol=1e-10)


def test_windows_all_and_random():
    trajs = [np.arange(20.0)[:, None], np.arange(100.0, 112.0)[:, None]]
    w = make_windows(trajs, history=3, horizon=2)
    assert len(w) == (20 - 5 + 1) + (12 - 5 + 1)
    np.testing.assert_array_equal(w.past[0, :, 0], [0, 1, 2])
    np.testing.assert_array_equal(w.future[0, :, 0], [3, 4])
    # each window is contiguous in its own trajectory
    for p, f, i, s in zip(w.past, w.future, w.trajectory, w.start, strict=True):
        np.testing.assert_array_equal(np.concatenate([p, f])[:, 0], trajs[i][s : s + 5, 0])
    r = make_windows(trajs, 3, 2, n_windows=7, seed=1)
    assert len(r) == 7
    r2 = make_windows(trajs, 3, 2, n_windows=7, seed=1)
    np.testing.assert_array_equal(r.start, r2.start)
    assert len(set(zip(r.trajectory.tolist(), r.start.tolist(), strict=True))) == 7  # no duplicates


def test_windows_bad_input():
    with pytest.raises(InputError, match="NaN"):
        make_windows([np.array([[0.0], [np.nan], [1.0], [2.0]])], 2, 1)
    with pytest.raises(InputError, match="shorter"):
        make_windows([np.zeros((4, 2))], 3, 2)
    with pytest.raises(InputError, match="dimensions"):
        make_windows([np.zeros((9, 2)), np.zeros((9, 3))], 3, 2)


def test_split_is_disjoint_and_covers():
    tr, te = split_indices(50, 0.3, seed=4)
    assert len(te) == 15 and len(tr) == 35
    assert set(tr).isdisjoint(te) and set(tr) | set(te) == set(range(50))
    ds = synthetic_dataset(30, seed=2)
    assert set(ds.meta["test_names"]) <= set(ds.names)
