"""Numba compile time: cold (empty cache) and cached start-up, each in a fresh process.

    python benchmarks/jit.py [--repeats 3] [--against CHECKOUT] [--cached-only]

Reports the CPU time (user + system; on a shared machine the wall time mostly measures the other
processes) and the wall time of importing the engine + two particles settled by the batch kernel + one
traced on the one-particle path, with an empty ``NUMBA_CACHE_DIR`` (compiles everything) and again
with the filled cache (loads it). For scale, numba's own floor: importing numba and loading one
trivial cached function. Run it with the Python of a user's install (a venv with only the declared
dependencies: numba imports scipy and cffi when it finds them; its BLAS probe, which would import
all of scipy.linalg, the probe skips as the ``sdbd`` command does, `sdbd.startup.prepare_process`,
but numba's floor below still pays it). Python writes
its bytecode cache as on a user's machine, even where ``PYTHONDONTWRITEBYTECODE`` is set (without it
every start compiles the engine's sources again, ~0.05 s).

With ``--against CHECKOUT`` (a work tree of another version, e.g. ``git worktree add --detach
/tmp/old COMMIT``) the same probe runs on that version's engine too, interleaved with this one's, and
the ratios (other / this) are printed: the machine's speed drifts during a day and between days,
so a compile time is compared side by side, never with a figure noted on another day.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from _common import spread

# the checkout's engine/ folder imported by its folder name, so that any version's work tree can be
# probed (the folder is the package sdbd once installed; its modules import each other relatively)
PROBE = """
import time
start, cpu = time.perf_counter(), time.process_time()
try:  # the start as the sdbd command makes it (numba's BLAS probe skipped)
    from engine.startup import prepare_process
except ImportError:  # a version before sdbd.startup: importing its engine skipped the probe
    pass
else:
    prepare_process()
try:
    from engine.config import Config
except ImportError:  # a version from before Config moved out of engine/deposition.py
    from engine.deposition import Config
from engine.deposition import Deposition
from engine.shapes import Shape
run = Deposition(Config(shape=Shape.from_name("spiky", 3), count=3))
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


def timed(cache: str, cwd: Path, probe: str = PROBE) -> tuple[float, float]:
    """(CPU, wall) seconds of the probe in a fresh process run in ``cwd`` (whose ``engine`` it imports)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # Python's bytecode cache as on a user's machine
    out = subprocess.run([sys.executable, "-c", probe], env=env, cwd=cwd, capture_output=True, text=True, check=True)
    cpu, wall = out.stdout.strip().splitlines()[-1].split()
    return float(cpu), float(wall)


def report(name: str, runs: list[tuple[float, float]]) -> None:
    print(f"{name}: CPU s {spread([c for c, _ in runs])}; wall s {spread([w for _, w in runs])}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--against", type=Path, help="a work tree of another version, timed interleaved with this one")
    parser.add_argument("--cached-only", action="store_true",
                        help="only the cached start (each version's cache filled once, before the timed runs)")
    args = parser.parse_args()
    if args.against is not None and not (args.against / "engine" / "__init__.py").is_file():
        parser.error(f"--against: {args.against} holds no engine/__init__.py; give a work tree of sdbd")
    versions = {"this": Path(__file__).resolve().parent.parent}
    if args.against is not None:
        versions[str(args.against)] = args.against.resolve()
    cold = {name: [] for name in versions}
    cached = {name: [] for name in versions}
    floor = []
    with tempfile.TemporaryDirectory() as kept:
        kept_caches = {name: str(Path(kept, f"version{i}")) for i, name in enumerate(versions)}  # --cached-only
        if args.cached_only:
            for name, checkout in versions.items():
                timed(kept_caches[name], cwd=checkout)  # fills that version's cache
        for _ in range(args.repeats):
            for name, checkout in versions.items():
                if args.cached_only:
                    cached[name].append(timed(kept_caches[name], cwd=checkout))
                    continue
                with tempfile.TemporaryDirectory() as cache:
                    cold[name].append(timed(cache, cwd=checkout))
                    cached[name].append(timed(cache, cwd=checkout))
            with tempfile.TemporaryDirectory() as folder:
                Path(folder, "trivial.py").write_text(TRIVIAL)
                timed(folder, Path(folder), FLOOR)  # fills the cache
                floor.append(timed(folder, Path(folder), FLOOR))
    for name in versions:
        label = "" if name == "this" else f"{name}: "
        if not args.cached_only:
            report(f"{label}cold start (compile every kernel)", cold[name])
        report(f"{label}cached start (load compiled kernels)", cached[name])
        above = [c - f for (c, _), (f, _) in zip(cached[name], floor)]
        print(f"{label}engine above numba's floor, cached (CPU s, pairwise): {spread(above)}")
    report("numba's floor (import numba, load one trivial cached function)", floor)
    if args.against is not None:
        for kind, runs in (("cold", cold), ("cached", cached)):
            if runs["this"]:
                ratios = [t / m for (m, _), (t, _) in zip(runs["this"], runs[str(args.against)])]
                print(f"{kind} start, CPU of {args.against} / this (pairwise): {spread(ratios)}")


if __name__ == "__main__":
    main()
