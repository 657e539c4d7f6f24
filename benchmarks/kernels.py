"""CPU time of the descent kernels per particle and per event, in windows of a growing pile.

    python benchmarks/kernels.py [--spheres 100000] [--spiky 8000] [--cube 1500] [--windows 4]

Only `Deposition.run` is timed (process CPU time, after a warm-up that loads the compiled kernels),
so the figures are the kernels' own: drawing the particles, start-up and output are not included
(benchmarks/versus_original.py times whole processes). A flat column means the time per particle
does not grow with the pile.
"""

from __future__ import annotations

import argparse
import time

from _common import make_run, warm_up


def windows(case: str, count: int, parts: int) -> None:
    run = make_run(case, count=count)
    run.run(10)  # the first call loads the kernels
    edges = [10 + (count - 10) * i // parts for i in range(parts + 1)]
    for lo, hi in zip(edges[:-1], edges[1:]):
        events = run.total_events
        start = time.process_time()
        run.run(hi - lo)
        took = time.process_time() - start
        events = run.total_events - events
        print(
            f"{case:8} {lo:>8}-{hi:<8} {1e3 * took / (hi - lo):10.4f} ms/particle "
            f"{1e6 * took / max(events, 1):8.3f} us/event  {events / (hi - lo):6.2f} events/particle"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spheres", type=int, default=100_000)
    parser.add_argument("--spiky", type=int, default=8000)
    parser.add_argument("--cube", type=int, default=1500)
    parser.add_argument("--windows", type=int, default=4)
    args = parser.parse_args()
    warm_up()
    for case, count in (("spheres", args.spheres), ("spiky3", args.spiky), ("cube5", args.cube)):
        windows(case, count, args.windows)


if __name__ == "__main__":
    main()
