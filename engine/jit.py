"""How the engine's kernels are compiled: numba's `njit` for entry points, `helper` for inner kernels.

Every engine module takes ``njit`` from here, so that importing any kernel first loads numba
without its BLAS probe (`_import_numba_without_blas_probe`).

numba compiles every ``@njit`` function with a wrapper that converts Python arguments to native
ones and back, so that it can be called from Python. For the many small functions that only other
kernels call (vector algebra, root solvers, the event rules) that code is never run, yet it was a
quarter of a cold compile (about 3.5 s of 16 s: `benchmarks/jit.py`). `helper` compiles without it.

numba itself would crash the interpreter if such a function were called from Python (it jumps to
the missing wrapper), so a `helper` raises TypeError instead. Entry points called from Python stay
plain ``@njit(cache=True, ...)`` kernels; tests reach a helper through a small kernel of their own
(``tests/compiled.py``), and ``tests/test_packaging.py`` checks that no Python code of the engine
or the app calls one.
"""

from __future__ import annotations

import importlib
import sys

from numba import njit
from numba.core.registry import CPUDispatcher

#: the module numba's BLAS probe imports (with the whole of ``scipy.linalg``)
BLAS_PROBE_MODULE = "scipy.linalg.cython_blas"


def _import_numba_without_blas_probe() -> None:
    """Load numba's array functions with its BLAS probe failing fast.

    On loading its first kernel (compiled or cached) numba imports ``numba.np.arraymath``, which
    checks for a BLAS by importing ``scipy.linalg.cython_blas``: where SciPy is installed that is
    all of ``scipy.linalg``, about 0.3-0.45 s of every start (`benchmarks/jit.py`). The engine's
    kernels use no BLAS (``tests/test_packaging.py``), so the probe is made to find none, as
    without SciPy. The module is blocked only for that import: SciPy stays importable. Left in
    numba: ``np.convolve``/``np.correlate`` compiled later in the same process take numba's loop
    instead of BLAS. Nothing is changed when numba or SciPy's BLAS were loaded before.
    """
    if "numba.np.arraymath" in sys.modules or BLAS_PROBE_MODULE in sys.modules:
        return
    sys.modules[BLAS_PROBE_MODULE] = None  # an import of it raises ImportError at once
    try:
        importlib.import_module("numba.np.arraymath")
    finally:
        if sys.modules.get(BLAS_PROBE_MODULE, "") is None:
            del sys.modules[BLAS_PROBE_MODULE]


_import_numba_without_blas_probe()

__all__ = ["BLAS_PROBE_MODULE", "HELPER_OPTIONS", "HelperDispatcher", "helper", "njit"]

#: numba options of a helper: cached, nopython, no Python or C-callback entry points.
HELPER_OPTIONS = {"cache": True, "no_cpython_wrapper": True, "no_cfunc_wrapper": True}


class HelperDispatcher(CPUDispatcher):
    """A compiled function without a Python entry point: callable from kernels only."""

    def __call__(self, *args, **kwargs):
        raise TypeError(
            f"{self.py_func.__module__}.{self.py_func.__qualname__} is an inner kernel, callable only "
            "from compiled code (engine.jit.helper)"
        )


def helper(function):
    """``@njit`` for a function only other kernels call (see the module docstring)."""
    dispatcher = njit(**HELPER_OPTIONS)(function)
    if isinstance(dispatcher, CPUDispatcher):  # not with NUMBA_DISABLE_JIT (a plain function)
        dispatcher.__class__ = HelperDispatcher
    return dispatcher
