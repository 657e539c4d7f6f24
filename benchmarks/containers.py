"""CPU time per particle in a cylinder against the open cell (issue 21: within 1.5x at D = 1200).

    python benchmarks/containers.py [--count 20000] [--diameter 1200] [--shape sphere] [--repeats 3]

Both runs deposit the same particles (same seed, the same draws) on a cell 100 wider than the
container and its walls: the open cell's run drops them over the whole cell, the container's
over its opening, so the piles differ in height. Only `Deposition.run` is timed (process CPU
time, after a warm-up), interleaved, median of the repeats; the walls are built in the
constructor and reported apart.
"""

from __future__ import annotations

import argparse
import statistics
import time

from sdbd import Cell, Config, Deposition
from sdbd.shape_library import sphere, spiky


def timed(config: Config) -> tuple[float, float, int]:
    """(CPU seconds of building the run, CPU seconds of depositing, fixed spheres)."""
    start = time.process_time()
    run = Deposition(config)
    built = time.process_time() - start
    start = time.process_time()
    run.run()
    return built, time.process_time() - start, sum(run.fixed_counts.values())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=20_000)
    parser.add_argument("--diameter", type=float, default=1200.0)
    parser.add_argument("--shape", choices=("sphere", "spiky"), default="sphere")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    shape = sphere() if args.shape == "sphere" else spiky(3)
    cell = Cell.square(args.diameter + 4 * 30 + 100)
    open_cell = Config(shape=shape, count=args.count, seed=1, cell=cell)
    cylinder = Config(shape=shape, count=args.count, seed=1, cell=cell, container=f"cylinder:diameter={args.diameter:g}")
    Deposition(Config(shape=shape, count=5, cell=cell, container=cylinder.container)).run()  # warm-up: load the kernels
    times = {"open": [], "cylinder": []}
    for _ in range(args.repeats):
        for name, config in (("open", open_cell), ("cylinder", cylinder)):
            built, took, fixed = timed(config)
            times[name].append(took)
            print(f"{name:9} built {built:7.3f} s ({fixed} fixed spheres), deposited {1e3 * took / args.count:8.4f} ms/particle")
    ratio = statistics.median(times["cylinder"]) / statistics.median(times["open"])
    print(f"cylinder / open cell, median of {args.repeats}: {ratio:.2f}x")


if __name__ == "__main__":
    main()
