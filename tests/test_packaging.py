"""What a user's install needs is declared and shipped (the fresh-venv run of `.ci/smoke` checks
the same from a wheel): every third-party module that engine/ and app/ import is a declared runtime
dependency, no numba kernel calls BLAS/LAPACK (numba takes it from scipy, which users lack), and
every static file the app reads is package data. The engine never imports the app, no Python
code calls an inner kernel (`sdbd.jit.helper`, compiled without a Python entry point), and every
kernel is compiled through `sdbd.jit` (what importing sdbd changes, nothing outside it:
``tests/test_side_effects.py``)."""

from __future__ import annotations

import ast
import fnmatch
import importlib.metadata
import re
import sys
from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
OWN = {"sdbd"}
#: the folders and the packages they are installed as (pyproject's package-dir)
PACKAGES = {"engine": "sdbd", "app": "sdbd.app"}


def _sources(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


def _imported_modules(path: Path) -> set[str]:
    """Top-level names of every absolute import in the file, at any depth (lazy imports too)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def _requirement_name(requirement: str) -> str:
    return re.split(r"[\s\[<>=!~;]", requirement, maxsplit=1)[0].lower().replace("_", "-")


def test_every_runtime_import_is_a_declared_dependency():
    declared = {_requirement_name(r) for r in PYPROJECT["project"]["dependencies"]}
    providers = importlib.metadata.packages_distributions()
    missing = []
    for path in _sources("engine") + _sources("app"):
        for module in _imported_modules(path) - OWN - set(sys.stdlib_module_names):
            distributions = {name.lower().replace("_", "-") for name in providers.get(module, [])}
            # not installed here: a requirement for another Python (tomli before 3.11) is
            # declared under the module's own name
            distributions = distributions or {module.lower().replace("_", "-")}
            if not distributions & declared:
                missing.append(f"{path.relative_to(ROOT)} imports {module} ({sorted(distributions) or 'not installed'})")
    assert not missing, "undeclared runtime imports:\n" + "\n".join(missing)


def _full_imports(path: Path, text: str | None = None) -> set[str]:
    """Every module the file (or ``text`` as that file) imports, relative imports resolved."""
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8") if text is None else text)):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)
    return names


def _imports_the_app(path: Path, text: str | None = None) -> bool:
    return any(name == "sdbd.app" or name.startswith("sdbd.app.") for name in _full_imports(path, text))


def test_the_engine_never_imports_the_app():
    """The library never imports the app; ``python -m sdbd`` (engine/__main__.py, the process's
    entry point) is the one file that starts the whole command."""
    offenders = [str(path.relative_to(ROOT)) for path in _sources("engine")
                 if path.name != "__main__.py" and _imports_the_app(path)]
    assert not offenders


def test_the_app_import_check_sees_relative_and_absolute_imports():
    where = ROOT / "engine" / "cli" / "deposit.py"
    for text in ("from ..app import server\n", "from ..app.scene import x\n", "from sdbd.app.scene import x\n",
                 "import sdbd.app\n", "from .. import app\n"):
        assert _imports_the_app(where, text), text
    assert not _imports_the_app(where, "from ..analysis import app\nfrom . import outputs\n")


_BLAS_CALLS = {"dot", "vdot", "inner", "matmul", "outer", "kron", "trace"}


def _is_njit(decorator: ast.expr) -> bool:
    target = decorator.func if isinstance(decorator, ast.Call) else decorator
    name = target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", "")
    return name in {"njit", "jit", "generated_jit", "vectorize", "guvectorize", "cfunc", "helper"}


def _blas_uses(function: ast.FunctionDef) -> list[str]:
    found = []
    for node in ast.walk(function):
        if isinstance(node, (ast.BinOp, ast.AugAssign)) and isinstance(node.op, ast.MatMult):
            found.append(f"line {node.lineno}: '@'")
        elif isinstance(node, ast.Attribute):
            chain = ast.unparse(node)
            if chain.startswith(("np.linalg", "numpy.linalg")) or chain in {f"np.{n}" for n in _BLAS_CALLS}:
                found.append(f"line {node.lineno}: {chain}")
    return found


def test_no_numba_kernel_calls_blas():
    offenders = []
    for path in _sources("engine") + _sources("app"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef) and any(_is_njit(d) for d in node.decorator_list):
                offenders += [f"{path.relative_to(ROOT)}:{node.name} {use}" for use in _blas_uses(node)]
    assert not offenders, "BLAS inside njit code (write the products out):\n" + "\n".join(offenders)


def test_the_blas_check_sees_a_matrix_product():
    tree = ast.parse("@njit(cache=True)\ndef f(a, b):\n    return np.dot(a, b) + a @ b\n")
    assert len(_blas_uses(tree.body[0])) == 2


def _module_name(path: Path) -> str:
    """The installed module name of a source file (engine/x.py is sdbd.x, app/x.py sdbd.app.x)."""
    folder, *rest = path.relative_to(ROOT).with_suffix("").parts
    return ".".join([PACKAGES[folder], *rest]).removesuffix(".__init__")


def _helpers() -> dict[str, set[str]]:
    """Module -> names of its `sdbd.jit.helper` functions (no Python entry point)."""
    found = {}
    for path in _sources("engine"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef) and any(ast.unparse(d) == "helper" for d in node.decorator_list):
                found.setdefault(_module_name(path), set()).add(node.name)
            elif (isinstance(node, ast.Assign) and isinstance(node.value, ast.Call)
                  and ast.unparse(node.value.func) == "helper"):  # name = helper(a Python function)
                found.setdefault(_module_name(path), set()).update(
                    target.id for target in node.targets if isinstance(target, ast.Name))
    return found


def _python_uses_of_helpers(tree: ast.Module, module: str, helpers: dict[str, set[str]]) -> list[str]:
    """Lines where Python code (outside any kernel) of ``module`` names a helper."""
    names = {name: name for name in helpers.get(module, ())}  # local name -> helper
    modules = {}  # local alias -> module holding helpers
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = module.split(".")[: len(module.split(".")) - node.level]
                base = ".".join(parts + ([base] if base else []))
            for alias in node.names:
                if alias.name in helpers.get(base, ()):
                    names[alias.asname or alias.name] = alias.name
                elif f"{base}.{alias.name}" in helpers:
                    modules[alias.asname or alias.name] = f"{base}.{alias.name}"
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name in helpers and alias.asname:
                    modules[alias.asname] = alias.name
    uses = []

    def visit(node, in_kernel):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            in_kernel = any(_is_njit(d) for d in node.decorator_list)
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            return
        if not in_kernel:
            if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Load) and node.id in names:
                uses.append(f"{module} line {node.lineno}: {node.id}")
            elif (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                  and node.value.id in modules and node.attr in helpers[modules[node.value.id]]):
                uses.append(f"{module} line {node.lineno}: {node.value.id}.{node.attr}")
        for child in ast.iter_child_nodes(node):
            visit(child, in_kernel)

    visit(tree, False)
    return uses


def test_no_python_code_calls_an_inner_kernel():
    """A helper has no Python entry point (it raises if called from Python): only kernels call it."""
    helpers = _helpers()
    assert sum(len(names) for names in helpers.values()) > 40  # the descent's helpers are found
    offenders = []
    for path in _sources("engine") + _sources("app"):
        offenders += _python_uses_of_helpers(ast.parse(path.read_text(encoding="utf-8")), _module_name(path), helpers)
    assert not offenders, "Python code names an inner kernel (make it an @njit entry point):\n" + "\n".join(offenders)


def test_the_inner_kernel_check_sees_a_python_call():
    helpers = {"sdbd.geometry": {"unit", "dot"}, "sdbd.descent.rolling": {"cm_at"}}
    source = (
        "from ..geometry import unit\nfrom .. import geometry as g\nfrom .rolling import cm_at\n"
        "@njit(cache=True)\ndef kernel(a):\n    return unit(a)\n"
        "def python(a):\n    return unit(a), g.dot(a, a), cm_at\n"
    )
    uses = _python_uses_of_helpers(ast.parse(source), "sdbd.descent.settle", helpers)
    assert uses == ["sdbd.descent.settle line 8: unit", "sdbd.descent.settle line 8: g.dot",
                    "sdbd.descent.settle line 8: cm_at"]


def test_every_static_file_the_app_reads_is_package_data():
    setuptools = PYPROJECT["tool"]["setuptools"]
    assert "sdbd.app.static" in setuptools["packages"]
    assert setuptools["package-dir"]["sdbd.app.static"] == "static"
    patterns = setuptools["package-data"]["sdbd.app.static"]
    read = set()
    for path in _sources("app"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                    and ast.unparse(node.func.value) == "assets" and node.args
                    and isinstance(node.args[0], ast.Constant)):
                read.add(node.args[0].value)
    assert {"help.md", "favicon.svg", "export_template.html"} <= read
    for name in read:
        assert (ROOT / "static" / name).is_file(), name
        assert any(fnmatch.fnmatch(name, pattern) for pattern in patterns), name


def test_sdbd_deposit_does_not_import_the_browser_app(tmp_path):
    """The full ``sdbd`` command (app/cli.py) runs an engine sub-command without viser."""
    import subprocess

    (tmp_path / "input").write_text((ROOT / "tests" / "data" / "reference_input").read_text())
    for folder in ("positions", "details", "cms"):
        (tmp_path / folder).mkdir()
    script = ("import sys; from sdbd.app.cli import main; code = main(['deposit', '0.01', '1', '3', '1', '3', '1', 't', '--quiet']);"
              "print(code, sorted(m for m in ('viser', 'sdbd.app.server', 'sdbd.app.gui', 'trimesh') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert result.stdout.split() == ["0", "[]"], result.stdout + result.stderr


def _numba_imports(tree: ast.Module) -> list[str]:
    """Lines where a module takes ``njit`` or ``jit`` from numba itself."""
    uses = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module == "numba":
            uses += [f"line {node.lineno}: from numba import {a.name}" for a in node.names if a.name in ("njit", "jit")]
        elif isinstance(node, ast.Attribute) and ast.unparse(node) in ("numba.njit", "numba.jit"):
            uses.append(f"line {node.lineno}: {ast.unparse(node)}")
    return uses


def test_every_engine_kernel_is_compiled_through_engine_jit():
    """Every module takes njit from sdbd.jit, so that numba's cache is checked for staleness
    (`sdbd.kernel_cache.warn_if_stale`) before any kernel loads."""
    offenders = [f"{path.relative_to(ROOT)} {use}" for path in _sources("engine") if path.name != "jit.py"
                 for use in _numba_imports(ast.parse(path.read_text(encoding="utf-8")))]
    assert not offenders, "take njit from sdbd.jit:\n" + "\n".join(offenders)


def test_the_numba_import_check_sees_a_direct_import():
    tree = ast.parse("from numba import njit, prange\nimport numba\nf = numba.njit(cache=True)(g)\n")
    assert _numba_imports(tree) == ["line 1: from numba import njit", "line 3: numba.njit"]


def test_one_import_package_sdbd_mapped_onto_the_folders():
    """The wheel's top level is ``sdbd`` alone (generic names such as ``engine`` and ``app`` clash
    with users' own packages); the folders keep their names through package-dir."""
    setuptools = PYPROJECT["tool"]["setuptools"]
    assert all(name == "sdbd" or name.startswith("sdbd.") for name in setuptools["packages"])
    assert setuptools["package-dir"] == {"sdbd": "engine", "sdbd.app": "app", "sdbd.app.static": "static"}
    assert PYPROJECT["project"]["scripts"] == {"sdbd": "sdbd.app.cli:main"}


def test_python_dash_m_sdbd_is_the_whole_command():
    import subprocess

    result = subprocess.run([sys.executable, "-m", "sdbd", "--help"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    for command in ("deposit", "analyze", "verify", "export", "shape", "sweep", "serve", "screenshot"):
        assert command in result.stdout, command
