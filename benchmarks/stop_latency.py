"""How long a stop takes against the size of the pile, and what of it grows.

    python benchmarks/stop_latency.py                       # 10^4, 10^5, 4·10^5 spiky particles
    python benchmarks/stop_latency.py --sizes 300 1000 --repeats 1   # a small check of the script
    python benchmarks/stop_latency.py --sdbd /path/to/other/venv/bin/sdbd --after 5 25 40

End to end: ``sdbd deposit 0.01 1 3 1 COUNT 1 s`` (spiky n = 3, the 3000 x 3000 cell, COUNT twice
the size) in a fresh folder; when the pile holds the size's particles (this version writes the
positions file during the run: its temporary file's size says how far), SIGINT or SIGTERM is sent;
printed: seconds from the signal to the outputs written (its "interrupted: wrote" line) and to the
process's end (the interpreter's teardown after the outputs, numba's objects freed, takes a few
tenths of a second), its exit code, the particles written. A
version that writes at the end only is stopped ``--after`` seconds instead (one value per size).

The parts (``--parts``, in this process): what a stop at the end cost before this version
(the positions text of the whole pile, the overlap count of the whole pile), what it costs now (the
tail: `BACKLOG_SPHERES` spheres formatted; the overlaps of one chunk of 4096 particles), and what
still grows (the filling height, a pile file, a checkpoint), each at every size.
"""

from __future__ import annotations

import argparse
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

SDBD = [str(Path(sys.executable).parent / "sdbd")] if (Path(sys.executable).parent / "sdbd").exists() else [
    sys.executable, "-m", "sdbd"]
BYTES_PER_LINE = 67.5
"""Mean length of a positions line of spiky particles (measured on this script's runs)."""
SPHERES = 13  # spiky n = 3


def stopped_run(command: list[str], particles: int, signum: int, after: float | None) -> tuple[float, float, int, int]:
    """(seconds from the signal to the outputs written (the "interrupted: wrote" line), to the
    process's end, exit code, particles written) of a deposit stopped when its pile holds
    ``particles`` (or ``after`` seconds)."""
    with tempfile.TemporaryDirectory() as folder:
        cwd = Path(folder)
        process = subprocess.Popen([*command, "deposit", "0.01", "1", "3", "1", str(2 * particles), "1", "s",
                                    "--quiet"], cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        said: list[float] = []
        listener = threading.Thread(target=lambda: said.extend(
            time.perf_counter() for line in process.stderr if line.startswith(b"interrupted")), daemon=True)
        listener.start()
        started = time.perf_counter()
        goal = particles * SPHERES * BYTES_PER_LINE
        while process.poll() is None:
            if after is not None:
                if time.perf_counter() - started >= after:
                    break
            elif sum(p.stat().st_size for p in (cwd / "positions").glob(".positionss.*.tmp")) >= goal:
                break
            time.sleep(0.02)
        sent = time.perf_counter()
        process.send_signal(signum)
        process.wait(timeout=600)
        ended = time.perf_counter()
        listener.join(timeout=10)
        written = cwd / "positions" / "positionss"
        lines = 0
        if written.exists():
            with open(written, "rb") as handle:
                lines = sum(chunk.count(b"\n") for chunk in iter(lambda: handle.read(1 << 20), b""))
        outputs = said[0] - sent if said else float("nan")
        return outputs, ended - sent, process.returncode, lines // SPHERES


def parts(sizes: list[int]) -> None:
    """Each part of what a stop did or does, in seconds, at each pile size (in this process)."""
    from sdbd.checkpoint import save_checkpoint
    from sdbd.cli.streaming import BACKLOG_SPHERES
    from sdbd.config import Cell, Config
    from sdbd.deposition import Deposition
    from sdbd.packing_files import position_lines, save_pile, write_positions
    from sdbd.shapes import Shape

    print(f"{'particles':>10s} {'spheres':>9s}  whole text  whole overlaps | tail text  chunk overlaps | "
          "filling H  pile file  checkpoint   (seconds)")
    for size in sizes:
        run = Deposition(Config(shape=Shape.spiky(3), count=size, cell=Cell(), seed=1))
        run.run(max(0, size - 4096))
        chunk_start = run.pile.count
        run.run()
        pile, packing = run.pile, run.packing()
        figures = []
        with tempfile.TemporaryDirectory() as folder:
            out = Path(folder)
            for work in (
                lambda: write_positions(out / "positions", packing),
                lambda: pile.overlaps(run.config.tolerances.overlap),
                lambda: position_lines(pile.centres[-BACKLOG_SPHERES:], pile.radii[-BACKLOG_SPHERES:]),
                lambda: pile.overlaps(run.config.tolerances.overlap, first=chunk_start),
                lambda: packing.filling_height(),
                lambda: save_pile(out / "pile.npz", packing, {"seed": 1}),
                lambda: save_checkpoint(out / "ck.npz", run),
            ):
                began = time.perf_counter()
                work()
                figures.append(time.perf_counter() - began)
        text = "  ".join(f"{value:9.3f}" for value in figures)
        print(f"{size:10d} {pile.count:9d}  {text}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000, 400_000])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sdbd", help="the sdbd command to measure (default: this interpreter's)")
    parser.add_argument("--after", type=float, nargs="+", help="stop after these seconds, one per size (a version "
                        "that writes the positions at the end only)")
    parser.add_argument("--parts", action="store_true", help="also time each part of a stop in this process")
    args = parser.parse_args()
    command = [args.sdbd] if args.sdbd else SDBD
    if args.after and len(args.after) != len(args.sizes):
        parser.error("--after needs one number per size")
    subprocess.run([*command, "deposit", "0.01", "1", "3", "1", "3", "1", "w", "--quiet"],
                   cwd=tempfile.mkdtemp(), check=True)  # the numba cache filled
    for index, size in enumerate(args.sizes):
        after = args.after[index] if args.after else None
        for signum in (signal.SIGINT, signal.SIGTERM):
            runs = [stopped_run(command, size, signum, after) for _ in range(args.repeats)]
            written, ended = [r[0] for r in runs], [r[1] for r in runs]
            print(f"{signal.Signals(signum).name} at {size:>7d} particles: outputs written {statistics.median(written):5.2f} s "
                  f"(max {max(written):.2f}), process ended {statistics.median(ended):5.2f} s (max {max(ended):.2f}) "
                  f"after the signal; exit {runs[0][2]}, {', '.join(str(r[3]) for r in runs)} particles written",
                  flush=True)
    if args.parts:
        parts(args.sizes)


if __name__ == "__main__":
    main()
