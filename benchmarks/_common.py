"""Shared by the benchmark scripts: build a run, time it in CPU seconds, summarise repeats."""

from __future__ import annotations

import statistics
import time

from sdbd.config import Cell, Config
from sdbd.deposition import Deposition
from sdbd.shape_library import cube, sphere, spiky

CASES = {
    # name: (shape factory, its arguments, particles)
    "spheres": (sphere, (), 50_000),
    "spiky3": (spiky, (3,), 4000),
    "cube5": (cube, (5,), 4000),
}


def make_run(case: str, count: int | None = None, seed: int = 1, dphi: float = 0.01) -> Deposition:
    factory, args, default_count = CASES[case]
    return Deposition(Config(shape=factory(*args), count=count or default_count, dphi=dphi, seed=seed, cell=Cell()))


def warm_up() -> None:
    """Compile (or load from the cache) every kernel before anything is timed."""
    make_run("spiky3", count=20).run()


def cpu_seconds(function) -> float:
    start = time.process_time()
    function()
    return time.process_time() - start


def spread(values: list[float]) -> str:
    """Median with min-max of repeated measurements."""
    return f"{statistics.median(values):.4g} (min {min(values):.4g}, max {max(values):.4g}, n={len(values)})"
