"""The fuzzing harness in small (hypothesis picks the mutations), what it found, and the viewer's body meeting the
arm of data without a pelvis."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from humanpred.errors import ParseError


# ---- the fuzzing harness, small: hypothesis picks the mutations --------------------------------------
def _fuzz_module():
    import importlib.util

    path = Path(__file__).parents[1] / "benchmarks" / "fuzz.py"
    spec = importlib.util.spec_from_file_location("humanpred_fuzz", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def fuzz_seeds(tmp_path_factory):
    fuzz = _fuzz_module()
    work = tmp_path_factory.mktemp("fuzz")
    return fuzz, work, fuzz.make_seeds(work)


PARSERS = ["asf", "amc", "icl_text", "bvh", "csv", "humoro_hdf5", "c3d", "dataset_npz", "model_npz", "lstm_model_npz",
           "past"]


@pytest.mark.parametrize("parser", PARSERS)
def test_fuzzed_inputs_give_a_result_or_a_humanpred_error(fuzz_seeds, parser):
    import random

    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    fuzz, work, seeds = fuzz_seeds
    if parser not in seeds:
        pytest.skip(f"no seed file for {parser} (shared data or an optional extra missing)")
    seed, fn, kind = seeds[parser]
    data = seed.read_bytes()
    ops = fuzz.TEXT_MUTATIONS if kind == "text" else fuzz.BINARY_MUTATIONS
    target = work / f"{parser}_input{seed.suffix}"

    @settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
    @given(st.integers(0, 2**32 - 1), st.integers(0, len(ops) - 1), st.booleans())
    def check(rng_seed, op, twice):
        rng = random.Random(rng_seed)
        if kind == "npz":
            mutated = fuzz.npz_mutation(data, rng, work)
        else:
            mutated = ops[op](data, rng)
            mutated = ops[(op + 1) % len(ops)](mutated, rng) if twice else mutated
        target.write_bytes(mutated)
        res = fuzz.run_one(fn, target, timeout=30.0)
        assert res["outcome"] in ("ok", "humanpred_error"), res

    check()


def _harness_probe(path: Path) -> None:
    """What a parser may do with an input, picked by the input's text (for the ForkServer test)."""
    import signal
    import time

    what = path.read_text()
    if what == "segv":
        import faulthandler

        faulthandler.disable()
        os.kill(os.getpid(), signal.SIGSEGV)
    elif what == "loop":
        time.sleep(60)
    elif what == "exit":
        os._exit(3)
    elif what == "alloc":
        np.ones(2**31)  # 16 GiB: over the worker's address-space cap
    elif what == "bug":
        raise KeyError("x")
    elif what == "refuse":
        raise ParseError(path, "bad value", 2)


def test_fork_server_reports_each_outcome_and_replaces_a_dead_worker(tmp_path):
    fuzz = _fuzz_module()
    inputs = ["ok", "segv", "ok", "loop", "refuse", "exit", "bug", "alloc", "ok"]
    with fuzz.ForkServer(_harness_probe, timeout=2.0, recycle=100, mem_mb=512) as server:
        outcomes = []
        for i, what in enumerate(inputs):
            (tmp_path / f"{i}.txt").write_text(what)
            outcomes.append(server.run(tmp_path / f"{i}.txt"))
        forks = server.forks
    assert [o["outcome"] for o in outcomes] == ["ok", "crash", "ok", "hang", "humanpred_error", "crash",
                                               "other_exception", "other_exception", "ok"]
    assert outcomes[1]["signal"] == 11 and outcomes[5]["exit_status"] == 3
    assert outcomes[6]["type"] == "KeyError" and outcomes[7]["type"] == "MemoryError"
    assert "line 2: bad value" in outcomes[4]["message"]
    assert forks == 4  # the first worker, then a fresh one after the crash, the hang and the exit


# ---- 19: the body meets the arm of data without a pelvis --------------------------------------------
def test_19_body_placed_from_the_shoulders_without_a_pelvis():
    from humanpred.viewer.placement import body_offset, body_origin_of

    assert body_origin_of({"frame": "reach frame: shoulder-midpoint origin, heading from lshoulder-shoulder"}) == \
        "shoulders"
    assert body_origin_of({"frame": "reach frame: pelvis origin, heading from lhip-rhip"}) == "pelvis"
    import pinocchio as pin

    from humanpred.kinematics.model import default_urdf_path

    model = pin.buildModelFromUrdf(str(default_urdf_path()))
    past = _icl_like_arm(12)
    shift = body_offset("arm", past, "shoulders", model)
    data = model.createData()
    pin.forwardKinematics(model, data, np.zeros(model.nq))
    pin.updateFramePlacements(model, data)
    body_shoulder = data.oMf[model.getFrameId("shoulder")].translation + shift
    np.testing.assert_allclose(body_shoulder, past[0, :3], atol=1e-12)  # the arm starts at the body's shoulder
    assert shift[2] < -0.4  # lowered by the pelvis-to-shoulder height (0.48 m), not left standing on the origin


def _icl_like_arm(n: int) -> np.ndarray:
    """(n, 9) arm states in a shoulder-midpoint reach frame: the shoulder at the origin's right, the arm down."""
    t = np.linspace(0, 1, n)[:, None]
    shoulder = np.array([0.0, -0.19, 0.0]) + 0 * t
    elbow = np.array([0.05, -0.22, -0.29]) + 0 * t
    wrist = elbow + np.hstack([0.28 * np.cos(1.2 * t), 0 * t, -0.28 * np.sin(1.2 * (1 - t))])
    return np.hstack([shoulder, elbow, wrist])


@pytest.mark.browser
def test_19_screenshot_arm_meets_the_body_shoulder(tmp_path):
    """Rendered in headless Chromium: the arm's shoulder (the top of the blue prediction arm) lies as far below
    the body's head top as the body's own shoulder does, not a pelvis-height lower (the old placement)."""
    import matplotlib.colors as mcolors
    import matplotlib.image as mimage

    from humanpred import viewer
    from humanpred.viewer.scene import PREDICTION_COLORS

    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail("chromium not found (apt-get install -y chromium)")
        pytest.skip("chromium not found")
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--no-first-run",
             "--disable-background-networking", "--window-size=800,600", "--virtual-time-budget=5000"]
    states = _icl_like_arm(40)
    color = PREDICTION_COLORS[0]
    gaps = {}
    for origin in ("shoulders", "pelvis"):
        scene = viewer.ViewerScene("arm", 30.0, states[:10], states[10:], [viewer.PredictionTrack(
            "p", states[10:], color=color)], robot="none", body_origin=origin)
        page, png = tmp_path / f"{origin}.html", tmp_path / f"{origin}.png"
        page.write_text(viewer.scene_html(scene, legend=False, animate=False), encoding="utf-8")
        res = subprocess.run([exe, *flags, f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={png}",
                              page.resolve().as_uri()], capture_output=True, timeout=120, cwd=tmp_path)
        assert png.is_file(), res.stderr.decode(errors="replace")[-2000:]
        img = mimage.imread(str(png))[..., :3]
        hsv = mcolors.rgb_to_hsv(img)
        hue = mcolors.rgb_to_hsv(np.array([(color >> 16) & 255, (color >> 8) & 255, color & 255]) / 255.0)[0]
        blue = (np.abs((hsv[..., 0] - hue + 0.5) % 1.0 - 0.5) < 0.03) & (hsv[..., 1] > 0.4)
        grey = (img.max(-1) - img.min(-1) <= 0.03) & (img.max(-1) > 0.5) & (img.max(-1) < 0.93)
        grey[:25] = False  # meshcat's "Open Controls" bar
        assert blue.sum() > 100 and grey.sum() > 2000, origin
        gaps[origin] = int(np.nonzero(blue)[0].min() - np.nonzero(grey)[0].min())  # px from head top to arm top
    # body geometry: head top to shoulder ~0.33 m, head top to pelvis ~0.81 m (ratio ~0.4)
    assert 0 < gaps["shoulders"] < 0.55 * gaps["pelvis"], gaps


# ---- found by benchmarks/fuzz.py --------------------------------------------------------------------
def test_fuzz_found_hdf5_that_makes_libhdf5_loop_is_stopped():
    """tests/data/fuzz_humoro_libhdf5_loop.hdf5: a humoro file with 256 random bytes written into it (fuzz
    input humoro_hdf5_980); h5py's read of its 'description' attribute spun for minutes."""
    from humanpred.data import load_humoro_hdf5

    path = Path(__file__).parent / "data" / "fuzz_humoro_libhdf5_loop.hdf5"
    with pytest.raises(ParseError, match="took more than 2 s and was stopped"):
        load_humoro_hdf5(path, read_timeout_s=2.0)


def test_isolated_reader_reports_a_crash_and_passes_errors_on(tmp_path):
    import signal

    from humanpred.data.loaders.isolated import run_isolated

    def crash(path):
        import faulthandler

        faulthandler.disable()  # no traceback dump from the child
        os.kill(os.getpid(), signal.SIGSEGV)

    def refuse(path):
        raise ParseError(path, "bad value", 3)

    p = tmp_path / "x.h5"
    p.write_bytes(b"")
    with pytest.raises(ParseError, match="crashed reading the file"):
        run_isolated(crash, p, 10.0)
    with pytest.raises(ParseError, match="line 3: bad value"):
        run_isolated(refuse, p, 10.0)
    arrays, meta = run_isolated(lambda path: ({"a": np.arange(3.0)}, {"n": 3}), p, 10.0)
    np.testing.assert_array_equal(arrays["a"], [0, 1, 2])
    assert meta == {"n": 3}


def test_fuzz_found_c3d_files_that_crash_or_hang_ezc3d_are_refused():
    """tests/data/fuzz_c3d_ezc3d_*.c3d: fuzz inputs c3d_102 (the 8-frame seed cut to 520 bytes; ezc3d died by
    SIGSEGV) and c3d_17 (4 random bytes written into it; ezc3d looped for good). Both killed or hung the
    process before ezc3d read in a forked child."""
    pytest.importorskip("ezc3d")
    from humanpred.data import load_c3d

    data = Path(__file__).parent / "data"
    with pytest.raises(ParseError, match="ezc3d crashed reading the file"):
        load_c3d(data / "fuzz_c3d_ezc3d_segfault.c3d")
    with pytest.raises(ParseError, match="took more than 2 s and was stopped"):
        load_c3d(data / "fuzz_c3d_ezc3d_loop.c3d", read_timeout_s=2.0)


@pytest.mark.parametrize("change, match", [
    ({"dim": 0}, "'dim' must be a positive integer"),  # was torch's ValueError: input_size must be > 0
    ({"dim": 10**9}, "has shape"),  # before the net is built: not a 10**9-wide LSTM
    ({"config": [1, 2, 3]}, "'config' is list"),  # was ValueError: dictionary update sequence element
    ({"config": {"hidden_size": 10**6}}, "head.weight has shape"),
    ({"state_keys": "x"}, "'state_keys' must be a list"),
])
def test_fuzz_found_lstm_model_headers_are_refused(fuzz_seeds, tmp_path, change, match):
    from humanpred.errors import ModelFileError

    fuzz, work, seeds = fuzz_seeds
    if "lstm_model_npz" not in seeds:
        pytest.skip("torch is not installed")
    seed, load, _ = seeds["lstm_model_npz"]
    with np.load(seed) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(str(arrays["header"][()]))
    for key, value in change.items():
        header[key] = {**header[key], **value} if isinstance(value, dict) else value
    arrays["header"] = np.array(json.dumps(header))
    np.savez(tmp_path / "m.npz", **arrays)
    with pytest.raises(ModelFileError, match=match):
        load(tmp_path / "m.npz")
