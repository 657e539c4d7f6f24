"""Whole `sdbd deposit` processes against the original program, side by side, and sdbd's time per
particle as the pile grows.

    python benchmarks/versus_original.py [--repeats 3] [--million] [--quick] [--no-flatness] [--threads 1 2]

Both programs get the same arguments (``DPHI SEED N PARTICLE COUNT REDROP TAG``), each in a
folder of its own holding the `input` file and empty positions/, details/, cms/ folders. Every
run is a fresh process, so start-up, drawing, the output files and the overlap audit count. The
runs are interleaved (sdbd, then the original, case after case; the order of the two flips every
repeat) so that a busy machine slows both alike. CPU is the child's user + system seconds and
memory its peak resident set size, both from ``os.wait4``. Medians over the repeats, min–max in
brackets; the ratio is original / sdbd of the median CPU.

Flatness: whole sdbd runs of spheres at three sizes; the marginal CPU per particle between two
sizes is the difference of their median CPU over the difference of the sizes.
"""

from __future__ import annotations

import argparse
import os
import statistics

from _process import deposit_arguments, measure, median_range, original_command, sdbd_command, work_folder

CASES = [
    ("spheres, N = 200 000", "spheres", 1, 200_000),
    ("spiky n = 3, N = 10 000", "spiky", 3, 10_000),
    ("cube n = 5, N = 3000", "cube", 5, 3000),
]
QUICK_CASES = [
    ("spheres, N = 20 000", "spheres", 1, 20_000),
    ("spiky n = 3, N = 1000", "spiky", 3, 1000),
    ("cube n = 5, N = 300", "cube", 5, 300),
]
MILLION = ("spheres, N = 10⁶", "spheres", 1, 1_000_000)
FLAT_SIZES = [10_000, 100_000, 1_000_000]
QUICK_FLAT_SIZES = [10_000, 30_000, 100_000]


def side_by_side(cases, repeats: int, threads: list[int]) -> None:
    """Each case with the original and with sdbd on each of ``threads`` (``--threads K``),
    interleaved; CPU and wall ratios (with more than one thread the wall time is the one that
    drops, the CPU adds the threads' waits)."""
    programs = {"original": original_command, **{f"sdbd {k}": _sdbd_on(k) for k in threads}}
    folders = {program: work_folder() for program in programs}
    usage = {(case[0], program): [] for case in cases for program in programs}
    for repeat in range(repeats):
        order = list(programs) if repeat % 2 == 0 else list(reversed(programs))
        for label, shape, n, count in cases:
            for program in order:
                arguments = deposit_arguments(shape, n, count, tag=f"r{repeat}")
                usage[label, program].append(measure(programs[program](arguments), folders[program]))
            print(f"  repeat {repeat + 1}: {label}: " + ", ".join(
                f"{program} {usage[label, program][-1].cpu:.2f} s CPU, {usage[label, program][-1].wall:.2f} s wall"
                for program in programs), flush=True)
    print()
    print(f"CPU and wall seconds and peak memory, median (min–max) of {repeats} interleaved runs; "
          "faster by: the original's median over sdbd's (CPU; wall)")
    print()
    print("| case | program | CPU s | wall s | peak MB | sdbd faster by, CPU | sdbd faster by, wall |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for label, *_ in cases:
        o = usage[label, "original"]
        for program in programs:
            u = usage[label, program]
            cpu_ratio = wall_ratio = ""
            if program != "original":
                cpu_ratio = f"{statistics.median(x.cpu for x in o) / statistics.median(x.cpu for x in u):.2f}×"
                wall_ratio = f"{statistics.median(x.wall for x in o) / statistics.median(x.wall for x in u):.2f}×"
            print(f"| {label} | {program} | {median_range([x.cpu for x in u])} | {median_range([x.wall for x in u])} | "
                  f"{median_range([x.peak_mb for x in u], '.0f')} | {cpu_ratio} | {wall_ratio} |")


def _sdbd_on(threads: int):
    """The sdbd command with ``--threads threads``."""
    return lambda arguments: sdbd_command([*arguments, "--threads", str(threads)])


def flatness(sizes, repeats: int) -> None:
    folder = work_folder()
    cpu = {size: [] for size in sizes}
    for repeat in range(repeats):
        for size in sizes:
            cpu[size].append(measure(sdbd_command(deposit_arguments("spheres", 1, size, tag="flat")), folder).cpu)
        print(f"  repeat {repeat + 1}: " + ", ".join(f"N = {s}: {cpu[s][-1]:.2f} s" for s in sizes), flush=True)
    print()
    print(f"sdbd spheres, whole processes, CPU ms per particle (median of {repeats})")
    print()
    print("| N | CPU s | ms per particle, whole run | marginal ms per particle from the previous N |")
    print("| --- | --- | --- | --- |")
    medians = {size: statistics.median(values) for size, values in cpu.items()}
    marginals = []
    for k, size in enumerate(sizes):
        marginal = ""
        if k:
            previous = sizes[k - 1]
            marginals.append(1e3 * (medians[size] - medians[previous]) / (size - previous))
            marginal = f"{marginals[-1]:.4f} ({previous}→{size})"
        print(f"| {size} | {median_range(cpu[size])} | {1e3 * medians[size] / size:.4f} | {marginal} |")
    if len(marginals) > 1:
        print(f"\nlast marginal / first marginal: {marginals[-1] / marginals[0]:.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs of each program and case (default 3)")
    parser.add_argument("--million", action="store_true", help="also spheres N = 10^6 side by side (~5 min a repeat)")
    parser.add_argument("--quick", action="store_true", help="cases 10x smaller, flatness up to N = 10^5")
    parser.add_argument("--no-flatness", action="store_true", help="skip the time-per-particle runs")
    parser.add_argument("--no-side-by-side", action="store_true", help="only the time-per-particle runs")
    parser.add_argument("--threads", type=int, nargs="+", default=[1], help="sdbd's --threads, one column each (default 1)")
    args = parser.parse_args()
    warm = work_folder()
    measure(sdbd_command(deposit_arguments("spiky", 3, 20, tag="warm")), warm)  # numba cache filled
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())} ({os.cpu_count()} cores)")
    if not args.no_side_by_side:
        cases = list(QUICK_CASES if args.quick else CASES) + ([MILLION] if args.million else [])
        side_by_side(cases, args.repeats, args.threads)
    if not args.no_flatness:
        print()
        flatness(QUICK_FLAT_SIZES if args.quick else FLAT_SIZES, args.repeats)
    print(f"\nload average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
