"""Bad input found by fuzzing and by real files of other sources, one test a case: each must give a
HumanPredError that says what to do (not a traceback, silent garbage or a destroyed input). Outputs: a command
never changes a file it names as an input, and checks every output before any work.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from humanpred.cli.app import main
from humanpred.data import Dataset, load_bvh, load_clips
from humanpred.errors import InputError, ModelFileError, ParseError


def _run(capsys, *argv: str) -> tuple[int, str]:
    rc = main(list(argv))
    cap = capsys.readouterr()
    return rc, cap.out + cap.err


def _refused(capsys, *argv: str, match: str) -> str:
    rc, text = _run(capsys, *argv)
    assert rc == 2, text
    assert f"humanpred {argv[0]}: error:" in text
    assert match in text, text
    return text


@pytest.fixture(scope="module")
def model(tmp_path_factory) -> Path:
    """A small GP dynamics model of the paper's 1-D data (T = 10, d = 1)."""
    path = tmp_path_factory.mktemp("model") / "model.npz"
    assert main(["fit", "--data", "synthetic", "--out", str(path), "--max-windows", "60", "--max-iter", "5",
                 "--quiet"]) == 0
    return path


def _rewrite_npz(src: Path, dst: Path, header: object = None, **extra: np.ndarray) -> Path:
    with np.load(src) as z:
        arrays = {k: z[k] for k in z.files}
    if header is not None:
        arrays["header"] = np.array(json.dumps(header))
    arrays.update(extra)
    np.savez(dst, **arrays)
    return dst


def _header(path: Path) -> dict:
    with np.load(path) as z:
        return json.loads(str(z["header"][()]))


def _past(tmp_path: Path) -> Path:
    p = tmp_path / "past.npy"
    np.save(p, np.linspace(0, 1, 10)[:, None])
    return p


# ---- files whose contents are of the wrong kind ---------------------------------------------------
def test_hdf5_with_strings_in_data(tmp_path, capsys):
    h5py = pytest.importorskip("h5py")
    p = tmp_path / "s.h5"
    with h5py.File(p, "w") as f:
        d = f.create_dataset("data", data=np.array([[b"a"] * 6] * 2))
        d.attrs["description"] = [b"x"] * 6
    _refused(capsys, "data", "info", str(p), match="'data' holds |S1 values")


def test_model_header_that_is_not_an_object(tmp_path, capsys, model):
    bad = _rewrite_npz(model, tmp_path / "bad.npz", header=[1, 2, 3])
    _refused(capsys, "predict", "--model", str(bad), "--past", str(_past(tmp_path)), "--out", str(tmp_path / "p.npz"),
             match="the header is a JSON list, not an object")


def test_object_dtype_member_of_a_model_or_a_dataset(tmp_path, capsys, model):
    bad = _rewrite_npz(model, tmp_path / "bad.npz", evil=np.array([{"a": 1}], dtype=object))
    _refused(capsys, "predict", "--model", str(bad), "--past", str(_past(tmp_path)), "--out", str(tmp_path / "p.npz"),
             match="member 'evil' has object dtype")
    ds = tmp_path / "ds.npz"
    Dataset("state", [np.zeros((40, 1))], 120.0, ["s"]).save(ds)
    bad_ds = _rewrite_npz(ds, tmp_path / "bad_ds.npz", traj_00000=np.array([None] * 40, dtype=object))
    _refused(capsys, "fit", "--data", str(bad_ds), "--out", str(tmp_path / "m.npz"), match="object dtype")


def test_past_of_strings(tmp_path, capsys, model):
    p = tmp_path / "s.npy"
    np.save(p, np.full((10, 17), "a"))
    _refused(capsys, "predict", "--model", str(model), "--past", str(p), "--out", str(tmp_path / "p.npz"),
             match="past states is not numeric")


# ---- flags ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("methods", ["", ",,"])
def test_empty_methods(tmp_path, capsys, methods):
    _refused(capsys, "evaluate", "--data", "synthetic", "--methods", methods, match="names no method")
    out = tmp_path / "demo"
    out.mkdir()
    for name in ("results.json", "results.md"):
        (out / name).write_text(f"earlier {name}")
    _refused(capsys, "demo", "--out", str(out), "--methods", methods, match="names no method")
    assert (out / "results.json").read_text() == "earlier results.json"
    assert (out / "results.md").read_text() == "earlier results.md"


def test_negative_seed(tmp_path, capsys):
    _refused(capsys, "fit", "--data", "synthetic", "--seed", "-1", "--out", str(tmp_path / "m.npz"),
             match="--seed must be in [0, 4294967295]")


# ---- output safety ----------------------------------------------------------------------------------
def _no_fit(monkeypatch):
    from humanpred.dynamics.gp import GPDynamics

    def fail(*a, **k):
        raise AssertionError("the fit ran before the output was checked")

    monkeypatch.setattr(GPDynamics, "fit", fail)


def test_unwritable_outputs_are_refused_before_any_work(tmp_path, capsys, monkeypatch, model):
    _no_fit(monkeypatch)
    _refused(capsys, "fit", "--data", "synthetic", "--out", str(model) + "/x", match="is a file, so nothing")
    _refused(capsys, "fit", "--data", "synthetic", "--out", str(tmp_path), match="is a folder")
    ro = tmp_path / "ro"
    ro.mkdir()
    if subprocess.run(["chattr", "+i", str(ro)], capture_output=True).returncode != 0:
        os.chmod(ro, 0o555)
        if os.access(ro, os.W_OK):
            pytest.skip("cannot make a read-only folder here (root without chattr)")
    try:
        _refused(capsys, "fit", "--data", "synthetic", "--out", str(ro / "m.npz"), match="cannot write in")
        old = tmp_path / "old.npz"
        shutil.copy(model, old)
        before = old.read_bytes()
        _refused(capsys, "predict", "--model", str(model), "--past", str(_past(tmp_path)), "--out", str(old),
                 "--json", str(ro / "j.json"), match="cannot write in")
        assert old.read_bytes() == before
    finally:
        subprocess.run(["chattr", "-i", str(ro)], capture_output=True)
        os.chmod(ro, 0o755)


def test_outputs_are_replaced_together_or_not_at_all(tmp_path):
    from humanpred._io import OutputBatch, atomic_write_text

    (tmp_path / "a.txt").write_text("old a")
    (tmp_path / "b.txt").write_text("old b")
    with pytest.raises(RuntimeError), OutputBatch(tmp_path) as batch:
        atomic_write_text(batch.stage("a.txt"), "new a")
        raise RuntimeError("the run fails after writing a")
    assert (tmp_path / "a.txt").read_text() == "old a"
    with OutputBatch(tmp_path) as batch:
        atomic_write_text(batch.stage("a.txt"), "new a")
        atomic_write_text(batch.stage("b.txt"), "new b")
    assert [(tmp_path / n).read_text() for n in ("a.txt", "b.txt")] == ["new a", "new b"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt", "humanpred_outputs.json"]
    with OutputBatch(tmp_path) as batch:  # b is not written this time: stale, removed and reported
        atomic_write_text(batch.stage("a.txt"), "newer a")
    assert batch.stale == [tmp_path / "b.txt"] and not (tmp_path / "b.txt").exists()


def test_an_output_equal_to_an_input_is_refused(tmp_path, capsys, model, monkeypatch):
    _no_fit(monkeypatch)
    ds = tmp_path / "ds.npz"
    Dataset("state", [np.zeros((40, 1))], 120.0, ["s"]).save(ds)
    link = tmp_path / "link.npz"
    link.symlink_to(ds)
    m = tmp_path / "m.npz"
    shutil.copy(model, m)
    bvh = tmp_path / "c.bvh"
    _cmu_bvh(bvh)
    inputs = {p: p.read_bytes() for p in (ds, m, bvh)}
    _refused(capsys, "fit", "--data", str(ds), "--out", str(ds), match="is also an input")
    _refused(capsys, "fit", "--data", str(ds), "--out", str(link), match="is also an input")  # resolves to it
    past = _past(tmp_path)
    _refused(capsys, "predict", "--model", str(m), "--past", str(past), "--out", str(m), match="is also an input")
    _refused(capsys, "predict", "--model", str(m), "--past", str(past), "--out", str(tmp_path / "p.npz"),
             "--json", str(tmp_path / "p.npz"), match="are the same file")
    _refused(capsys, "data", "convert", str(bvh), "--representation", "arm", "--out", str(bvh),
             match="is also an input")
    p = tmp_path / "p.npz"
    assert main(["predict", "--model", str(m), "--past", str(past), "--out", str(p)]) == 0
    inputs[p] = p.read_bytes()
    _refused(capsys, "view", "--html", str(p), "--prediction", str(p), match="is also an input")
    for path, content in inputs.items():
        assert path.read_bytes() == content, path


# ---- bounds on --horizon and --past -----------------------------------------------------------------
def test_horizon_is_bounded_per_method(tmp_path, capsys, model, monkeypatch):
    from humanpred.cli._safety import max_horizon

    assert max_horizon("ja_trajopt") < max_horizon("gp_multistep")
    _refused(capsys, "predict", "--model", str(model), "--past", str(_past(tmp_path)), "--out",
             str(tmp_path / "p.npz"), "--horizon", "100000000", match="limit 10000 steps")
    _refused(capsys, "evaluate", "--data", "synthetic", "--methods", "gp_trajopt", "--horizon", "600",
             match="limit 500 steps")
    monkeypatch.setenv("HUMANPRED_MAX_HORIZON", "20000")
    assert max_horizon("gp_trajopt") == 20000


def test_past_from_a_device_or_a_huge_file(tmp_path, capsys, model, monkeypatch):
    _refused(capsys, "predict", "--model", str(model), "--past", "/dev/zero", "--out", str(tmp_path / "p.npz"),
             match="not a regular file")
    big = tmp_path / "big.csv"
    big.write_text("0.5\n" * 300_000)
    monkeypatch.setenv("HUMANPRED_MAX_PAST_MB", "1")
    _refused(capsys, "predict", "--model", str(model), "--past", str(big), "--out", str(tmp_path / "p.npz"),
             match="HUMANPRED_MAX_PAST_MB")


def test_complex_past(tmp_path, capsys, model):
    p = tmp_path / "c.npy"
    np.save(p, np.linspace(0, 1, 10)[:, None] * (1 + 1j))
    _refused(capsys, "predict", "--model", str(model), "--past", str(p), "--out", str(tmp_path / "p.npz"),
             match="past states is complex")


# ---- ASF/AMC ----------------------------------------------------------------------------------------
def test_negative_bone_length(tmp_path, hdm05_dir):
    from humanpred.data import parse_asf

    text = (hdm05_dir / "asf" / "HDM_bd.asf").read_text(encoding="latin-1")
    lines = text.splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.strip() == "name rhumerus")
    j = next(i for i in range(k, k + 5) if lines[i].split()[0] == "length")
    lines[j] = "     length -4"
    p = tmp_path / "HDM_bd.asf"
    p.write_text("\n".join(lines) + "\n", encoding="latin-1")
    with pytest.raises(ParseError, match=rf"line {j + 1}: bone 'rhumerus' has a negative length"):
        parse_asf(p)


def test_skeleton_of_another_actor(tmp_path, hdm05_dir):
    shutil.copy(hdm05_dir / "asf" / "HDM_bd.asf", tmp_path)
    amc = next((hdm05_dir / "grabHighR").glob("HDM_mm_*.amc"))
    shutil.copy(amc, tmp_path)
    with pytest.raises(ParseError, match="actor 'mm' but the skeleton found is HDM_bd.asf"):
        load_clips(tmp_path)


# ---- model and data consistency ---------------------------------------------------------------------
def test_test_data_at_another_frame_rate(tmp_path, capsys):
    from humanpred.data import synthetic_reaches

    train = synthetic_reaches(n_reaches=6, representation="wrist")
    a, b = tmp_path / "a120.npz", tmp_path / "b30.npz"
    train.save(a)
    Dataset("wrist", train.trajectories, 30.0, train.state_names, goals=train.goals).save(b)
    _refused(capsys, "evaluate", "--data", str(a), "--test-data", str(b), "--methods", "vel_pred",
             match="is at 30 Hz but --data")


def test_nested_format_version(tmp_path, model):
    from humanpred.dynamics.gp import GPDynamics

    h = _header(model)
    h["gp"]["format_version"] = 7
    bad = _rewrite_npz(model, tmp_path / "bad.npz", header=h)
    with pytest.raises(ModelFileError, match=r"header\['gp'\]: format version 7 is newer"):
        GPDynamics.load(bad)


def test_minor_string_version_and_file_modes(tmp_path, model):
    from humanpred._io import atomic_savez
    from humanpred.dynamics.gp import GPDynamics

    h = _header(model)
    h["format_version"] = "1"
    with pytest.raises(ModelFileError, match="format_version '1' is not an integer"):
        GPDynamics.load(_rewrite_npz(model, tmp_path / "bad.npz", header=h))
    old = os.umask(0o022)
    try:
        p = atomic_savez(tmp_path / "x.npz", {"a": np.zeros(2)})
    finally:
        os.umask(old)
    assert p.stat().st_mode & 0o777 == 0o644


# ---- reproduce without PyTorch ----------------------------------------------------------------------
@pytest.mark.slow
def test_reproduce_without_torch(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "torch", None)  # import torch -> ImportError
    rc, text = _run(capsys, "reproduce", "--quick", "--quiet", "--out", str(tmp_path / "r"))
    assert rc == 0, text
    assert 'skipped lstm: PyTorch is not installed; pip install "humanpred[lstm]"' in text
    res = json.loads((tmp_path / "r" / "results.json").read_text())
    assert "lstm" in res["config"]["skipped"]
    fig6 = next(v for k, v in res["fig6_arm"].items() if k != "config")
    assert "gp_multistep" in fig6 and "lstm" not in fig6


# ---- noisy camera data ------------------------------------------------------------------------------
def test_jitter_is_not_a_reach_and_too_few_windows_refuse(tmp_path, capsys):
    from humanpred.cli._safety import check_enough_windows
    from humanpred.data import segment_reaches

    fps = 30.0
    rng = np.random.default_rng(0)
    wrist = np.zeros((300, 3)) + rng.normal(0, 0.002, (300, 3))
    for s in (40, 120, 200):  # tracking jumps: 3-6 frames, 5 cm, then back
        wrist[s:s + 4, 0] += 0.05
    assert segment_reaches(wrist, fps) == []
    t = np.linspace(0, 1, 30)[:, None]
    wrist[100:130] = wrist[99] + (10 * t**3 - 15 * t**4 + 6 * t**5) * [0.4, 0.1, 0.2]  # one real 1 s reach
    wrist[130:] = wrist[129]
    (r,) = segment_reaches(wrist, fps)
    assert 95 <= r.start <= 105 and 125 <= r.end <= 135
    with pytest.raises(InputError, match="only 3 training windows .* whole clips"):
        check_enough_windows(3, 10, 9)
    ds = tmp_path / "few.npz"
    Dataset("wrist", [np.cumsum(np.full((14, 3), 0.01), axis=0)], 30.0, ["x", "y", "z"]).save(ds)
    _refused(capsys, "fit", "--data", str(ds), "--out", str(tmp_path / "m.npz"), match="--allow-few-windows")


# ---- BVH naming schemes and units -------------------------------------------------------------------
def _cmu_bvh(path: Path, metres_per_unit: float = 0.01) -> Path:
    from humanpred.data.loaders.bvh import write_example_bvh

    return write_example_bvh(path, metres_per_unit=metres_per_unit)


def test_cmu_bvh_names_map_the_arm_not_the_clavicle(tmp_path, capsys):
    p = _cmu_bvh(tmp_path / "clip.bvh")
    clip = load_bvh(p)
    assert clip.landmarks["shoulder"] == "RightArm" and clip.landmarks["elbow"] == "RightForeArm"
    assert clip.landmarks["wrist"] == "RightHand" and clip.landmarks["pelvis"] == "Hips"
    upper = np.linalg.norm(clip.landmark("elbow") - clip.landmark("shoulder"), axis=1)
    np.testing.assert_allclose(upper, 0.3, atol=1e-6)
    rc, text = _run(capsys, "data", "info", str(p))
    assert rc == 0, text
    assert "no wrist landmark" not in text and "1 reaches" in text and "CMU/Mixamo" in text
    from humanpred.data.loaders.names import naming_scheme

    scheme, lm = naming_scheme(["Bip01 Pelvis", "Bip01 R Clavicle", "Bip01 R UpperArm", "Bip01 R Forearm",
                                "Bip01 R Hand"])
    assert scheme == "3ds Max Biped" and lm["shoulder"] == "Bip01 R UpperArm"
    scheme, lm = naming_scheme(["Hips", "Chest", "RightCollar", "RightUpArm", "RightLowArm", "RightHand"])
    assert scheme == "Biovision" and lm["shoulder"] == "RightUpArm"
    scheme, lm = naming_scheme(["mixamorig:Hips", "mixamorig:RightShoulder", "mixamorig:RightArm",
                                "mixamorig:RightForeArm", "mixamorig:RightHand"])
    assert scheme == "CMU/Mixamo" and lm["shoulder"] == "mixamorig:RightArm"


def test_bvh_units_detected_or_refused(tmp_path):
    p = _cmu_bvh(tmp_path / "cmu.bvh", metres_per_unit=0.0254 / 0.45)
    with pytest.warns(UserWarning, match=r"units taken as CMU ASF units \(1/0.45 inch\).*give --units NAME"):
        clip = load_bvh(p)
    height = clip.joint("Head")[0, 2] - clip.joint("Hips")[0, 2]
    assert height == pytest.approx(0.54, abs=1e-6)  # pelvis to head in metres, not 0.03 m
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        assert load_bvh(_cmu_bvh(tmp_path / "cm.bvh")).joint("Hips")[0, 2] == pytest.approx(0.95)
    with pytest.raises(ParseError, match=r"no usual unit .*units=<metres per unit> \(--units .* units=0\.2\d+ for a"):
        load_bvh(_cmu_bvh(tmp_path / "tiny.bvh", metres_per_unit=0.25))
    np.testing.assert_allclose(load_bvh(tmp_path / "tiny.bvh", units=0.25).joint("Hips")[0, 2], 0.95)
    np.testing.assert_allclose(load_bvh(tmp_path / "tiny.bvh", units="0.25").joint("Hips")[0, 2], 0.95)
    with warnings.catch_warnings():  # an explicit unit is used as given, without the warning
        warnings.simplefilter("error", UserWarning)
        np.testing.assert_allclose(load_bvh(p, units="cmu").joint("Head")[0, 2] - 0.95, 0.54, atol=1e-6)
    for bad in ("furlong", -1.0, 0, float("nan"), "inf", True):
        with pytest.raises(InputError, match=r"units"):
            load_bvh(p, units=bad)


def test_minor_bvh_line_numbers_and_data_prefix(tmp_path, capsys):
    p = _cmu_bvh(tmp_path / "c.bvh")
    lines = p.read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if "OFFSET" in ln and i > 8)
    lines[k] = lines[k].replace("OFFSET ", "OFFSET 1x")
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(ParseError, match=rf"c\.bvh, line {k + 1}: OFFSET needs 3 numbers"):
        load_bvh(p)
    _refused(capsys, "data", "info", str(p), match=f"line {k + 1}")
    _refused(capsys, "data", "convert", str(p), "--representation", "arm", "--out", str(tmp_path / "o.npz"),
             match=f"line {k + 1}")
