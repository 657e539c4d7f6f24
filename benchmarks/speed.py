"""CPU milliseconds per deposited particle of the deposition loop alone, in this process.

    python benchmarks/speed.py [--repeats 3]

Each case runs in a fresh deposition (particles drawn first, not timed); the deposition loop is
timed with process CPU time (user + system). For sdbd against the original, whole processes side
by side, see `versus_original.py`.
"""

from __future__ import annotations

import argparse
import resource

from _common import CASES, cpu_seconds, make_run, spread, warm_up


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cases", nargs="*", default=list(CASES))
    args = parser.parse_args()
    warm_up()
    print(f"{'case':8} {'N':>7}  ms/particle: median (min, max)")
    for case in args.cases:
        *_, count = CASES[case]
        per_particle = []
        for seed in range(1, args.repeats + 1):
            run = make_run(case, seed=seed)
            per_particle.append(1e3 * cpu_seconds(run.run) / count)
        print(f"{case:8} {count:7d}  {spread(per_particle)}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory of this process: {peak:.0f} MB")


if __name__ == "__main__":
    main()
