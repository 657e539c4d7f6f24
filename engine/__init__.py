"""sdbd engine: steepest descent ballistic deposition of rigid clusters of spheres.

The public face: configure a run (`Config`, `Shape`, `Cell`; `Species` and `SizeDistribution` for
mixtures and polydispersity), run it (`Deposition`), read what
it made (`Packing`); bad input raises `ConfigError`. Analysis, exports and files live in
`sdbd.analysis`, `sdbd.export` and `sdbd.packing_files`.

Importing sdbd changes nothing outside it; what a process that runs sdbd may do for itself at its
start (skip numba's BLAS probe, drop stale cached kernels) is `sdbd.startup.prepare_process`.
"""

import importlib

from .config import Cell, Config, Tolerances
from .errors import ConfigError

# imported when first used: numpy and numba take a second, and ``sdbd`` (which imports this
# package first) must already handle Ctrl-C by then
_LAZY = {"Deposition": "deposition", "Settled": "results", "Trace": "trace",
         "Packing": "packing", "Shape": "shapes", "SizeDistribution": "mixture", "Species": "mixture"}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "Cell", "Config", "ConfigError", "Deposition", "Packing", "Settled", "Shape", "SizeDistribution",
    "Species", "Tolerances", "Trace",
]
