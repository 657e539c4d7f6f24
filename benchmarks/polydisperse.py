"""Polydisperse and mixed piles against one-shape piles, side by side: marginal CPU per particle
and bytes per sphere of whole `sdbd deposit` processes.

    python benchmarks/polydisperse.py [--repeats 3] [--quick]

Groups, each run at two particle counts: spheres against lognormal(1, 0.2) spheres; spiky n = 3,
cube n = 3 and their 50/50 mixture (``--species spiky:n=3 0.5 --species cube:n=3 0.5``). Every
run is a fresh process in a folder of its own (the original's 3000 x 3000 cell), the runs of a
group interleaved repeat after repeat (the order rotating), so a busy machine slows them alike.
The marginal CPU per particle is the difference of the median CPU seconds at the two counts over
the difference of the counts (start-up cancels); bytes per sphere likewise from the peak
resident memory and the spheres in the positions file. The last case of a group is compared
with the others: its CPU with the slowest of them (lognormal spheres with spheres, the mixture
with the slower of its species), its bytes per sphere with each.
Goals (issue 19): lognormal within 1.3x of monodisperse spheres, the mixture within 1.3x of the
slower species, its bytes per sphere within 1.5x of a one-shape pile.
"""

from __future__ import annotations

import argparse
import os
import statistics

from _process import deposit_arguments, measure, sdbd_command, work_folder

MIXTURE = ["--species", "spiky:n=3", "0.5", "--species", "cube:n=3", "0.5"]
#: group -> [(label, shape, n, extra options)], (small, large) counts, quick counts
GROUPS = {
    "spheres": ([("spheres", "spheres", 1, []),
                 ("lognormal(1, 0.2) spheres", "spheres", 1, ["--size-distribution", "lognormal(1,0.2)"])],
                (20_000, 60_000), (4000, 12_000)),
    "clusters": ([("spiky n = 3", "spiky", 3, []), ("cube n = 3", "cube", 3, []),
                  ("spiky/cube 50/50", "spiky", 3, MIXTURE)],
                 (2000, 6000), (300, 900)),
}


def spheres_written(folder, tag: str) -> int:
    with open(folder / "positions" / f"positions{tag}", "rb") as handle:
        return sum(chunk.count(b"\n") for chunk in iter(lambda: handle.read(1 << 20), b""))


def run_group(cases, counts, repeats: int) -> None:
    folder = work_folder()
    cpu = {(c[0], n): [] for c in cases for n in counts}
    peak = {(c[0], n): [] for c in cases for n in counts}
    spheres = {}
    for repeat in range(repeats):
        order = cases[repeat % len(cases):] + cases[: repeat % len(cases)]
        for count in counts:
            for label, shape, n, extra in order:
                tag = f"p{count}"
                usage = measure(sdbd_command(deposit_arguments(shape, n, count, tag=tag)) + extra, folder)
                cpu[label, count].append(usage.cpu)
                peak[label, count].append(usage.peak_mb * 1e6)
                spheres[label, count] = spheres_written(folder, tag)
                print(f"  repeat {repeat + 1}: {label}, N = {count}: {usage.cpu:.2f} s CPU, "
                      f"{usage.peak_mb:.0f} MB", flush=True)
    small, large = counts
    marginal, per_sphere = {}, {}
    for label, *_ in cases:
        marginal[label] = 1e6 * (statistics.median(cpu[label, large]) - statistics.median(cpu[label, small])) / (large - small)
        per_sphere[label] = (statistics.median(peak[label, large]) - statistics.median(peak[label, small])) / (
            spheres[label, large] - spheres[label, small])
    print()
    print(f"| case | spheres at N = {small}, {large} | marginal CPU µs per particle | ratio | bytes per sphere | ratio |")
    print("| --- | --- | --- | --- | --- | --- |")
    # the last case of a group against the slowest of the others (spheres; the mixture's species)
    reference = max(cases[:-1], key=lambda c: marginal[c[0]])[0]
    for label, *_ in cases:
        ratios = ("—", "—")
        if label == cases[-1][0]:
            ratios = (f"{marginal[label] / marginal[reference]:.2f} (to {reference})",
                      ", ".join(f"{per_sphere[label] / per_sphere[c[0]]:.2f} (to {c[0]})" for c in cases[:-1]))
        print(f"| {label} | {spheres[label, small]}, {spheres[label, large]} | {marginal[label]:.1f} | "
              f"{ratios[0]} | {per_sphere[label]:.0f} | {ratios[1]} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs of each case and count (median; default 3)")
    parser.add_argument("--quick", action="store_true", help="piles 5x smaller (for a correctness run)")
    parser.add_argument("--groups", nargs="*", default=list(GROUPS), help="spheres, clusters (default both)")
    args = parser.parse_args()
    measure(sdbd_command(deposit_arguments("spiky", 3, 20, tag="warm")), work_folder())  # numba cache filled
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())} ({os.cpu_count()} cores)")
    for name in args.groups:
        cases, counts, quick = GROUPS[name]
        print(f"\n{name}:")
        run_group(cases, quick if args.quick else counts, args.repeats)
    print(f"\nload average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
