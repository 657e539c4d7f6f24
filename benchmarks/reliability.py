"""Bounded time and memory on hostile input, and how fast a stop signal ends a run.

    python benchmarks/reliability.py [--repeats 3]

Each figure comes from a fresh ``sdbd`` process: wall time, and its peak resident memory
(``ru_maxrss`` of the child), next to the baseline of ``sdbd analyze`` on a one-sphere file
(start-up and imports). Cases:

- ``analyze`` of the probe's 591-byte gzip of 20 000 identical spheres (2e8 overlapping pairs),
  and of 200 000 identical spheres (the pair search's distance budget ends the count);
- ``analyze --cell 1e6 1e6`` of two spheres (the height map and the cell list are capped);
- ``deposit`` refusals that used to allocate or hang: count 1e7, n = 1e6, Δφ = 1e-9;
- the refusals of issue 18's first class, each once built before its limit was checked: library
  shapes of too many spheres (``oblate:aspect=1e3``, ``helix:turns=1e7``, through ``deposit``,
  ``--species`` and ``shape``), mesh conversions of too many voxels (a box at resolution 1500, a
  1 x 1 x 10^5 needle, the 60 x 60 x 3600 rod's 684-byte STL), sweeps of too many cases
  (``seed = {first = 0, last = 999999}``, ``num = 100000000``), and reads of no regular file
  (``table(/dev/zero)``, a FIFO as ``--custom``);
- SIGTERM and SIGINT to ``deposit 0.01 1 3 1 20000 1 s --checkpoint ck.npz --every 20`` one
  second after its first checkpoint: seconds from the signal to the process's end, outputs written.
"""

from __future__ import annotations

import argparse
import gzip
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SDBD = [str(Path(sys.executable).parent / "sdbd")] if (Path(sys.executable).parent / "sdbd").exists() else [
    sys.executable, "-m", "sdbd"]


def measured(args: list[str], cwd: Path) -> tuple[float, float, int]:
    """(wall seconds, peak RSS in MB, exit code) of ``sdbd ARGS`` in a fresh process."""
    started = time.perf_counter()
    result = subprocess.run(
        ["python3", "-c", "import resource, subprocess, sys; code = subprocess.call(sys.argv[1:], "
         "stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL); "
         "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); sys.exit(code)", *SDBD, *args],
        cwd=cwd, capture_output=True, text=True,
    )
    took = time.perf_counter() - started
    return took, int(result.stdout.strip() or 0) / 1024, result.returncode


def stop_latency(signum: int, cwd: Path) -> tuple[float, int, int]:
    """Seconds from ``signum`` to the end of a running deposit, its exit code, particles written."""
    for folder in ("positions", "details", "cms"):
        shutil.rmtree(cwd / folder, ignore_errors=True)
    (cwd / "ck.npz").unlink(missing_ok=True)
    process = subprocess.Popen([*SDBD, "deposit", "0.01", "1", "3", "1", "20000", "1", "s", "--checkpoint",
                                "ck.npz", "--every", "20"], cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    while not (cwd / "ck.npz").exists() and process.poll() is None:
        time.sleep(0.05)
    time.sleep(1.0)  # the run has begun (its first checkpoint), a few kernel calls more
    sent = time.perf_counter()
    process.send_signal(signum)
    process.wait(timeout=120)
    took = time.perf_counter() - sent
    written = cwd / "positions" / "positionss"
    lines = len(written.read_text().splitlines()) if written.exists() else 0
    return took, process.returncode, lines // 13


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    repeats = parser.parse_args().repeats
    with tempfile.TemporaryDirectory() as folder:
        cwd = Path(folder)
        (cwd / "one.txt").write_text("100 100 30 30\n")
        (cwd / "two.txt").write_text("100 100 30 30\n400 400 30 30\n")
        (cwd / "same20k.gz").write_bytes(gzip.compress(b"100 100 30 30\n" * 20_000, 9))
        (cwd / "same200k.gz").write_bytes(gzip.compress(b"100 100 30 30\n" * 200_000, 9))
        import trimesh

        for name, extents in (("box", (1, 1, 1)), ("needle", (1, 1, 1e5)), ("rod", (60, 60, 3600))):
            trimesh.creation.box(extents).export(cwd / f"{name}.stl")
        (cwd / "seeds.toml").write_text('[grid]\nshape = "sphere"\ncount = 2\nseed = {first = 0, last = 999999}\n')
        (cwd / "num.toml").write_text('[grid]\nshape = "sphere"\ncount = 2\ndphi = {first = 0.01, last = 0.1, num = 100000000}\n')
        os.mkfifo(cwd / "fifo")
        cases = {
            "baseline: analyze one sphere": ["analyze", "one.txt", "--json"],
            f"analyze 20 000 identical ({(cwd / 'same20k.gz').stat().st_size} B gzip)": ["analyze", "same20k.gz", "--json"],
            f"analyze 200 000 identical ({(cwd / 'same200k.gz').stat().st_size} B gzip)": ["analyze", "same200k.gz", "--json"],
            "analyze two spheres --cell 1e6 1e6": ["analyze", "two.txt", "--cell", "1e6", "1e6", "--json"],
            "deposit count 1e7 (refused)": ["deposit", "0.01", "1", "3", "1", "10000000", "1", "t"],
            "deposit n = 1e6 (refused)": ["deposit", "0.01", "1", "1000000", "1", "5", "1", "t"],
            "deposit dphi 1e-9 (refused)": ["deposit", "1e-9", "1", "3", "2", "50", "1", "c"],
            "deposit oblate:aspect=1e3 (refused)": ["deposit", "0.01", "1", "3", "oblate:aspect=1e3", "5", "1", "t"],
            "deposit helix:turns=1e7 (refused)": ["deposit", "0.01", "1", "3", "helix:turns=1e7", "5", "1", "t"],
            "deposit --species helix:turns=1e7 (refused)": ["deposit", "0.01", "1", "3", "1", "5", "1", "t", "--species",
                                                            "helix:turns=1e7", "1"],
            "shape helix:turns=1e7 (refused)": ["shape", "helix:turns=1e7", "--out", "c.txt"],
            "deposit --mesh box --resolution 1500 (refused)": ["deposit", "0.01", "1", "3", "1", "5", "1", "t", "--mesh",
                                                               "box.stl", "--resolution", "1500"],
            "shape needle 1 x 1 x 1e5 (refused)": ["shape", "needle.stl", "--out", "c.txt"],
            f"shape rod 60 x 60 x 3600 ({(cwd / 'rod.stl').stat().st_size} B STL, refused)": ["shape", "rod.stl", "--out", "c.txt"],
            "sweep seed 0..999999 (refused)": ["sweep", "seeds.toml", "--out", "o"],
            "sweep dphi num 1e8 (refused)": ["sweep", "num.toml", "--out", "o"],
            "deposit table(/dev/zero) (refused)": ["deposit", "0.01", "1", "3", "1", "5", "1", "t", "--size-distribution",
                                                    "table(/dev/zero)"],
            "deposit --custom FIFO (refused)": ["deposit", "0.01", "1", "3", "1", "5", "1", "t", "--custom", "fifo"],
        }
        measured(cases["baseline: analyze one sphere"], cwd)  # warm the numba cache
        for name, args in cases.items():
            runs = [measured(args, cwd) for _ in range(repeats)]
            times, peaks, codes = zip(*runs)
            print(f"{name:48s} exit {codes[0]}  {statistics.median(times):6.2f} s "
                  f"(max {max(times):.2f})  peak {statistics.median(peaks):6.0f} MB (max {max(peaks):.0f})")
        for signum in (signal.SIGTERM, signal.SIGINT):
            runs = [stop_latency(signum, cwd) for _ in range(repeats)]
            took = [r[0] for r in runs]
            print(f"{signal.Signals(signum).name} to deposit 1 s into the run: ended {statistics.median(took):.2f} s after "
                  f"the signal (max {max(took):.2f}), exit {runs[0][1]}, {runs[0][2]} particles written")


if __name__ == "__main__":
    main()
