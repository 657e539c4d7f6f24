"""phi(r) of single spheres (d = 60) poured into cylinders of D/d = 5, 10, 20: the figure and the
table of docs/containers.md.

    python docs/container_profiles.py [--height 20] [--seeds 1]

Each pile is about --height diameters high (the count from the cylinder's area at phi 0.58); the
profile is taken over the bulk slab (2 d above the floor to 3 d below the filling height).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from sdbd import Cell, Config, Deposition
from sdbd.analysis import analyse
from sdbd.analysis.container import deposited, radial_profile
from sdbd.shape_library import sphere

RATIOS = (5, 10, 20)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--height", type=float, default=20.0, help="pile height in diameters")
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--out", default=str(Path(__file__).with_name("container_phi.png")))
    args = parser.parse_args()
    from matplotlib.figure import Figure

    figure = Figure(figsize=(7, 4.5), layout="constrained")
    axes = figure.add_subplot()
    print("| D/d | particles | seeds | mean phi | core phi (> 4 d from the wall) |")
    print("| --- | --- | --- | --- | --- |")
    for ratio in RATIOS:
        diameter = 60.0 * ratio
        count = int(args.height * 60 * math.pi * diameter**2 / 4 * 0.58 / (4 / 3 * math.pi * 30**3))
        profiles = []
        for seed in range(1, args.seeds + 1):
            config = Config(shape=sphere(), count=count, seed=seed, cell=Cell.square(diameter + 400),
                            container=f"cylinder:diameter={diameter:g}")
            run = Deposition(config)
            run.run()
            packing = deposited(run.packing())
            bulk = analyse(packing).bulk
            profiles.append(radial_profile(packing, "cylinder", (diameter / 2, diameter / 2), bulk.lower, bulk.upper, 60.0))
        phi = np.mean([p.phi for p in profiles], axis=0)
        mean = np.mean([p.mean_phi for p in profiles])
        core = np.mean([p.core_phi for p in profiles])
        axes.plot(profiles[0].distance / 60.0, phi, label=f"D/d = {ratio}: mean {mean:.3f}")
        print(f"| {ratio} | {count} | {args.seeds} | {mean:.4f} | {core:.4f} |")
    axes.set(xlabel="distance from the wall / d", ylabel="packing fraction phi", xlim=(0, 6),
             title="spheres in a cylinder: phi(r) over the bulk slab")
    axes.legend()
    figure.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
