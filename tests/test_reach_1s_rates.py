"""benchmarks/reach_1s.py --rate: models at several rates on one window set, every past ending at the same
instant, the predictions interpolated onto the data's frames and scored there against the data's truth."""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def reach(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    monkeypatch.delitem(sys.modules, "reach_1s", raising=False)
    return importlib.import_module("reach_1s")


def test_the_past_at_a_lower_rate_ends_at_the_same_instant(reach):
    fps, rate, T = 120.0, 30.0, 10
    t = np.arange(200) / fps
    clip = np.stack([np.sin(2 * np.pi * 0.7 * t), np.cos(2 * np.pi * 0.3 * t) + t], axis=1)
    assert np.array_equal(reach.past_at_rate(clip, fps, 57, T, fps), clip[48:58])
    past = reach.past_at_rate(clip, fps, 57, T, rate)
    times = 57 / fps - np.arange(T - 1, -1, -1) / rate  # 0.475 s back to 0.175 s: 1/30 s apart
    exact = np.stack([np.sin(2 * np.pi * 0.7 * times), np.cos(2 * np.pi * 0.3 * times) + times], axis=1)
    np.testing.assert_allclose(past, exact, atol=1e-6)
    assert np.array_equal(past[-1], clip[57])


def test_a_rate_that_is_not_a_whole_number_of_steps_and_an_unknown_cap_are_refused(reach):
    from humanpred.errors import InputError

    with pytest.raises(InputError, match="7 Hz is not among"):
        reach.parse_args(["--rate", "60,30", "--max-test-windows", "30=5,7=2"])
    args = reach.parse_args(["--rate", "60,30", "--max-test-windows", "30=5"])
    assert args.caps == {60.0: None, 30.0: 5} and args.horizon.seconds == 1.0


def test_the_rates_table_shows_every_rate_beside_the_paper(quick_run):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import report_tables
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    saved = quick_run[-1]
    head, rows = report_tables.reach_1s_rates(lambda stem: saved)
    assert head[1].startswith("120 Hz") and head[4].startswith("60 Hz") and head[7].startswith("30 Hz")
    ja = next(r for r in rows if r[0] == "ja_trajopt")
    assert ja[-1] == "0.078" and ja[1].startswith(f"{saved['results']['120']['ja_trajopt']['wrist']['mean']:.3f} / ")
    assert rows[-1][-1] == f"{0.078 / 0.087:.2f}" and all(len(r) == len(head) for r in rows)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        mod = importlib.import_module("reach_1s")
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    out = tmp_path_factory.mktemp("rates") / "rates.json"
    argv = ["--data", "synthetic-reaches", "--rate", "120,30", "--horizon", "40", "--max-windows", "40",
            "--gp-iter", "5", "--max-test-windows", "120=2,30=3", "--out", str(out)]
    mod.main(argv)
    more = ["--data", "synthetic-reaches", "--rate", "60", "--horizon", "40", "--max-windows", "40", "--gp-iter", "5",
            "--max-test-windows", "2", "--window-rate", "30", "--update", "--out", str(out)]
    mod.main(more)
    from humanpred.errors import InputError

    with pytest.raises(InputError, match="train_windows"):
        mod.main([*more[:7], "41", *more[8:]])
    return argv, more, json.loads(out.read_text())


def test_every_rate_is_scored_on_the_data_s_frames_with_today_s_keys(quick_run):
    argv, more, saved = quick_run
    assert saved["command"] == " && ".join("python benchmarks/reach_1s.py " + " ".join(a) for a in (argv, more))
    assert saved["horizon_s"] == pytest.approx(40 / 120) and saved["rates"] == [120.0, 30.0, 60.0]
    assert {k: v["steps"] for k, v in saved["info"].items()} == {"120": 40, "30": 10, "60": 20}
    assert [saved["info"][k]["n_windows"] for k in ("120", "30", "60")] == [2, 3, 2]
    for rate, methods in saved["results"].items():
        assert sorted(methods) == sorted(["lin_pred", "vel_pred", "ja_multistep", "ja_trajopt", "gp_trajopt"])
        for name, e in methods.items():
            for joint in ("wrist", "elbow", "shoulder"):
                assert len(e[joint]["per_step_mean"]) == 40, (rate, name)  # the data's frames, at every rate
            assert e["time_s_median"] > 0 and e["predict_time_s_per_window"] > 0
            assert ("trajopt_success_rate" in e) == name.endswith("trajopt")


def test_the_goal_is_met_at_the_data_s_last_frame_at_every_rate(quick_run):
    """gp_trajopt's goal (the true wrist at t0 + horizon) is an equality at its last step: scored on the data's
    frames its wrist error there is ~0 only if the model's last step and the data's last frame are one instant."""
    saved = quick_run[-1]
    for rate, methods in saved["results"].items():
        e = methods["gp_trajopt"]
        assert e["wrist"]["per_step_mean"][-1] < 1e-3, rate
        assert e["wrist"]["per_step_mean"][-1] < 0.2 * max(e["wrist"]["per_step_mean"]), rate
