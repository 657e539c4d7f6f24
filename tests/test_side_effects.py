"""Importing sdbd, and using it, changes nothing outside sdbd: no import hook stays in
``sys.meta_path``, ``sys.modules`` gains only sdbd's own modules and real modules of installed
packages, no file is removed, numba's BLAS state is the one numba sets up without sdbd. The
process's owner asks for the start-up speed-ups (`sdbd.startup.prepare_process`): the ``sdbd``
command does, and then numba's BLAS probe does not import ``scipy.linalg``.

Each check runs in a fresh interpreter (a test process has imported everything already).
"""

from __future__ import annotations

import importlib
import json
import os
import shutil
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def python(script: str, cwd: Path = ROOT, env: dict | None = None) -> dict:
    """Run ``script`` in a fresh interpreter; it prints one JSON object as its last line."""
    result = subprocess.run([sys.executable, "-c", textwrap.dedent(script)], cwd=cwd, env=env,
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


BEFORE = """
import json, sys
meta_path = [id(finder) for finder in sys.meta_path]
modules = set(sys.modules)
objects = {id(module) for module in sys.modules.values()}
"""

AFTER = """
import numba.np.arraymath
new = sorted(set(sys.modules) - modules)
print(json.dumps({
    **globals().get("extra", {}),
    "meta_path_unchanged": [id(finder) for finder in sys.meta_path] == meta_path,
    "new": new,
    "aliases": [name for name in new if id(sys.modules[name]) in objects],  # e.g. __mp_main__, by multiprocessing
    "files": {name: getattr(sys.modules[name], "__file__", None) for name in new if sys.modules[name] is not None},
    "stdlib": sorted(sys.stdlib_module_names),
    "have_blas": numba.np.arraymath._HAVE_BLAS,
    "scipy_linalg": "scipy.linalg" in sys.modules,
}))
"""

DEPOSIT = """
import sdbd
from sdbd import Config, Deposition
from sdbd.analysis import summarize
from sdbd.shape_library import spiky
run = Deposition(Config(shape=spiky(3), count=6, seed=2))
run.run()
run.trace_particle(3)
summarize(run.packing())
"""

#: the third-party modules the engine imports to deposit, and those multisphere's modules import
ENGINE_IMPORTS = ("numpy", "numba")
MESH_IMPORTS = ("trimesh", "scipy.ndimage", "scipy.spatial", "skimage.feature")


def without_sdbd(*modules: str) -> str:
    """A process that imports ``modules`` and runs one numba kernel, without sdbd: what numba and
    those packages set up by themselves (SciPy decides numba's BLAS flag)."""
    imports = "".join(f"import {name}\n" for name in modules)
    return BEFORE + imports + "from numba import njit\nnjit(lambda x: x + 1)(1)\n" + AFTER


def _check_nothing_changed(report: dict, control: dict) -> None:
    """``report`` (a process that used sdbd) changed nothing but what ``control`` (the same
    third-party packages without sdbd) did, and added sdbd's own modules."""
    assert report["meta_path_unchanged"]
    assert (report["have_blas"], report["scipy_linalg"]) == (control["have_blas"], control["scipy_linalg"])
    packages = {name.partition(".")[0] for name in control["new"]}
    for name in set(report["new"]) - set(report["aliases"]) - set(control["new"]):
        top, where = name.partition(".")[0], report["files"].get(name)
        if top == "sdbd":  # sdbd's own modules, each a file of the package
            assert where is not None and Path(where).resolve().is_relative_to(ROOT), (name, where)
        else:  # the standard library, or more of a package the control imported, from its files
            assert top in report["stdlib"] or (top in packages and where is not None), name


def test_import_and_a_deposition_change_nothing_outside_sdbd(warm_numba):
    control = python(without_sdbd(*ENGINE_IMPORTS))
    report = python(BEFORE + DEPOSIT + AFTER)
    _check_nothing_changed(report, control)
    assert "sdbd.deposition" in report["new"] and "numba" in report["new"]


@pytest.mark.slow
def test_the_check_sees_an_import_hook_a_fake_module_and_numbas_blas_state(warm_numba):
    """The mutation check of the test above: what the engine once did on import is seen."""
    control = python(without_sdbd(*ENGINE_IMPORTS))
    hook = "import importlib.abc\nclass Finder(importlib.abc.MetaPathFinder):\n    def find_spec(self, *a): return None\nsys.meta_path.insert(0, Finder())\n"
    fake = "import types\nsys.modules['_sdbd_multisphere'] = types.ModuleType('_sdbd_multisphere')\n"
    probe = "from sdbd.startup import skip_blas_probe\nskip_blas_probe()\n"
    for change, flag in ((hook, "meta_path_unchanged"), (fake, "new"), (probe, "have_blas")):
        report = python(BEFORE + change + DEPOSIT + AFTER)
        with pytest.raises(AssertionError):
            _check_nothing_changed(report, control)


@pytest.mark.slow
def test_a_mesh_conversion_leaves_no_multisphere_module_behind(warm_numba):
    from sdbd.mesh import mesh_available

    if not mesh_available():
        pytest.skip("the optional multisphere package is not installed")
    control = python(without_sdbd(*ENGINE_IMPORTS, *MESH_IMPORTS))
    convert = DEPOSIT + "import trimesh\nfrom sdbd.mesh import MeshOptions, convert\nconvert(trimesh.creation.icosphere(), MeshOptions(resolution=20))\n"
    report = python(BEFORE + convert + AFTER)
    _check_nothing_changed(report, control)
    assert not [name for name in report["new"] if "multisphere" in name]
    assert "sdbd.mesh" in report["new"] and "trimesh" in report["new"]


def _engine_copy(tmp_path: Path) -> Path:
    """The engine's sources as the package ``sdbd`` in ``tmp_path`` (without the app: the engine's
    commands are ``sdbd.cli``), with a stale numba cache: cached-kernel files and a stamp of other
    sources."""
    package = tmp_path / "sdbd"
    shutil.copytree(ROOT / "engine", package, ignore=shutil.ignore_patterns("__pycache__"))
    for folder in (package / "__pycache__", package / "descent" / "__pycache__"):
        folder.mkdir()
        (folder / "kernel.f-1.py311.nbi").write_bytes(b"index")
        (folder / "kernel.f-1.py311.1.nbc").write_bytes(b"code")
    (package / "__pycache__" / "kernel-sources.sha256").write_text("0" * 64 + "\n", encoding="ascii")
    return package


def _own_cache_env(tmp_path: Path) -> dict:
    """numba's cache in the package's own __pycache__ (no NUMBA_CACHE_DIR), the copy imported."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(tmp_path)
    env["PYTHONDONTWRITEBYTECODE"] = "1"  # only numba's files in the __pycache__ folders
    return env


def _files(package: Path) -> list[str]:
    return sorted(str(path.relative_to(package)) for path in package.rglob("*") if path.is_file())


IMPORT_THE_KERNELS = """
import json, sys, warnings
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    import sdbd, sdbd.deposition, sdbd.analysis, sdbd.trace
print(json.dumps({"file": sdbd.__file__, "warnings": [(w.category.__name__, str(w.message)) for w in caught]}))
"""


def test_import_removes_no_file_and_warns_of_a_stale_cache(tmp_path):
    package = _engine_copy(tmp_path)
    files = _files(package)
    report = python(IMPORT_THE_KERNELS, cwd=tmp_path, env=_own_cache_env(tmp_path))
    assert Path(report["file"]).parent == package  # the copy, not the installed sdbd
    assert _files(package) == files
    assert [category for category, _ in report["warnings"]] == ["StaleKernelsWarning"]
    assert "4 files" in report["warnings"][0][1] and "prepare_process" in report["warnings"][0][1]


@pytest.mark.slow  # four fresh processes; the dropping itself is quick in test_kernel_cache
def test_prepare_process_and_the_sdbd_command_drop_the_stale_cache(tmp_path):
    package = _engine_copy(tmp_path)
    env = _own_cache_env(tmp_path)
    cached = [name for name in _files(package) if name.endswith((".nbi", ".nbc"))]
    assert len(cached) == 4
    script = "import json; from sdbd.startup import prepare_process; prepare_process(); print(json.dumps(0))"
    python(script, cwd=tmp_path, env=env)
    assert not [name for name in _files(package) if name.endswith((".nbi", ".nbc"))]
    report = python(IMPORT_THE_KERNELS, cwd=tmp_path, env=env)
    assert report["warnings"] == []  # the stamp now names these sources
    package = _engine_copy(tmp_path / "again")
    script = "import json; from sdbd.cli import main; print(json.dumps(main(['analyze', 'missing.txt'])))"
    assert python(script, cwd=tmp_path / "again", env=_own_cache_env(tmp_path / "again")) == 2
    assert not [name for name in _files(package) if name.endswith((".nbi", ".nbc"))]


DEPOSIT_COMMAND = """
from sdbd.app.cli import main
extra = {"code": main(["deposit", "0.01", "1", "3", "1", "3", "1", "t", "--quiet"])}
"""
COMMAND = BEFORE + DEPOSIT_COMMAND + AFTER

#: after the command: what it left, then SciPy's own BLAS and numba's np.dot in the same process
BLAS_STILL_WORKS = """
import json, sys
import numba.np.arraymath
extra |= {"scipy_linalg": "scipy.linalg" in sys.modules, "have_blas": numba.np.arraymath._HAVE_BLAS}
import numpy as np, numba, scipy.linalg

@numba.njit
def product(a, b):
    return np.dot(a, b)

print(json.dumps({**extra, "det": scipy.linalg.det([[1.0, 2.0], [3.0, 4.0]]), "dot": product(np.ones(3), np.ones(3))}))
"""


@pytest.mark.slow  # three fresh processes
def test_the_sdbd_command_skips_numbas_blas_probe(tmp_path, warm_numba, tools):
    """numba's BLAS probe would import all of scipy.linalg (0.3-0.5 s of every start); the command
    owns its process and skips it. SciPy and numba's own BLAS (np.dot) still work afterwards."""
    pytest.importorskip("scipy")
    shutil.copy(tools.REFERENCE_INPUT, tmp_path / "input")
    report = python(DEPOSIT_COMMAND + BLAS_STILL_WORKS, cwd=tmp_path)
    assert (report["scipy_linalg"], report["have_blas"]) == (False, False)
    assert report["code"] == 0 and report["det"] == pytest.approx(-2.0) and report["dot"] == 3.0
    # the control: with numba's array functions loaded first, the probe runs as usual
    first = python("import numba.np.arraymath\n" + COMMAND, cwd=tmp_path)
    assert (first["scipy_linalg"], first["have_blas"]) == (True, True)


def test_the_blas_probe_refusal_holds_only_in_its_own_thread(tmp_path, monkeypatch):
    """While numba's BLAS probe runs, another thread importing scipy.linalg gets it as usual."""
    from sdbd.startup import _RefusedInThisThread

    (tmp_path / "refused_probe_module.py").write_text("VALUE = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    refuse = _RefusedInThisThread(("refused_probe_module",))
    monkeypatch.setattr(sys, "meta_path", [refuse, *sys.meta_path])
    seen = {}

    def other_thread() -> None:
        seen["value"] = importlib.import_module("refused_probe_module").VALUE

    try:
        with pytest.raises(ModuleNotFoundError, match="uses no BLAS"):
            importlib.import_module("refused_probe_module")
        worker = threading.Thread(target=other_thread)
        worker.start()
        worker.join()
        assert seen == {"value": 1}
    finally:
        sys.modules.pop("refused_probe_module", None)


def test_an_inner_kernel_called_from_python_raises_instead_of_crashing():
    """numba would jump to the missing Python wrapper (a segmentation fault: the control)."""
    script = """
        import json
        from sdbd.geometry import unit
        try:
            unit((3.0, 0.0, 4.0))
        except TypeError as error:
            print(json.dumps(str(error)))
    """
    assert "sdbd.geometry.unit is an inner kernel" in python(script)
    control = "from numba import njit\nf = njit(no_cpython_wrapper=True)(lambda x: x + 1)\nf(1)\n"
    assert subprocess.run([sys.executable, "-c", control], capture_output=True, timeout=120).returncode < 0


def test_a_helper_is_compiled_with_njits_options_and_cached():
    from numba import njit

    from sdbd.jit import HELPER_OPTIONS, HelperDispatcher, helper

    def function(x):
        return x + 1

    compiled = helper(function)
    assert isinstance(compiled, HelperDispatcher) and compiled.py_func is function
    assert compiled.targetoptions == njit(no_cpython_wrapper=True, no_cfunc_wrapper=True)(function).targetoptions
    assert compiled.targetoptions == HELPER_OPTIONS
    assert type(compiled._cache).__name__ == "FunctionCache"  # as njit(cache=True) makes it
