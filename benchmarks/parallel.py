"""One pile on several threads (`sdbd.descent.speculative`): wall time with 1 and 2 threads, the
fraction of descents done again, and the speed-up the measured counts predict on more cores.

    python benchmarks/parallel.py [--quick] [--repeats 3] [--windows 4] [--cores 8 16 64]

Cases (issue 19): spheres 10⁶ and spiky n = 3 10⁵ in the original's 3000 x 3000 cell, and spheres
in cells of side 1500 and 6000 with the pile as high (the count scaled by the area). Each run is a
fresh process (compiled kernels from numba's cache; a warm-up run first), timed around
`Deposition.run` alone (the draw of the particles is not parallel and not counted).

Columns: wall seconds with 1 and 2 threads (median of ``--repeats``), their ratio; the fraction
of particles descended more than once (``recomputed``: descents over particles, minus 1); and the
predicted speed-up on P cores. The prediction uses counts that do not depend on the machine's
load or speed (`sdbd.descent.speculative.Tally`), taken from a run with P threads of scratch (the
process's numba pool set to P; on a 2-core machine those threads take turns, which changes the
wall time but not the counts): the parallel phases' length in events on P threads
(``critical_events``) plus the events of the descents done serially, plus a cost per round (the
fork and join of the threads, the in-order commits) measured in events from the 2-thread run.
The serial run costs its events; predicted speed-up = serial events / (critical + serial events +
rounds x round cost). It stops paying where the rounds are short (few particles land apart:
small cells, tall particles, a rising top) and where conflicts redo work.

``--windows`` (particles a thread in a round, `sdbd.deposition.WINDOW_PER_THREAD`) lists the
windows to compare; the default is the deposition's own. Do not take figures on a busy machine:
``--quick`` (piles 1000x smaller) only checks that the script runs.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

#: case -> (shape, n, cell side, particles, quick particles)
CASES = {
    "spheres, cell 3000": ("sphere", 1, 3000.0, 1_000_000, 1000),
    "spiky n = 3, cell 3000": ("spiky", 3, 3000.0, 100_000, 100),
    "spheres, cell 1500": ("sphere", 1, 1500.0, 250_000, 250),
    "spheres, cell 6000": ("sphere", 1, 6000.0, 4_000_000, 4000),
}


def child(arguments: list[str]) -> None:
    """Run one deposition in this process and print its figures as JSON (the ``--child`` mode)."""
    shape_name, n, side, count, threads, window = arguments
    import sdbd.deposition
    from sdbd.config import Cell, Config
    from sdbd.deposition import Deposition
    from sdbd.shape_library import sphere, spiky
    from sdbd.startup import prepare_process

    prepare_process()
    shape = sphere() if shape_name == "sphere" else spiky(int(n))
    sdbd.deposition.WINDOW_PER_THREAD = int(window)
    config = Config(shape=shape, count=20, cell=Cell.square(float(side)), threads=int(threads))
    Deposition(config).run()  # kernels loaded, the threads' pool started
    run = Deposition(Config(shape=shape, count=int(count), cell=Cell.square(float(side)), threads=int(threads)))
    wall, cpu = time.perf_counter(), time.process_time()
    run.run()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    tally = {} if run.speculation is None else {k: int(v[0]) for k, v in run.speculation.tally._asdict().items()}
    print(json.dumps({"wall": wall, "cpu": cpu, "events": run.total_events, "settled": run.settled,
                      "redrops": run.redrops, "tally": tally}))


def measure(case: tuple, count: int, threads: int, window: int, pool: int) -> dict:
    shape, n, side, *_ = case
    environment = {**os.environ, "NUMBA_NUM_THREADS": str(pool)}
    command = [sys.executable, __file__, "--child", shape, str(n), str(side), str(count), str(threads), str(window)]
    done = subprocess.run(command, env=environment, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def recomputed(result: dict) -> float:
    tally = result["tally"]
    first_path = result["settled"] - result["redrops"]  # the redropped ones settle on the one-particle path
    return (tally["speculated"] + tally["serial"]) / max(first_path, 1) - 1.0


def predicted(serial_events: int, result: dict, round_cost: float) -> float:
    tally = result["tally"]
    parallel_events = tally["critical_events"] + tally["serial_events"] + tally["rounds"] * round_cost
    return serial_events / parallel_events


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(sys.argv[2:])
        return
    import sdbd.deposition

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="piles 1000x smaller (checks the script, no figures)")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs of each case and thread count (median)")
    parser.add_argument("--windows", type=int, nargs="*", default=[sdbd.deposition.WINDOW_PER_THREAD],
                        help="particles a thread in a round to compare")
    parser.add_argument("--cores", type=int, nargs="*", default=[8, 16, 64], help="core counts to predict")
    parser.add_argument("--cases", nargs="*", default=list(CASES), help="cases by name (default all)")
    args = parser.parse_args()
    cores = os.cpu_count() or 1
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())} ({cores} cores)")
    header = ("| case | N | window | wall 1 thread (s) | wall 2 threads (s) | ratio | recomputed | "
              + " | ".join(f"predicted {p} cores" for p in args.cores) + " |")
    print(header)
    print("|" + " --- |" * (7 + len(args.cores)))
    for name in args.cases:
        case = CASES[name]
        count = case[4] if args.quick else case[3]
        for window in args.windows:
            one = [measure(case, count, 1, window, max(cores, 2)) for _ in range(args.repeats)]
            two = [measure(case, count, 2, window, max(cores, 2)) for _ in range(args.repeats)]
            assert len({r["events"] for r in one + two}) == 1, "the runs differ: not the serial pile"
            wall_one = statistics.median(r["wall"] for r in one)
            wall_two = statistics.median(r["wall"] for r in two)
            events = one[0]["events"]
            per_event = wall_one / events
            # what the 2-thread run took beyond its phases' events: the rounds' fork, join and commits
            tally = two[0]["tally"]
            busy = (tally["critical_events"] + tally["serial_events"]) * per_event
            round_cost = max(wall_two - busy, 0.0) / max(tally["rounds"], 1) / per_event
            speedups = []
            for p in args.cores:
                wide = measure(case, count, p, window, p)
                assert wide["events"] == events, "the runs differ: not the serial pile"
                speedups.append(f"{predicted(events, wide, round_cost):.2f} ({100 * recomputed(wide):.1f} % again)")
            print(f"| {name} | {count} | {window} | {wall_one:.3g} | {wall_two:.3g} | {wall_one / wall_two:.2f} | "
                  f"{100 * recomputed(two[0]):.1f} % | " + " | ".join(speedups) + " |", flush=True)
            print(f"  round cost {round_cost:.1f} events ({round_cost * per_event * 1e6:.1f} µs), "
                  f"{per_event * 1e6:.2f} µs an event; 2 threads: {tally}", flush=True)
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
