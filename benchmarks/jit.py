"""Numba compile time: cold (empty cache) and cached start-up, each in a fresh process.

    python benchmarks/jit.py [--repeats 3]

Reports the CPU time (user + system; on a shared machine the wall time mostly measures the other
processes) and the wall time of ``import engine`` + two particles settled by the batch kernel + one
traced on the one-particle path, with an empty ``NUMBA_CACHE_DIR`` (compiles everything) and again
with the filled cache (loads it). For scale, numba's own floor: importing numba and loading one
trivial cached function. Run it with the Python of a user's install (a venv with only the declared
dependencies: numba imports scipy and cffi when it finds them, which adds ~0.3 s). Python writes
its bytecode cache as on a user's machine, even where ``PYTHONDONTWRITEBYTECODE`` is set (without it
every start compiles the engine's sources again, ~0.05 s).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from _common import spread

PROBE = """
import time
start, cpu = time.perf_counter(), time.process_time()
from engine.deposition import Config, Deposition
from engine.shapes import Shape
run = Deposition(Config(shape=Shape.spiky(3), count=3))
run.run(2)
run.trace_next()
print(time.process_time() - cpu, time.perf_counter() - start)
"""


FLOOR = """
import time
start, cpu = time.perf_counter(), time.process_time()
from numba import njit
import trivial
trivial.plus_one(1)
print(time.process_time() - cpu, time.perf_counter() - start)
"""

TRIVIAL = "from numba import njit\n\n@njit(cache=True)\ndef plus_one(x):\n    return x + 1\n"


def timed(cache: str, probe: str = PROBE, cwd: Path = Path(__file__).resolve().parent.parent) -> tuple[float, float]:
    """(CPU, wall) seconds of the probe in a fresh process."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # Python's bytecode cache as on a user's machine
    out = subprocess.run([sys.executable, "-c", probe], env=env, cwd=cwd, capture_output=True, text=True, check=True)
    cpu, wall = out.stdout.strip().splitlines()[-1].split()
    return float(cpu), float(wall)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    cold, cached, floor = [], [], []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as cache:
            cold.append(timed(cache))
            cached.append(timed(cache))
        with tempfile.TemporaryDirectory() as folder:
            Path(folder, "trivial.py").write_text(TRIVIAL)
            timed(folder, FLOOR, Path(folder))  # fills the cache
            floor.append(timed(folder, FLOOR, Path(folder)))
    for name, runs in (("cold start (compile every kernel)", cold), ("cached start (load compiled kernels)", cached),
                       ("numba's floor (import numba, load one trivial cached function)", floor)):
        print(f"{name}: CPU s {spread([c for c, _ in runs])}; wall s {spread([w for _, w in runs])}")


if __name__ == "__main__":
    main()
