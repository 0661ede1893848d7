"""Reach segmentation: all 29 HDM05 grabHighR clips, synthetic profiles, and the plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from humanpred.data import Reach, load_clips, segment_reaches
from humanpred.errors import InputError


@pytest.fixture(scope="module")
def hdm05_clips(hdm05_dir: Path):
    return load_clips(hdm05_dir)


@pytest.mark.slow
def test_finds_a_reach_in_every_grabhighr_clip(hdm05_clips):
    assert len(hdm05_clips) == 29
    for clip in hdm05_clips:
        reaches = segment_reaches(clip)
        assert reaches, clip.name
        r = reaches[0]
        assert isinstance(r, Reach)
        assert 0 <= r.start <= r.peak < r.end < clip.n_frames, (clip.name, r)
        assert 1.5 < r.goal[2] < 1.8, (clip.name, r.goal)  # README: about 1.60-1.73 m
        assert 0.3 < (r.end - r.start) / clip.fps < 1.5, (clip.name, r)
        assert r.peak_speed > 1.0
        np.testing.assert_array_equal(r.goal, clip.landmark("wrist")[r.end])


def _min_jerk(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    s = np.linspace(0, 1, n)[:, None]
    return a + (b - a) * (10 * s**3 - 15 * s**4 + 6 * s**5)


def test_synthetic_reach_onset_end_and_goal():
    fps = 100.0
    a, b = np.zeros(3), np.array([0.4, 0.1, 0.3])
    wrist = np.concatenate([np.tile(a, (50, 1)), _min_jerk(80, a, b), np.tile(b, (60, 1))])
    (r,) = segment_reaches(wrist, fps)
    assert 50 <= r.start <= 65 and 115 <= r.end <= 135 and r.plateau  # onset at 0.25 m/s
    np.testing.assert_allclose(r.goal, b, atol=0.01)


def test_clip_starting_in_motion_has_onset_zero_and_unfinished_move_is_dropped():
    fps = 100.0
    a, b = np.zeros(3), np.array([0.5, 0.0, 0.0])
    move = _min_jerk(80, a, b)
    wrist = np.concatenate([move[30:], np.tile(b, (40, 1)), move[:40] + b])  # ends while moving
    reaches = segment_reaches(wrist, fps)
    assert len(reaches) == 1 and reaches[0].start == 0


def test_bad_input():
    with pytest.raises(InputError, match="fps"):
        segment_reaches(np.zeros((10, 3)))
    w = np.zeros((10, 3))
    w[3] = np.nan
    with pytest.raises(InputError, match="NaN"):
        segment_reaches(w, 100.0)
    assert segment_reaches(np.zeros((50, 3)), 100.0) == []


@pytest.mark.slow
def test_plot_reach(hdm05_clips, tmp_path: Path):
    from humanpred.plots.data import plot_reach

    clip = hdm05_clips[0]
    out = plot_reach(clip, segment_reaches(clip)[0], tmp_path / "reach.png")
    assert out.stat().st_size > 5000
