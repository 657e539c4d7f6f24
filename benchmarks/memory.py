"""Bytes of memory per fixed sphere beyond a fixed base, of whole `sdbd deposit` processes.

    python benchmarks/memory.py [--repeats 2] [--quick] [--original] [--cases ...]

Peak resident set size (``os.wait4``) of `sdbd deposit` runs at two pile sizes; the bytes per
fixed sphere are the difference of the peaks over the difference of the sphere counts (read from
the positions file, or the pile file), and the base is what is left at zero spheres; the peak
per sphere of the larger run and the peak extrapolated to 10⁸ spheres (base + 10⁸ x bytes per
sphere; the goal of issue 19 is at most 100 B a sphere there) follow. Cases: spheres (one sphere
a particle), spiky n = 3 (13), a 50/50 spiky n = 3 / cube n = 3 mixture (13 or 26; sdbd only),
and spheres written to a pile file alone (``--pile FILE --no-positions``, how a 10⁸-sphere pile
is run; 10⁶ and 10⁷ spheres, ~3 and ~30 minutes of CPU, ~0.1 and ~1 GB). ``--original`` measures
the original program the same way.
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np

from _process import deposit_arguments, measure, original_command, sdbd_command, work_folder
from polydisperse import MIXTURE, spheres_written

# label, shape, n, sdbd's extra options, (small, large) particle counts, quick counts
CASES = [
    ("spheres", "spheres", 1, [], (100_000, 1_000_000), (20_000, 200_000)),
    ("spiky", "spiky", 3, [], (2000, 20_000), (500, 5000)),
    ("spiky/cube mixture", "spiky", 3, MIXTURE, (2000, 20_000), (500, 5000)),
    ("spheres, pile file alone", "spheres", 1, ["--pile", "pile.npz", "--no-positions"],
     (1_000_000, 10_000_000), (20_000, 200_000)),
]
PILE_FILE_SPHERES = 10**8
"""The pile the extrapolation is for."""


def peak(command_of, shape: str, n: int, count: int, repeats: int, folder, extra) -> tuple[float, int]:
    """Median peak resident bytes of ``repeats`` runs, and the spheres of the pile."""
    tag = f"m{count}"
    peaks = [measure(command_of(deposit_arguments(shape, n, count, tag=tag)) + extra, folder).peak_mb * 1e6
             for _ in range(repeats)]
    if "--pile" in extra:
        with np.load(folder / extra[extra.index("--pile") + 1]) as pile:
            return statistics.median(peaks), len(pile["radii"])
    return statistics.median(peaks), spheres_written(folder, tag)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2, help="runs per size (median; default 2)")
    parser.add_argument("--quick", action="store_true", help="piles 5x smaller")
    parser.add_argument("--original", action="store_true", help="also the original program")
    parser.add_argument("--cases", nargs="*", default=[case[0] for case in CASES], help="spheres, spiky, 'spiky/cube mixture' (default all)")
    args = parser.parse_args()
    programs = [("sdbd", sdbd_command)] + ([("original", original_command)] if args.original else [])
    folder = work_folder()
    measure(sdbd_command(deposit_arguments("spiky", 3, 20, tag="warm")), folder)  # numba cache filled
    print("| program | case | spheres (small, large) | peak MB (small, large) | bytes per fixed sphere | base MB | "
          "peak bytes per sphere (large) | peak at 10⁸ spheres, per sphere |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for label, shape, n, extra, full, quick in CASES:
        if label not in args.cases:
            continue
        small, large = quick if args.quick else full
        for name, command_of in programs:
            if extra and name == "original":
                continue
            low, low_spheres = peak(command_of, shape, n, small, args.repeats, folder, extra)
            high, high_spheres = peak(command_of, shape, n, large, args.repeats, folder, extra)
            spheres = (low_spheres, high_spheres)
            per_sphere = (high - low) / (spheres[1] - spheres[0])
            base = low - per_sphere * spheres[0]
            print(
                f"| {name} | {label} | {spheres[0]}, {spheres[1]} | {low / 1e6:.0f}, {high / 1e6:.0f} | "
                f"{per_sphere:.0f} | {base / 1e6:.0f} | {high / spheres[1]:.0f} | "
                f"{(base + per_sphere * PILE_FILE_SPHERES) / 1e9:.1f} GB, {per_sphere + base / PILE_FILE_SPHERES:.0f} B |",
                flush=True,
            )


if __name__ == "__main__":
    main()
