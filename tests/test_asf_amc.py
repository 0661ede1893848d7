"""ASF/AMC loader: FK against the HDM05 reference parser, and malformed input (incl. a hypothesis fuzz)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from humanpred.data import load_asf_amc, parse_amc, parse_asf
from humanpred.data.loaders.asf_amc import ASF_TO_WORLD
from humanpred.errors import ParseError

CLIP = "HDM_bd_grabHighR_001_120"


@pytest.fixture(scope="module")
def bd_clip(hdm05_dir: Path):
    return load_asf_amc(hdm05_dir / "asf" / "HDM_bd.asf", hdm05_dir / "grabHighR" / f"{CLIP}.amc")


def test_matches_hdm05_reference_on_every_frame(bd_clip, hdm05_dir: Path):
    import scipy.io

    mot = scipy.io.loadmat(hdm05_dir / "reference_fk_mat" / f"{CLIP}.amc.mat", squeeze_me=True, struct_as_record=False)[
        "mot"
    ]
    names = [str(n) for n in mot.jointNames]
    assert len(names) == 31 and set(names) == set(bd_clip.joint_names)
    worst = 0.0
    for i, name in enumerate(names):
        ref = (np.asarray(mot.jointTrajectories[i]).T * 0.0254) @ ASF_TO_WORLD.T  # inches, Y up -> world
        assert ref.shape == (bd_clip.n_frames, 3)
        worst = max(worst, float(np.abs(bd_clip.joint(name) - ref).max()))
    assert worst < 1e-4, worst


def test_clip_metadata_and_landmarks(bd_clip):
    c = bd_clip
    assert c.n_frames == 253 and c.fps == 120.0 and c.actor == "bd"
    assert c.channels.shape == (253, 62) and c.channel_names[0] == "root_tx"
    assert set(c.landmarks) >= {"pelvis", "thorax", "shoulder", "elbow", "wrist", "lhip", "rhip", "lshoulder"}
    assert c.landmarks["wrist"] == "rradius_@_rwrist"
    # z up: the wrist is above the pelvis at the reach's height, the head top above the neck
    assert 1.5 < c.landmark("wrist")[:, 2].max() < 1.8
    assert np.all(c.joint("upperneck_@_head")[:, 2] > c.landmark("thorax")[:, 2])
    assert c.duration_s == pytest.approx(253 / 120)
    s = c.slice(10, 20)
    assert s.n_frames == 10 and s.start_frame == 10 and np.array_equal(s.positions, c.positions[10:20])


def test_fps_parameter_overrides_name(hdm05_dir: Path):
    c = load_asf_amc(hdm05_dir / "asf" / "HDM_bd.asf", hdm05_dir / "grabHighR" / f"{CLIP}.amc", fps=60)
    assert c.fps == 60.0


# ---- malformed input -------------------------------------------------------------------------------
MINI_ASF = """# mini skeleton
:version 1.10
:name mini
:units
  mass 1.0
  length 0.45
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name upper
     direction 0 1 0
     length 2.0
     axis 0 0 0 XYZ
    dof rx ry rz
    limits (-160.0 20.0)
           (-70.0 70.0)
           (-60.0 70.0)
  end
  begin
     id 2
     name lower
     direction 1 0 0
     length 1.0
     axis 0 0 90 XYZ
    dof rx
  end
:hierarchy
  begin
    root upper
    upper lower
  end
"""
MINI_AMC = """#!OML:ASF mini.asf
:FULLY-SPECIFIED
:DEGREES
1
root 1 2 3 10 20 30
upper 5 6 7
lower 45
2
root 1.5 2 3 11 21 31
upper 5 6 8
lower 40
"""


def _write(tmp_path: Path, asf: str, amc: str) -> tuple[Path, Path]:
    a, m = tmp_path / "mini.asf", tmp_path / "mini.amc"
    a.write_text(asf, encoding="latin-1")
    m.write_text(amc, encoding="latin-1")
    return a, m


def test_mini_skeleton_parses_and_fk_is_consistent(tmp_path: Path):
    a, m = _write(tmp_path, MINI_ASF, MINI_AMC)
    c = load_asf_amc(a, m)
    assert c.joint_names == ["root", "root_@_upper", "upper_@_lower"]
    assert c.fps == 120.0 and c.n_frames == 2
    scale = 0.0254 / 0.45
    seg = np.linalg.norm(c.positions[:, 1] - c.positions[:, 0], axis=1)
    np.testing.assert_allclose(seg, 2.0 * scale, rtol=1e-12)
    np.testing.assert_allclose(c.positions[0, 0], ASF_TO_WORLD @ (np.array([1, 2, 3]) * scale))
    for units, metres in (("cm", 0.01), (0.5, 0.5)):  # overrides the ASF's own ``:units length``
        c2 = load_asf_amc(a, m, units=units)
        np.testing.assert_allclose(c2.positions, c.positions * (metres / scale), rtol=1e-12)


@pytest.mark.parametrize(
    ("which", "old", "new", "words"),
    [
        ("amc", "upper 5 6 7", "upper 5 6", "expected 3 numbers"),
        ("amc", "upper 5 6 7", "upper 5 x 7", "non-numeric"),
        ("amc", "upper 5 6 7", "elbowz 5 6 7", "unknown bone"),
        ("amc", "lower 40\n", "", "lacks lower"),
        ("asf", "length 2.0", "length two", "non-numeric"),
        ("asf", "    upper lower\n", "    upper lower\n    upper ghost\n", "unknown bone"),
        ("asf", "  end\n:hierarchy", ":hierarchy", "inside a bone block"),
    ],
)
def test_malformed_input_names_file_and_line(tmp_path: Path, which, old, new, words):
    asf, amc = MINI_ASF, MINI_AMC
    if which == "amc":
        assert old in amc
        amc = amc.replace(old, new, 1)
    else:
        assert old in asf
        asf = asf.replace(old, new, 1)
    a, m = _write(tmp_path, asf, amc)
    with pytest.raises(ParseError) as err:
        load_asf_amc(a, m)
    e = err.value
    assert words in str(e)
    assert e.path == str(m if which == "amc" else a) and e.line is not None and e.line > 0
    assert f"line {e.line}" in str(e) and Path(e.path).name in str(e)


def test_empty_and_truncated_files(tmp_path: Path):
    a, m = _write(tmp_path, MINI_ASF, "")
    with pytest.raises(ParseError, match="empty"):
        load_asf_amc(a, m)
    a, m = _write(tmp_path, MINI_ASF[: MINI_ASF.index(":hierarchy")], MINI_AMC)
    with pytest.raises(ParseError, match="hierarchy"):
        parse_asf(a)
    a, m = _write(tmp_path, MINI_ASF, MINI_AMC[: MINI_AMC.rindex("upper")])
    with pytest.raises(ParseError, match="truncated"):
        parse_amc(m, parse_asf(a))
    with pytest.raises(ParseError, match="no such file"):
        parse_asf(tmp_path / "missing.asf")


# ---- fuzz: mutated text either parses or raises ParseError ------------------------------------------
_TOKENS = st.sampled_from(
    [
        "",
        " ",
        "x",
        "nan",
        "1e999",
        "-",
        "(",
        ")",
        "begin",
        "end",
        ":root",
        "dof rx",
        "\n",
        "root",
        "upper",
        "lower",
        "0",
        "9999999",
        "#",
        ":hierarchy",
        "\t",
        "é",
    ]
)


@st.composite
def _mutation(draw, text: str):
    lines = text.splitlines(keepends=True)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["delete", "dup", "insert", "replace_token", "truncate"]))
        if not lines:
            break
        i = draw(st.integers(0, len(lines) - 1))
        if op == "delete":
            del lines[i]
        elif op == "dup":
            lines.insert(i, lines[i])
        elif op == "insert":
            lines.insert(i, draw(_TOKENS) + " " + draw(_TOKENS) + "\n")
        elif op == "replace_token":
            toks = lines[i].split()
            if toks:
                toks[draw(st.integers(0, len(toks) - 1))] = draw(_TOKENS)
            lines[i] = " ".join(toks) + "\n"
        else:
            cut = draw(st.integers(0, len(lines[i])))
            lines = lines[:i] + [lines[i][:cut]]
    return "".join(lines)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzz_mutated_asf_amc_parse_or_raise_parse_error(tmp_path: Path, data):
    target = data.draw(st.sampled_from(["asf", "amc"]))
    asf = data.draw(_mutation(MINI_ASF)) if target == "asf" else MINI_ASF
    amc = data.draw(_mutation(MINI_AMC)) if target == "amc" else MINI_AMC
    a, m = _write(tmp_path, asf, amc)
    try:
        clip = load_asf_amc(a, m)
    except ParseError as exc:
        assert exc.path in (str(a), str(m))
        return
    assert np.all(np.isfinite(clip.positions))
