"""The time and memory each case of the fuzz families takes (``tests/test_fuzz.py``), each case in a
process of its own: what justifies the guards the tests run them under.

    python benchmarks/fuzz_bounds.py                  # every case of every family
    python benchmarks/fuzz_bounds.py --cases 3        # the first 3 of each (a check of the script)
    python benchmarks/fuzz_bounds.py --family reads numbers

For each case: wall seconds and peak resident memory of the child (``os.wait4``), next to a
baseline child that imports the test module and runs nothing (start-up, numpy, numba). Printed per
family: the cases, the broken ones, the median and largest wall time above the baseline, and the
largest peak memory above the baseline, with the case that took it. The tests' guards
(``GUARD_SECONDS``, ``GUARD_BYTES`` in the test module) should sit well above the largest figures.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CHILD = """
import sys
sys.path.insert(0, {root!r})
from pathlib import Path
from tests.test_fuzz import run_family_case
if {family!r}:
    problem = run_family_case({family!r}, {index}, Path.cwd())
    print(problem or "ok")
"""


def measure(family: str, index: int) -> tuple[float, float, str]:
    """(wall seconds, peak MB, the case's verdict) of one case in a fresh process and folder."""
    with tempfile.TemporaryDirectory() as folder:
        started = time.perf_counter()
        child = subprocess.Popen([sys.executable, "-c", CHILD.format(root=str(ROOT), family=family, index=index)],
                                 cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        _, status, usage = os.wait4(child.pid, 0)
        wall = time.perf_counter() - started
        verdict = child.stdout.read().strip().splitlines()
    code = os.waitstatus_to_exitcode(status)
    verdict = verdict[-1] if verdict else f"no verdict (exit {code})"
    return wall, usage.ru_maxrss / 1024, verdict


def main() -> None:
    sys.path.insert(0, str(ROOT))
    from tests.test_fuzz import FAMILIES

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--family", nargs="+", choices=sorted(FAMILIES), default=sorted(FAMILIES))
    parser.add_argument("--cases", type=int, help="the first K cases of each family (default: all)")
    args = parser.parse_args()
    measure("stop", 0)  # numba's cache filled for the children (they load the kernels from it)
    base = [measure("", 0) for _ in range(3)]
    base_wall = statistics.median(b[0] for b in base)
    base_peak = statistics.median(b[1] for b in base)
    print(f"baseline (start-up, imports): {base_wall:.2f} s, {base_peak:.0f} MB")
    print(f"{'family':10s} {'cases':>5s} {'broken':>6s} {'median s':>9s} {'max s':>8s} {'max MB':>8s}  (above the baseline)")
    for family in args.family:
        count = FAMILIES[family][1] if args.cases is None else min(args.cases, FAMILIES[family][1])
        runs = [(index, *measure(family, index)) for index in range(count)]
        walls = [r[1] - base_wall for r in runs]
        slowest = max(runs, key=lambda r: r[1])
        largest = max(runs, key=lambda r: r[2])
        broken = [r for r in runs if r[3] != "ok"]
        print(f"{family:10s} {count:5d} {len(broken):6d} {statistics.median(walls):9.2f} "
              f"{slowest[1] - base_wall:8.2f} {largest[2] - base_peak:8.0f}  (slowest case {slowest[0]}, "
              f"largest case {largest[0]})", flush=True)
        for index, _, _, verdict in broken[:5]:
            print(f"    case {index}: {verdict[:200]}")


if __name__ == "__main__":
    main()
