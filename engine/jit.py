"""How the engine's kernels are compiled: numba's `njit` for entry points, `helper` for inner kernels.

numba compiles every ``@njit`` function with a wrapper that converts Python arguments to native
ones and back, so that it can be called from Python. For the many small functions that only other
kernels call (vector algebra, root solvers, the event rules) that code is never run, yet it was a
quarter of a cold compile (about 3.5 s of 16 s: `benchmarks/jit.py`). `helper` compiles without it.

numba itself would crash the interpreter if such a function were called from Python (it jumps to
the missing wrapper), so a `helper` is a `HelperDispatcher`, numba's CPU dispatcher whose call from
Python raises TypeError instead. Entry points called from Python stay plain
``@njit(cache=True, ...)`` kernels; tests reach a helper through a small kernel of their own
(``tests/compiled.py``), and ``tests/test_packaging.py`` checks that no Python code of the engine
or the app calls one.

Importing this module changes nothing in numba (the start-up speed-ups that act on the whole
process are `sdbd.startup`'s); it only warns when numba's cache in the package is stale
(`sdbd.kernel_cache.warn_if_stale`).
"""

from __future__ import annotations

from numba import config, njit
from numba.core.registry import CPUDispatcher

from .kernel_cache import warn_if_stale

__all__ = ["HELPER_OPTIONS", "HelperDispatcher", "helper", "njit"]

warn_if_stale()

#: numba's target options of a helper: those ``njit`` gives (nopython, numba's default bounds
#: checking), without Python or C-callback entry points (``tests/test_packaging.py`` compares them
#: with ``njit``'s own).
HELPER_OPTIONS = {"nopython": True, "boundscheck": None, "no_cpython_wrapper": True, "no_cfunc_wrapper": True}


class HelperDispatcher(CPUDispatcher):
    """A compiled function without a Python entry point: callable from kernels only."""

    def __call__(self, *args, **kwargs):
        raise TypeError(
            f"{self.py_func.__module__}.{self.py_func.__qualname__} is an inner kernel, callable only "
            "from compiled code (sdbd.jit.helper)"
        )


def helper(function):
    """``@njit(cache=True)`` for a function only other kernels call (see the module docstring): a
    `HelperDispatcher` made as ``njit`` makes its dispatcher. With ``NUMBA_DISABLE_JIT`` the
    function itself comes back, as from ``njit``."""
    if config.DISABLE_JIT:
        return function
    dispatcher = HelperDispatcher(function, targetoptions=dict(HELPER_OPTIONS))
    dispatcher.enable_caching()
    return dispatcher
