"""What a process that runs sdbd may do for itself at its start: `prepare_process`.

Importing sdbd changes nothing outside it: no import hook stays installed, no file is removed, and
numba's global state is numba's. Two things make a start quicker or keep numba's cache true, but
they act on the whole process or on files, so only the owner of the process asks for them: the
``sdbd`` command (`sdbd.cli.dispatch`), the sweep's Dask workers (`sdbd.sweep.runner.WarmNumba`),
and a Python user who calls `prepare_process` first thing::

    import sdbd.startup
    sdbd.startup.prepare_process()   # before anything loads a numba kernel

1. numba's BLAS probe is skipped (`skip_blas_probe`). On loading its first kernel numba imports
   ``numba.np.arraymath``, which checks for a BLAS by importing ``scipy.linalg.cython_blas``: where
   SciPy is installed that is all of ``scipy.linalg``, 0.3-0.5 s of every start
   (`benchmarks/jit.py`). The engine's kernels use no BLAS (``tests/test_packaging.py``), so the
   probe is made to find none, as without SciPy. For the rest of the process numba then believes
   there is no BLAS for ``np.convolve``/``np.correlate`` (they take numba's own loop; ``np.dot`` and
   ``np.linalg`` check again when compiled and still work); SciPy itself stays importable.
2. Cached kernels compiled from other sources are removed (`sdbd.kernel_cache.drop_stale_kernels`:
   numba checks only a kernel's own file, so after ``git pull`` in an editable install it would load
   kernels compiled against old helpers). With ``NUMBA_CACHE_DIR`` set the cache is the user's and
   nothing is removed. A plain ``import sdbd`` only warns about such a cache
   (`sdbd.kernel_cache.StaleKernelsWarning`).
"""

from __future__ import annotations

import importlib
import importlib.abc
import os
import sys
import threading

from . import kernel_cache

__all__ = ["BLAS_PROBE_MODULES", "prepare_process", "skip_blas_probe"]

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
            raise ModuleNotFoundError(f"{name} is not needed: sdbd uses no BLAS (sdbd.startup)", name=name)


def skip_blas_probe() -> bool:
    """Load numba's array functions with its BLAS probe finding no BLAS; return whether it was
    skipped (False when ``numba.np.arraymath`` or ``scipy.linalg`` was loaded before: then nothing
    changes). The refusing import finder is in ``sys.meta_path`` only during that one import, and
    refuses ``scipy.linalg`` only in the calling thread."""
    if "numba.np.arraymath" in sys.modules or any(name in sys.modules for name in BLAS_PROBE_MODULES):
        return False
    refuse = _RefusedInThisThread(BLAS_PROBE_MODULES)
    sys.meta_path.insert(0, refuse)
    try:
        importlib.import_module("numba.np.arraymath")
    finally:
        sys.meta_path.remove(refuse)
    return True


def prepare_process() -> None:
    """Drop stale cached kernels (without ``NUMBA_CACHE_DIR``) and skip numba's BLAS probe, for a
    process that runs sdbd and nothing that needs numba's BLAS check (see the module docstring).
    Call it before anything loads a numba kernel; later it changes nothing."""
    if not os.environ.get("NUMBA_CACHE_DIR"):
        kernel_cache.drop_stale_kernels()
    skip_blas_probe()
