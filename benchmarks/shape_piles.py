"""500 particles of each library shape, of a converted mesh (the 90-45-45 ellipsoid at the default
settings), of lognormal polydisperse spheres and of a 50/50 spiky-cube mixture: brute-force overlap
audit, stability of every particle, mixture counts against the binomial error, CPU time.

    python benchmarks/shape_piles.py [--count 500] [--only NAME ...]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import trimesh  # noqa: E402

from sdbd.mesh import from_mesh, mesh_available  # noqa: E402
from tests.shape_piles import check, configurations  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=500)
    parser.add_argument("--only", nargs="*", help="names of the piles to run")
    args = parser.parse_args()
    mesh_shape = None
    if mesh_available():
        ellipsoid = trimesh.creation.icosphere(subdivisions=4)
        ellipsoid.apply_scale([90.0, 45.0, 45.0])
        mesh_shape = from_mesh(ellipsoid, size=60.0)
    configs = configurations(args.count, mesh_shape)
    print(f"{'pile':20s} {'particles':>9s} {'spheres':>8s} {'overlaps':>8s} {'unstable':>8s} {'redrops':>7s} {'on floor':>8s} {'H/2extent':>9s} {'CPU s':>7s}  species")
    for name, config in configs.items():
        if args.only and name not in args.only:
            continue
        began = time.process_time()
        result = check(config)
        seconds = time.process_time() - began
        species = ""
        if "species_counts" in result:
            z = ", ".join(f"{v:+.2f}" for v in result["binomial_z"])
            species = f"counts {result['species_counts']} (z = {z})"
        print(
            f"{name:20s} {result['particles']:9d} {result['spheres']:8d} {len(result['overlaps']):8d} "
            f"{len(result['unstable']):8d} {result['redrops']:7d} {result['on_floor']:8d} {result['layers']:9.2f} "
            f"{seconds:7.1f}  {species}",
            flush=True,
        )


if __name__ == "__main__":
    main()
