"""Project hygiene: the README's commands, CI, packaging, lint."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```bash\n(.*?)\n```", text, flags=re.S)


def test_readme_starts_with_demo_and_test_commands():
    cmds = _readme_commands()
    assert len(cmds) >= 2
    assert "humanpred demo" in cmds[0] and "pip install" in cmds[0]
    assert "pytest" in cmds[1] and "pip install" in cmds[1]


def test_ci_runs_exactly_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert _readme_commands()[1].strip() in [line.strip() for line in ci]


def test_version_is_exposed():
    import humanpred

    assert re.fullmatch(r"\d+\.\d+\.\d+", humanpred.__version__)


@pytest.mark.skipif(shutil.which("ruff") is None and not (Path(sys.executable).parent / "ruff").exists(),
                    reason="ruff not installed")
def test_ruff_is_clean():
    ruff = shutil.which("ruff") or str(Path(sys.executable).parent / "ruff")
    out = subprocess.run([ruff, "check", "humanpred", "tests", "benchmarks"], cwd=ROOT, capture_output=True,
                         text=True)
    assert out.returncode == 0, out.stdout[-3000:]


def test_pyproject_lists_every_package():
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    tree = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "humanpred").rglob("__init__.py")}
    assert listed == tree | {"humanpred.models"}, (tree - listed, listed - tree)


def test_import_layers_and_no_circles():
    tool = ROOT.parent / "shared" / "tools" / "layers.py"
    if not tool.exists():
        pytest.skip("../shared/tools/layers.py not here")
    out = subprocess.run([sys.executable, str(tool), "humanpred"], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0 and " 0 layer problem(s)" in out.stdout, out.stdout


def test_old_module_paths_still_import_with_a_deprecation_warning():
    import importlib

    from humanpred.errors import HumanPredDeprecationWarning

    for old, name, new in [("humanpred.ik", "fit_ik", "humanpred.kinematics.ik"),
                           ("humanpred.reproduce", "reproduce", "humanpred.evaluation.reproduce"),
                           ("humanpred.cli_view", "add_parser", "humanpred.cli.view"),
                           ("humanpred.data.sources", "open_dataset", "humanpred.data.sources"),
                           ("humanpred.data.asf_amc", "load_asf_amc", "humanpred.data.loaders.asf_amc"),
                           ("humanpred.gp_kernel", "kernel_matrix", "humanpred.gp.kernel")]:
        module = importlib.import_module(old)
        if old == new:
            assert getattr(module, name) is getattr(importlib.import_module(new), name)
            continue
        with pytest.warns(HumanPredDeprecationWarning, match=new.replace(".", r"\.")):
            value = getattr(module, name)
        assert value is getattr(importlib.import_module(new), name)
    with pytest.raises(AttributeError):
        _ = importlib.import_module("humanpred.ik").no_such_name


def test_main_api_is_lazy_and_complete():
    code = ("import sys, humanpred; assert 'pinocchio' not in sys.modules and 'scipy' not in sys.modules; "
            "from humanpred import TrajectoryGP, GPDynamics, HumanModel, open_dataset, predictors; "
            "import humanpred.gp, humanpred.dynamics, humanpred.kinematics, humanpred.data; "
            "assert TrajectoryGP is humanpred.gp.TrajectoryGP and GPDynamics is humanpred.dynamics.GPDynamics; "
            "assert HumanModel is humanpred.kinematics.HumanModel and callable(predictors.get); print('ok')")
    assert _python(code) == "ok"


def _python(code: str) -> str:
    """The stripped standard output of ``python -c code`` in a fresh interpreter (asserting it succeeded)."""
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.strip()


def test_an_old_module_path_does_not_shadow_the_function_of_the_same_name():
    """humanpred.data.synthetic_reaches is both the deprecated module path and the exported function; importing
    the module (as the API reference's walker does) used to make ``from humanpred.data import synthetic_reaches``
    give the module ('module' object is not callable)."""
    code = ("import sys, warnings, humanpred.data.synthetic_reaches, humanpred.data as data; "
            "assert 'humanpred.data.synthetic_reaches' in sys.modules; "
            "from humanpred.data import synthetic_reaches; "
            "from humanpred.data.synthetic.reaches import synthetic_reaches as new; "
            "assert synthetic_reaches is new and data.synthetic_reaches is new, synthetic_reaches; "
            "warnings.simplefilter('ignore'); from humanpred.data.synthetic_reaches import rest_posture; "
            "assert callable(rest_posture); print(len(synthetic_reaches(n_reaches=2, representation='wrist')))")
    assert _python(code) == "2"
