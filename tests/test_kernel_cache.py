"""numba's cache is dropped when any engine source changes (`sdbd.kernel_cache`, by the process's
owner: `sdbd.startup.prepare_process`): numba itself would load a kernel compiled against an older
helper of another file. Importing the kernels only warns."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import warnings

import pytest

from sdbd.kernel_cache import StaleKernelsWarning, drop_stale_kernels, stale_kernels, warn_if_stale

HELPER = "from numba import njit\n\n@njit(cache=True)\ndef helper():\n    return {value}\n"
KERNEL = "from numba import njit\n\nfrom .helpers import helper\n\n@njit(cache=True)\ndef kernel():\n    return helper()\n"
CALL = textwrap.dedent("""
    import sys
    from pathlib import Path
    sys.path.insert(0, sys.argv[1])
    from sdbd.kernel_cache import drop_stale_kernels
    package = Path(sys.argv[1]) / "toy"
    if sys.argv[2] == "keyed":
        drop_stale_kernels(package, package / "__pycache__" / "kernel-sources.sha256")
    from toy.kernels import kernel
    print(kernel())
""")


def _toy(tmp_path, value):
    package = tmp_path / "toy"
    package.mkdir(exist_ok=True)
    (package / "__init__.py").write_text("")
    (package / "helpers.py").write_text(HELPER.format(value=value))
    (package / "kernels.py").write_text(KERNEL)


def _call(tmp_path, mode):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}  # numba's in-tree cache
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path)] + sys.path)
    out = subprocess.run([sys.executable, "-c", CALL, str(tmp_path), mode], env=env,
                         capture_output=True, text=True, check=True)
    return int(out.stdout.split()[-1])


@pytest.mark.slow  # numba compiles in two fresh processes
def test_numba_alone_loads_a_kernel_compiled_against_an_old_helper(tmp_path):
    """The defect the module exists for (if numba ever checks the callees itself, this fails and
    `sdbd.kernel_cache` can go)."""
    _toy(tmp_path, 1)
    assert _call(tmp_path, "plain") == 1
    _toy(tmp_path, 2)
    assert _call(tmp_path, "plain") == 1  # stale


@pytest.mark.slow  # numba compiles in two fresh processes
def test_a_changed_helper_is_recompiled_into_the_kernel(tmp_path):
    _toy(tmp_path, 1)
    assert _call(tmp_path, "keyed") == 1
    _toy(tmp_path, 2)
    assert _call(tmp_path, "keyed") == 2


def test_only_cached_kernels_are_removed_and_only_when_the_sources_change(tmp_path):
    package = tmp_path / "package"
    (package / "sub" / "__pycache__").mkdir(parents=True)
    (package / "__pycache__").mkdir()
    (package / "a.py").write_text("x = 1\n")
    (package / "sub" / "b.py").write_text("y = 1\n")
    cached = [package / "__pycache__" / "a.f-1.py311.nbi", package / "sub" / "__pycache__" / "b.g-3.py311.1.nbc"]
    bytecode = package / "__pycache__" / "a.cpython-311.pyc"
    for path in cached + [bytecode]:
        path.write_bytes(b"x")
    stamp = package / "__pycache__" / "kernel-sources.sha256"
    assert drop_stale_kernels(package, stamp) == 2  # no stamp yet: the cache's origin is unknown
    assert bytecode.exists() and not any(path.exists() for path in cached)
    for path in cached:
        path.write_bytes(b"x")
    assert drop_stale_kernels(package, stamp) == 0  # unchanged sources
    assert all(path.exists() for path in cached)
    (package / "sub" / "b.py").write_text("y = 2\n")
    assert drop_stale_kernels(package, stamp) == 2
    assert drop_stale_kernels(package / "missing", stamp) == 0  # never raises


def test_a_stale_cache_is_found_and_warned_of_without_removing_anything(tmp_path, monkeypatch):
    package = tmp_path / "package"
    (package / "__pycache__").mkdir(parents=True)
    (package / "a.py").write_text("x = 1\n")
    cached = package / "__pycache__" / "a.f-1.py311.nbi"
    cached.write_bytes(b"x")
    stamp = package / "__pycache__" / "kernel-sources.sha256"
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    assert stale_kernels(package, stamp) == [cached]  # no stamp: the cache's origin is unknown
    with pytest.warns(StaleKernelsWarning, match="1 files under"):
        warn_if_stale(package, stamp)
    assert cached.exists() and not stamp.exists()
    drop_stale_kernels(package, stamp)
    cached.write_bytes(b"x")  # compiled from the recorded sources
    assert stale_kernels(package, stamp) == []
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warn_if_stale(package, stamp)
    (package / "a.py").write_text("x = 2\n")
    assert stale_kernels(package, stamp) == [cached]
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "elsewhere"))  # the user's cache: not checked
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warn_if_stale(package, stamp)
    assert stale_kernels(package / "missing", stamp) == []  # never raises
