"""Bulk packing fractions against the original's: spheres 0.5817 +- 0.003 (N = 50 000) and spiky
n = 3 0.166 +- 0.002 (N = 4000), seeds 1-3; slab as in the reference README.

    python benchmarks/packing_fraction.py [--spheres 50000] [--spiky 4000] [--seeds 1 2 3]
"""

from __future__ import annotations

import argparse
import statistics

from _common import make_run, warm_up

from sdbd.analysis import bulk_phi, contacts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spheres", type=int, default=50_000)
    parser.add_argument("--spiky", type=int, default=4000)
    parser.add_argument("--seeds", type=int, nargs="*", default=[1, 2, 3])
    args = parser.parse_args()
    warm_up()
    for case, count, size, reference in (("spheres", args.spheres, 60.0, 0.5817), ("spiky3", args.spiky, 300.0, 0.166)):
        values = []
        for seed in args.seeds:
            run = make_run(case, count=count, seed=seed)
            run.run()
            packing = run.packing()
            bulk = bulk_phi(packing, size)
            touching = contacts(packing)
            values.append(bulk.value)
            print(
                f"{case} N={count} seed={seed}: H = {packing.filling_height():.1f}, bulk phi = "
                f"{bulk.value:.4f} +- {bulk.error:.4f} (slab {bulk.lower:.0f}-{bulk.upper:.0f}), "
                f"contacts per particle {touching.mean_contacts:.3f}, "
                f"{run.total_events / count:.2f} events per particle, {run.redrops} redrops"
            )
        print(f"{case}: mean bulk phi {statistics.mean(values):.4f} over seeds {args.seeds} (original {reference})")


if __name__ == "__main__":
    main()
