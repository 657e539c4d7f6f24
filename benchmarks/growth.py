"""How the time per particle grows with the pile: spiky n = 3 up to N = 16 000, timed in windows.

    python benchmarks/growth.py [--count 16000]
"""

from __future__ import annotations

import argparse
import time

from _common import make_run, warm_up


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=16_000)
    args = parser.parse_args()
    warm_up()
    run = make_run("spiky3", count=args.count)
    edges = [0, 250, 1000, 4000, 16_000, 64_000]
    edges = [e for e in edges if e < args.count] + [args.count]
    print(f"{'particles':>15}  {'ms/particle in window':>22}  {'whole-run average':>18}")
    total = 0.0
    for lo, hi in zip(edges[:-1], edges[1:]):
        start = time.process_time()
        run.run(hi - lo)
        window = time.process_time() - start
        total += window
        print(f"{lo:>7}-{hi:<7}  {1e3 * window / (hi - lo):22.3f}  {1e3 * total / hi:18.3f}")


if __name__ == "__main__":
    main()
