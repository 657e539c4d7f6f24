"""How the engine's inner kernels are compiled: `helper`, for functions only kernels call.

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

from numba import njit
from numba.core.registry import CPUDispatcher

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
