"""Parameter sweeps: many independent depositions as Dask tasks, one results table, the plots.

::

    from sdbd.sweep import run_sweep
    table = run_sweep("sweep.toml", "out", workers=2)   # a pandas DataFrame, one row per case

`spec` expands a TOML spec into combinations of values, `values` reads each into a case (its
values checked, its `Config`), `identity` names it (what the pile depends on, its folder), `case`
runs one case on a worker (as ``sdbd deposit`` does), `store` writes each case folder atomically,
`table` and `plots` make the outputs, and `runner` puts it on a Dask cluster (local by default).
Dask is imported only by `runner`.
"""

from __future__ import annotations

from .identity import Case
from .spec import expand, load_spec


def __getattr__(name: str):
    if name == "run_sweep":  # imported on first use: it brings in Dask
        from .runner import run_sweep

        return run_sweep
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["Case", "expand", "load_spec", "run_sweep"]
