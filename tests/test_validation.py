"""The shared input checks (humanpred._validation): one rule for trajectories, windows and vectors."""

from __future__ import annotations

import numpy as np
import pytest

from humanpred._validation import (
    as_float_array,
    check_finite,
    check_finite_vector,
    check_positive,
    check_trajectories,
    check_windows,
    nonfinite_problem,
)
from humanpred.errors import InputError


def test_as_float_array_accepts_real_numbers_only():
    np.testing.assert_array_equal(as_float_array("x", [[1, 2], [3, 4]], 2), [[1.0, 2.0], [3.0, 4.0]])
    assert as_float_array("x", np.array([True, False])).dtype == np.float64
    for bad, pattern in [
        (np.array([1 + 2j]), "complex"),
        (np.array(["1.5", "2"]), "not numeric"),  # strings are not read as numbers
        ([1.0, None], "not numeric"),
        ([[1.0, 2.0], [3.0]], "not a numeric array"),  # ragged
        ([1.0, np.nan], r"NaN or inf \(first at index \(1,\)\)"),
    ]:
        with pytest.raises(InputError, match=pattern):
            as_float_array("x", bad)
    with pytest.raises(InputError, match=r"x has shape \(3,\); expected \(N, T, d\)"):
        as_float_array("x", [1.0, 2.0, 3.0], 3, "(N, T, d)")
    np.testing.assert_array_equal(check_finite_vector("goal", [[1, 2, 3]], 3), [1.0, 2.0, 3.0])
    with pytest.raises(InputError, match="goal has 2 values; expected 3"):
        check_finite_vector("goal", [1, 2], 3)
    with pytest.raises(InputError, match=r"goal contains NaN or inf \(first at index \(0, 1\)\); give a finite goal"):
        check_finite_vector("goal", [[0.0, np.nan]], fix="give a finite goal")


def test_one_rule_for_trajectories():
    t = np.zeros((20, 2))
    assert len(check_trajectories([t, t[:5]], min_length=10)) == 2  # short ones kept (callers skip them)
    assert len(check_trajectories(np.zeros((3, 20, 2)))) == 3  # equal-length ones stacked
    for bad, pattern in [
        (t, r"one \(n_frames, d\) array .*wrap a single one in \[ \]"),  # ambiguous: refused
        ([], "none given"),
        ([t[:, 0]], r"trajectory 0 has shape \(20,\); expected \(n_frames, d\)"),
        ([t, np.zeros((20, 3))], r"trajectory 1 has 3 dimensions \(d=3\); trajectory 0 has d=2"),
        ([t, np.full((20, 2), np.inf)], "trajectory 1 contains NaN or inf"),
        ([t[:5]], "shorter than 10 frames"),
        ("abc", "must be a list"),
        ([np.zeros((20, 0))], "d >= 1"),
    ]:
        with pytest.raises(InputError, match=pattern):
            check_trajectories(bad, min_length=10)
    with pytest.raises(InputError, match="expected d=3"):
        check_trajectories([t], dim=3)


def test_windows_and_make_windows_follow_the_rule():
    from humanpred.data.windows import make_windows

    w = check_windows(np.zeros((4, 10, 2)), history=10, dim=2)
    assert w.shape == (4, 10, 2)
    with pytest.raises(InputError, match=r"expected \(N, 10, 2\)"):
        check_windows(np.zeros((4, 9, 2)), history=10, dim=2)
    with pytest.raises(InputError, match=r"one window: w\[None\]"):
        check_windows(np.zeros((10, 2)))
    with pytest.raises(InputError, match="wrap a single one"):
        make_windows(np.zeros((30, 2)), 3, 2)  # a single 2-D array is refused here as in the LSTM
    assert len(make_windows([np.zeros((30, 2))], 3, 2)) == 26


def test_check_finite_shape_and_fix():
    np.testing.assert_array_equal(check_finite("goals", [[1, 2, 3]], shape=(None, 3)), [[1.0, 2.0, 3.0]])
    with pytest.raises(InputError, match=r"goals has shape \(2, 2\); expected \(n, 3\)"):
        check_finite("goals", np.zeros((2, 2)), shape=(None, 3))
    with pytest.raises(InputError, match=r"goals has shape \(3,\); expected \(K, 3\)"):
        check_finite("goals", np.zeros(3), shape=(None, 3), hint="(K, 3)")
    with pytest.raises(InputError, match=r"--goal contains NaN or inf \(first at index \(1,\)\); give numbers"):
        check_finite("--goal", [0.0, np.inf], fix="give numbers")
    with pytest.raises(InputError, match="is complex"):
        check_finite("goal", [1j], shape=(1,))
    assert nonfinite_problem("'data'", np.zeros((2, 2))) is None
    assert nonfinite_problem("'data'", np.array([[0.0, 0.0], [0.0, np.nan]])) == \
        "'data' contains NaN or inf (first at index (1, 1))"


def test_check_positive():
    assert check_positive("fps", 120) == 120.0 and isinstance(check_positive("fps", np.float32(30)), float)
    for bad in (0, -1.0, float("nan"), float("inf"), "abc", None, True):
        with pytest.raises(InputError, match="fps must be a positive number of Hz"):
            check_positive("fps", bad, "Hz")
