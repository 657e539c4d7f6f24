"""One case on a worker: the deposition `sdbd deposit` makes, then its figures.

`run_case` is the Dask task. It never raises for a failing case: the error comes back in the
`Outcome` so the sweep records it and goes on. The pile comes back as a `Packing` and the client
writes the case folder (`sdbd.sweep.store`), so workers need no shared filesystem.
"""

from __future__ import annotations

import os
import socket
import time
import traceback
from dataclasses import dataclass, field
from importlib import metadata

from ..analysis import summarize
from ..config import Config
from ..deposition import Deposition
from ..packing import Packing
from ..shape_library import sphere, spiky


def sdbd_version() -> str:
    """The installed sdbd version ("unknown" when run from a source tree that is not installed)."""
    try:
        return metadata.version("sdbd")
    except metadata.PackageNotFoundError:
        return "unknown"


@dataclass
class Outcome:
    """What a case produced: the pile and its figures, or the error that stopped it."""

    status: str  # "done" or "failed"
    packing: Packing | None = None
    figures: dict = field(default_factory=dict)
    run: dict = field(default_factory=dict)
    error: str | None = None
    traceback: str | None = None


def deposit(config: Config) -> Deposition:
    """The whole run, as `sdbd deposit` does it (same configuration, same pile, bit for bit)."""
    deposition = Deposition(config)
    deposition.run()
    return deposition


def run_case(config: Config) -> Outcome:
    """Deposit and analyse one case; CPU seconds are those of this thread (one case per thread)."""
    wall, cpu = time.perf_counter(), time.thread_time()
    where = {"host": socket.gethostname(), "pid": os.getpid(), "sdbd_version": sdbd_version()}
    try:
        deposition = deposit(config)
        deposited = time.perf_counter()
        packing = deposition.packing()
        figures = summarize(packing)
    except Exception as error:  # recorded with the case; the sweep goes on
        return Outcome(
            "failed",
            run={**where, "wall_seconds": time.perf_counter() - wall, "cpu_seconds": time.thread_time() - cpu},
            error=f"{type(error).__name__}: {error}",
            traceback=traceback.format_exc(),
        )
    settled = max(deposition.settled, 1)
    run = {
        **where,
        "events_per_particle": deposition.total_events / settled,
        "redrops": deposition.redrops,
        "deposition_seconds": deposited - wall,
        "wall_seconds": time.perf_counter() - wall,
        "cpu_seconds": time.thread_time() - cpu,
    }
    return Outcome("done", packing=packing, figures=figures, run=run)


def warm_up() -> float:
    """Compile the numba kernels, or load them from numba's cache, with two tiny runs and their
    analysis (every kernel a case calls); returns the seconds it took."""
    start = time.perf_counter()
    for shape in (sphere(), spiky(2)):
        summarize(deposit(Config(shape=shape, count=3, seed=1)).packing())
    return time.perf_counter() - start
