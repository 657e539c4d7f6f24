"""Shared helpers of the command-line tests: run ``sdbd``, read positions files, compare piles.

Test modules get the helpers through the ``tools`` fixture (a namespace of the functions and
paths below) and a warm numba cache through ``warm_numba``.

numba's cache is keyed here on the engine's sources: ``NUMBA_CACHE_DIR`` is set, before anything
imports numba, to a folder named by a hash of every ``engine/**/*.py``, and subprocesses inherit
it. numba itself checks only the time stamp of a kernel's own file, so a kernel compiled against
an older version of a helper in another file could otherwise be loaded and pass a test.
"""

from __future__ import annotations

import gzip
import os
import shutil
import subprocess
import sys
import tempfile
import types
from pathlib import Path

from sdbd.kernel_cache import sources_digest  # imports neither numpy nor numba

os.environ["NUMBA_CACHE_DIR"] = str(Path(tempfile.gettempdir()) / "sdbd-numba-cache" / sources_digest()[:16])

import numpy as np  # noqa: E402
import pytest  # noqa: E402

DATA = Path(__file__).parent / "data"
REFERENCE_INPUT = DATA / "reference_input"
SPHERES_1000 = DATA / "spheres_seed1_N1000.txt.gz"
SPIKY_1000 = DATA / "spiky3_seed1_N1000.txt.gz"
SPIKY_4000 = DATA / "spiky3_dphi0.003_seed1_N4000.txt.gz"
PERIOD = 3000.0  # the reference's cell: nx = ny = 25 cells of dx = dy = 120


def sdbd_command() -> list[str]:
    """The installed console script (beside this interpreter, not a pyenv shim), else ``-m sdbd``."""
    beside = Path(sys.executable).parent / "sdbd"
    if beside.is_file():
        return [str(beside)]
    found = shutil.which("sdbd")
    return [found] if found else [sys.executable, "-m", "sdbd"]


SDBD = sdbd_command()


def run_sdbd(args, cwd, timeout: float = 300) -> subprocess.CompletedProcess:
    """``sdbd ARGS`` as a subprocess in ``cwd``; text output captured."""
    return subprocess.run(
        SDBD + [str(a) for a in args], cwd=cwd, capture_output=True, text=True, timeout=timeout
    )


def popen_sdbd(args, cwd) -> subprocess.Popen:
    return subprocess.Popen(
        SDBD + [str(a) for a in args], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def load_positions(path) -> np.ndarray:
    """A positions file (plain or gzipped) as an (M, 4) array ``x y z R``, read with numpy only."""
    path = Path(path)
    raw = path.read_bytes()
    if raw[:2] == b"\x1f\x8b":
        raw = gzip.decompress(raw)
    text = raw.decode("ascii")
    if not text.strip():
        return np.empty((0, 4))
    return np.loadtxt(text.splitlines(), dtype=np.float64, ndmin=2)


def min_image_deviation(a: np.ndarray, b: np.ndarray, period: float = PERIOD) -> np.ndarray:
    """Per-sphere largest coordinate difference of two (M, >=3) arrays, minimum image in x, y."""
    from . import naive  # scipy: only for the tests that compare piles

    delta = np.array(a[:, :3], dtype=np.float64) - np.array(b[:, :3], dtype=np.float64)
    return np.abs(naive.minimum_image(delta, (period, period))).max(axis=1)


def filling_height(positions: np.ndarray) -> float:
    """Twice the R^3-weighted mean height of the sphere centres (the original's cms value)."""
    weights = positions[:, 3] ** 3
    return float(2.0 * np.sum(weights * positions[:, 2]) / np.sum(weights))


def assert_clean_error(stderr: str, *names: str) -> str:
    """A one-line error message (no traceback) that names every one of ``names``."""
    assert "Traceback" not in stderr, stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, f"expected one line on stderr, got:\n{stderr}"
    for name in names:
        assert name in lines[0], f"{name!r} not named in: {lines[0]}"
    return lines[0]


@pytest.fixture(scope="session")
def warm_numba(tmp_path_factory) -> None:
    """Compile (or load from numba's cache) every kernel once, so timed tests measure the run."""
    directory = tmp_path_factory.mktemp("warm")
    for args in (("0.01", 1, 3, 1, 3, 1, "s"), ("0.01", 1, 1, 0, 3, 1, "p"), ("0.01", 1, 3, 2, 2, 1, "c")):
        result = run_sdbd(["deposit", *args, "--quiet"], directory, timeout=600)
        assert result.returncode == 0, result.stderr


@pytest.fixture(scope="session")
def tools() -> types.SimpleNamespace:
    """The helpers of this file, for test modules (they do not import conftest)."""
    return types.SimpleNamespace(
        DATA=DATA,
        REFERENCE_INPUT=REFERENCE_INPUT,
        SPHERES_1000=SPHERES_1000,
        SPIKY_1000=SPIKY_1000,
        SPIKY_4000=SPIKY_4000,
        PERIOD=PERIOD,
        run=run_sdbd,
        popen=popen_sdbd,
        load_positions=load_positions,
        min_image_deviation=min_image_deviation,
        filling_height=filling_height,
        assert_clean_error=assert_clean_error,
    )


@pytest.fixture(scope="module")
def browser():
    """One headless Chromium (Debian's, software WebGL) for a module of browser tests."""
    from sdbd.app.export import CHROMIUM

    from .browsers import FLAGS

    playwright_api = pytest.importorskip("playwright.sync_api")
    with playwright_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        yield browser
        browser.close()
