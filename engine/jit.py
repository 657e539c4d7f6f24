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
import importlib.abc
import sys
import threading

from numba import njit
from numba.core.registry import CPUDispatcher

__all__ = ["BLAS_PROBE_MODULES", "HELPER_OPTIONS", "HelperDispatcher", "helper", "njit"]

#: what numba's BLAS probe imports: ``scipy.linalg.cython_blas``, and so all of ``scipy.linalg``
BLAS_PROBE_MODULES = ("scipy.linalg", "scipy.linalg.cython_blas")


class _RefusedInThisThread(importlib.abc.MetaPathFinder):
    """An import finder that refuses ``names`` to the thread that made it (others import as usual)."""

    def __init__(self, names: tuple[str, ...]) -> None:
        self.names = names
        self.thread = threading.get_ident()

    def find_spec(self, name, path=None, target=None):
        """Refuse a listed name in the finder's thread; for any other import find nothing (the
        finders after this one look)."""
        if name in self.names and threading.get_ident() == self.thread:
            raise ModuleNotFoundError(f"{name} is not needed: the engine uses no BLAS (sdbd.jit)", name=name)


def _import_numba_without_blas_probe() -> None:
    """Load numba's array functions with its BLAS probe failing fast.

    On loading its first kernel (compiled or cached) numba imports ``numba.np.arraymath``, which
    checks for a BLAS by importing ``scipy.linalg.cython_blas``: where SciPy is installed that is
    all of ``scipy.linalg``, about 0.3-0.5 s of every start (`benchmarks/jit.py`). The engine's
    kernels use no BLAS (``tests/test_packaging.py``), so the probe is made to find none, as
    without SciPy: for that one import, in this thread only, ``scipy.linalg`` is refused; SciPy
    stays importable. Left in numba: ``np.convolve``/``np.correlate`` compiled later in the same
    process take numba's loop instead of BLAS. Nothing changes when numba's array functions or
    ``scipy.linalg`` were loaded before.
    """
    if "numba.np.arraymath" in sys.modules or any(name in sys.modules for name in BLAS_PROBE_MODULES):
        return
    refuse = _RefusedInThisThread(BLAS_PROBE_MODULES)
    sys.meta_path.insert(0, refuse)
    try:
        importlib.import_module("numba.np.arraymath")
    finally:
        sys.meta_path.remove(refuse)


_import_numba_without_blas_probe()

#: numba options of a helper: cached, nopython, no Python or C-callback entry points.
HELPER_OPTIONS = {"cache": True, "no_cpython_wrapper": True, "no_cfunc_wrapper": True}


class HelperDispatcher(CPUDispatcher):
    """A compiled function without a Python entry point: callable from kernels only."""

    def __call__(self, *args, **kwargs):
        raise TypeError(
            f"{self.py_func.__module__}.{self.py_func.__qualname__} is an inner kernel, callable only "
            "from compiled code (sdbd.jit.helper)"
        )


def helper(function):
    """``@njit`` for a function only other kernels call (see the module docstring)."""
    dispatcher = njit(**HELPER_OPTIONS)(function)
    if isinstance(dispatcher, CPUDispatcher):  # not with NUMBA_DISABLE_JIT (a plain function)
        dispatcher.__class__ = HelperDispatcher
    return dispatcher
