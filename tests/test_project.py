"""Project hygiene: the README's commands, CI, packaging, lint, module size, package faces, no history in code."""

import ast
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


def test_main_api_is_lazy_and_complete():
    code = ("import sys, humanpred; assert 'pinocchio' not in sys.modules and 'scipy' not in sys.modules; "
            "from humanpred import TrajectoryGP, GPDynamics, HumanModel, open_dataset, predictors; "
            "import humanpred.gp, humanpred.dynamics, humanpred.kinematics, humanpred.data; "
            "assert TrajectoryGP is humanpred.gp.TrajectoryGP and GPDynamics is humanpred.dynamics.GPDynamics; "
            "assert HumanModel is humanpred.kinematics.HumanModel and callable(predictors.get); print('ok')")
    assert _python(code) == "ok"


def test_a_lazy_face_imports_a_module_on_first_use_and_refuses_unknown_names():
    code = "\n".join([
        "import sys, humanpred, humanpred.data as d",
        "assert 'humanpred.data.loaders.bvh' not in sys.modules",
        "f = d.load_bvh",
        "assert 'humanpred.data.loaders.bvh' in sys.modules and vars(d)['load_bvh'] is f",
        "assert set(d.__all__) <= set(dir(d)) and {'predictors', 'gp', *humanpred.__all__} <= set(dir(humanpred))",
        "try:", "    d.no_such_name", "except AttributeError as e:", "    print(e)",
    ])
    assert _python(code) == "module 'humanpred.data' has no attribute 'no_such_name'"


def _python(code: str) -> str:
    """The stripped standard output of ``python -c code`` in a fresh interpreter (asserting it succeeded)."""
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.strip()


PACKAGE = ROOT / "humanpred"
MAX_MODULE_LINES = 450  # DEVELOPERS.md: one concept per module, about 400 lines, never more than this
MAX_FUNCTION_LINES = 80


def _modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def _dotted(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def test_no_module_is_longer_than_the_limit():
    long = {str(p.relative_to(ROOT)): n for p in _modules()
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES}
    assert not long, f"modules over {MAX_MODULE_LINES} lines (split them by concept): {long}"


def test_no_function_is_longer_than_the_limit():
    """A function a reader can hold: none over MAX_FUNCTION_LINES lines (split by what each part does)."""
    long = {f"{p.relative_to(ROOT)}:{node.lineno} {node.name}": n for p in _modules()
            for node in ast.walk(ast.parse(p.read_text(encoding="utf-8")))
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and (n := node.end_lineno - node.lineno + 1) > MAX_FUNCTION_LINES}
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines: {long}"


def _imported_modules(path: Path) -> set[str]:
    """Every humanpred module or name ``path`` imports, dotted, TYPE_CHECKING and function-level imports included
    (``from humanpred.a import b`` gives both ``humanpred.a`` and ``humanpred.a.b``)."""
    own = _dotted(path).split(".")
    package = own if path.name == "__init__.py" else own[:-1]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            module = ".".join([*base, *(node.module.split(".") if node.module else [])])
            found |= {module} | {f"{module}.{alias.name}" for alias in node.names}
    return found


def test_the_asf_modules_import_one_way():
    """asf < amc < asf_fk < asf_amc: the parser and the kinematics do not import each other, not even for type
    checking only (the shared types live in the lower modules)."""
    loaders = PACKAGE / "data" / "loaders"
    chain = ["asf", "amc", "asf_fk", "asf_amc"]
    hits = {}
    for k, module in enumerate(chain):
        above = {f"humanpred.data.loaders.{m}" for m in chain[k:]}
        hits[module] = sorted(m for m in _imported_modules(loaders / f"{module}.py")
                              if any(m == a or m.startswith(a + ".") for a in above))
    assert not any(hits.values()), f"an ASF module imports one above it (move the shared types down): {hits}"


def _history_pattern() -> re.Pattern[str]:
    """The issue's grep for development history in code (issue numbers, release talk, dates), built from pieces
    so that this file does not match it."""
    release = "rel" + "ease"
    parts = ["is" + "sue [0-9]", f"previous ({release}|st" + "op|pa" + "ss)", f"next {release}", f"this {release}",
             "[0-9]{4}" + "-[0-9]{2}" * 2]
    return re.compile("|".join(parts), re.IGNORECASE)


def test_no_development_history_in_code_comments_or_docstrings():
    pattern = _history_pattern()
    hits = [f"{path.relative_to(ROOT)}:{number}: {line.strip()}"
            for folder in ("humanpred", "benchmarks", "tests") for path in sorted((ROOT / folder).rglob("*.py"))
            for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1) if pattern.search(line)]
    assert not hits, "history in the code (say what and why, cite the benchmark result file):\n" + "\n".join(hits)


def _is_pure_alias(tree: ast.Module) -> bool:
    """True for a module that defines nothing: only a docstring, imports and dunder assignments
    (``__all__``, ``__getattr__, __dir__ = ...``)."""
    for node in tree.body:
        if isinstance(node, ast.Import | ast.ImportFrom):
            continue
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
            continue
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) \
            else None
        if targets is None:
            return False
        names = [t for target in targets for t in (target.elts if isinstance(target, ast.Tuple) else [target])]
        if not all(isinstance(t, ast.Name) and t.id.startswith("__") for t in names):
            return False
    return True


def test_no_module_only_forwards_to_another_path():
    """A name has one import path: its package face or its defining module; no module that only re-exports."""
    helper = "moved" + "_module"
    aliases = [str(p.relative_to(ROOT)) for p in _modules()
               if p.name != "__init__.py" and _is_pure_alias(ast.parse(p.read_text(encoding="utf-8")))]
    users = [str(p.relative_to(ROOT)) for p in _modules() if helper in p.read_text(encoding="utf-8")]
    assert not aliases and not users, (aliases, users)


def test_every_package_declares_all_and_every_exported_name_resolves():
    import importlib

    missing, broken = [], []
    for init in sorted(PACKAGE.rglob("__init__.py")):
        package = importlib.import_module(_dotted(init))
        exported = package.__dict__.get("__all__")
        if exported is None:
            missing.append(package.__name__)
            continue
        assert len(set(exported)) == len(exported), f"{package.__name__}.__all__ repeats a name"
        broken += [f"{package.__name__}.{name}" for name in exported if not hasattr(package, name)]
    assert not missing, f"packages without __all__: {missing}"
    assert not broken, f"names in __all__ that do not resolve: {broken}"
