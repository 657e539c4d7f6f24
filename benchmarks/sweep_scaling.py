"""Scaling of `sdbd sweep`: a 16-case sweep on 1 and 2 local workers, and the per-case overheads.

    python benchmarks/sweep_scaling.py [--repeats 3] [--count 800] [--expansion-only | --first-submission CASES]

Each repeat runs the same 16 cases (spiky n = 3, COUNT particles, seeds 1-16, 1200 x 1200 cell)
into a fresh folder with 1 and then 2 workers (interleaved, so the load of a shared machine hits
both alike) and reports, as median (min, max):

- the whole call's wall time (cluster start, numba cache load on the workers, the cases, the table,
  the plots, cluster stop), the fan-out (from the cluster being up to the plots written) and the
  cases alone (first submission to last case folder written, as the sweep reports it);
- the speed-up 1 worker / 2 workers of each, and the cases in flight (sum of the cases' own wall
  times over the cases phase: how many ran at once on average; it does not depend on how much of
  the cores other jobs take, where the speed-up does);
- the CPU seconds of the cases themselves (their sum: the work to share);
- the engine's start-up on a worker (import + numba cache load, once per worker process), against a
  fresh ``sdbd deposit`` process of one particle (what a shell loop of deposits pays per case);
- the machine's load average during the sweeps (on a shared machine, the noise), and a control:
  the CPU two busy-loop processes get together against one, measured beside each pair of sweeps
  (on an idle 2-core machine 2; on a machine whose cores other jobs take, the speed-up's ceiling);
- the per-case overhead of a sweep: 16 one-particle cases on 1 worker, wall per case, and that
  minus the time spent inside the cases (scheduling, transfer, writing the folder), per case;
- the expansion of a spec of 100 and of 10 000 cases (seeds of one sphere case): the time and
  the Python memory peak until its first case is made, which is what the sweep does before its
  first submission (the same for both: the cases are made as they are submitted), and until all
  are made (``--expansion-only``: this alone, without a cluster);
- ``--first-submission CASES`` alone: `run_sweep` of a CASES-seed spec of a one-sphere case, the
  spec read from its file, up to its first submission (a stand-in client, no cluster: the
  cluster's start does not depend on the number of cases); run it under ``/usr/bin/time -v``
  for the elapsed time and maximum RSS to the first case submitted, e.g.
  ``/usr/bin/time -v python benchmarks/sweep_scaling.py --first-submission 10000``.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from distributed import Client

from sdbd.sweep.runner import _warm_seconds, local_cluster, run_sweep
from sdbd.sweep.spec import expand


_RAN = re.compile(r"ran \d+ cases? in ([0-9.]+) s")  # the sweep's own timing of its cases


def spread(values: list[float], digits: int = 3) -> str:
    return f"{statistics.median(values):.{digits}g} ({min(values):.{digits}g}, {max(values):.{digits}g})"


def sweep_once(spec: dict, workers: int) -> dict:
    """One sweep on a fresh local cluster; wall times of its parts and the cases' own figures."""
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as out:
        began = time.perf_counter()
        cluster = local_cluster(workers, dashboard=None)  # the cluster `sdbd sweep` starts
        client = Client(cluster)
        up = time.perf_counter()
        messages: list[str] = []
        table = run_sweep(spec, Path(out), client=client, progress=False, echo=messages.append)
        swept = time.perf_counter()
        warm = list(client.run(_warm_seconds).values())
        client.close()
        cluster.close()
        ended = time.perf_counter()
    assert (table["status"] == "done").all(), table[["status", "error"]]
    return {
        "total": ended - began,
        "fan_out": swept - up,
        "cases": float(next(m.group(1) for m in map(_RAN.match, messages) if m)),
        "case_cpu": float(table["cpu_seconds"].sum()),
        "case_wall": float(table["wall_seconds"].sum()),
        "warm": warm,
        "load": (load + os.getloadavg()[0]) / 2,
    }


def _spin(seconds: float, queue) -> None:
    end, cpu = time.perf_counter() + seconds, time.process_time()
    while time.perf_counter() < end:
        pass
    queue.put(time.process_time() - cpu)


def cores_obtained(processes: int, seconds: float = 3.0) -> float:
    """Control: the CPU (in cores) that ``processes`` busy loops get together right now."""
    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    loops = [context.Process(target=_spin, args=(seconds, queue)) for _ in range(processes)]
    for loop in loops:
        loop.start()
    for loop in loops:
        loop.join()
    return sum(queue.get() for _ in loops) / seconds


def deposit_process() -> float:
    """Wall time of a fresh ``sdbd deposit`` process settling one sphere (start-up, cache load)."""
    with tempfile.TemporaryDirectory() as folder:
        began = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "sdbd", "deposit", "0.01", "1", "1", "0", "1", "1", "t", "--quiet"],
            cwd=folder, check=True, capture_output=True,
        )
        return time.perf_counter() - began


def expansion(cases: int) -> tuple[float, float, float]:
    """Seconds and Python memory peak (MiB) until the first case of a ``cases``-case spec is
    made (what precedes the first submission), and seconds until all are made."""
    import tracemalloc

    spec = {"grid": {"shape": "sphere", "count": 2, "seed": {"first": 1, "last": cases}}}
    tracemalloc.start()
    began = time.perf_counter()
    stream = iter(expand(spec))
    next(stream)
    first = time.perf_counter() - began
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    for _ in stream:
        pass
    return first, peak, time.perf_counter() - began


def print_expansion() -> None:
    for cases in (100, 10_000):
        first, peak, every = expansion(cases)
        print(f"expansion of {cases} cases: first case made in {first:.3f} s (peak {peak:.1f} MiB), "
              f"all {cases} in {every:.2f} s")


class _StopAtFirstSubmission:
    """A stand-in for the Dask client: no workers; the first submission prints the seconds since
    `run_sweep` was called and the process's peak RSS, then exits."""

    dashboard_link = "none"

    def __init__(self) -> None:
        self.called = time.perf_counter()

    def register_plugin(self, plugin) -> None:
        pass

    def run(self, function) -> dict:
        return {}

    def submit(self, *args, **kwargs):
        import resource

        now = time.perf_counter()
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"first case submitted {now - self.called:.2f} s after run_sweep was called; peak RSS {rss:.0f} MiB",
              flush=True)
        os._exit(0)


def first_submission(cases: int) -> None:
    """Run ``sdbd sweep``'s `run_sweep` on a spec of ``cases`` seeds of a one-sphere case up to
    its first submission (`_StopAtFirstSubmission`); under ``/usr/bin/time -v`` the elapsed time
    and maximum resident set size are those to the first case submitted."""
    from sdbd.sweep import runner

    runner.as_completed = list  # no cluster: nothing ever completes (the first submission exits)
    with tempfile.TemporaryDirectory() as folder:
        spec = Path(folder) / "seeds.toml"
        spec.write_text(f'[grid]\nshape = "sphere"\ncount = 1\nseed = {{first = 0, last = {cases - 1}}}\n')
        run_sweep(spec, Path(folder) / "out", client=_StopAtFirstSubmission(), progress=False, echo=lambda t: None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--count", type=int, default=800, help="particles per case (default 800)")
    parser.add_argument("--expansion-only", action="store_true", help="only the expansion of 100 and 10 000 cases")
    parser.add_argument("--first-submission", type=int, metavar="CASES",
                        help="only the time and peak memory to the first submission of a CASES-seed sweep")
    args = parser.parse_args()
    if args.first_submission:
        return first_submission(args.first_submission)
    print_expansion()
    if args.expansion_only:
        return
    spec = {"grid": {"shape": "spiky", "n": 3, "count": args.count, "cell": 1200, "seed": {"first": 1, "last": 16}}}
    tiny = {"grid": {"shape": "sphere", "count": 1, "seed": {"first": 1, "last": 16}}}
    runs: dict[int, list[dict]] = {1: [], 2: []}
    overhead, deposits, control = [], [], []
    for repeat in range(args.repeats):
        control.append(cores_obtained(2) / cores_obtained(1))
        for workers in (1, 2):
            runs[workers].append(sweep_once(spec, workers))
        tiny_run = sweep_once(tiny, 1)
        overhead.append(tiny_run)
        deposits.append(deposit_process())
        print(f"repeat {repeat + 1}/{args.repeats} done", file=sys.stderr)
    print(f"16 cases of spiky n = 3, {args.count} particles, 1200 x 1200 cell; {args.repeats} repeats, interleaved")
    loads = [r["load"] for r in runs[1] + runs[2]]
    print(f"machine load (1-minute load average, 2 cores) during the sweeps: {spread(loads)}")
    print("median (min, max) in seconds")
    for workers in (1, 2):
        r = runs[workers]
        print(
            f"  {workers} worker{'s' if workers > 1 else ' '}: whole call {spread([x['total'] for x in r])}, "
            f"fan-out {spread([x['fan_out'] for x in r])}, cases {spread([x['cases'] for x in r])}, "
            f"CPU in the cases {spread([x['case_cpu'] for x in r])}"
        )
    for workers in (1, 2):
        flight = [x["case_wall"] / x["cases"] for x in runs[workers]]
        print(f"  cases in flight with {workers} worker{'s' if workers > 1 else ''} (sum of case walls / cases phase): {spread(flight)}")
    ratio_total = [a["total"] / b["total"] for a, b in zip(runs[1], runs[2])]
    ratio_fan = [a["fan_out"] / b["fan_out"] for a, b in zip(runs[1], runs[2])]
    ratio_cases = [a["cases"] / b["cases"] for a, b in zip(runs[1], runs[2])]
    print(
        f"  control: 2 busy-loop processes got {spread(control)} times the CPU of 1 "
        "(2 on an idle 2-core machine; the ceiling of any speed-up here)"
    )
    print(
        f"  speed-up 1 -> 2 workers: whole call {spread(ratio_total)}, fan-out {spread(ratio_fan)}, "
        f"cases {spread(ratio_cases)}"
    )
    warm = [s for r in runs[1] + runs[2] for s in r["warm"] if s is not None]
    print(f"engine start-up on a worker (import + numba cache load, once per worker): {spread(warm)}")
    print(f"a fresh `sdbd deposit` process of one sphere, for comparison: {spread(deposits)}")
    per_case = [r["cases"] / 16 for r in overhead]
    outside = [(r["cases"] - r["case_wall"]) / 16 for r in overhead]
    print(
        f"per-case overhead (16 one-particle cases, 1 worker): fan-out per case {spread(per_case)}, "
        f"of which outside the case itself (scheduling, transfer, writing the folder) {spread(outside)}"
    )


if __name__ == "__main__":
    main()
