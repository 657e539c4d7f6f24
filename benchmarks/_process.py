"""Shared by the whole-process benchmarks: run `sdbd deposit` or the original program in a folder
of its own and measure the child's CPU seconds and peak resident memory (``os.wait4``)."""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ORIGINAL = Path("/tmp/original/build/deposit")
REFERENCE_INPUT = Path("/work/shared/reference/input")
"""The original's `input` file (cell 3000 x 3000, output prefixes); also in ``tests/data``."""
if not REFERENCE_INPUT.is_file():
    REFERENCE_INPUT = ROOT / "tests" / "data" / "reference_input"

#: Shape names as the original's PARTICLE argument.
PARTICLE = {"spheres": 0, "spiky": 1, "cube": 2}


@dataclass(frozen=True)
class Usage:
    """One finished child process."""

    cpu: float  # user + system seconds
    peak_mb: float  # peak resident set size, MB (1e6 bytes)
    wall: float  # seconds


def work_folder() -> Path:
    """A fresh folder holding the `input` file and empty positions/, details/, cms/ folders."""
    folder = Path(tempfile.mkdtemp(prefix="sdbd-bench-"))
    shutil.copy(REFERENCE_INPUT, folder / "input")
    for name in ("positions", "details", "cms"):
        (folder / name).mkdir()
    return folder


def deposit_arguments(shape: str, n: int, count: int, dphi: float = 0.01, seed: int = 1, tag: str = "bench") -> list[str]:
    """The positional arguments both programs take: DPHI SEED N PARTICLE COUNT REDROP TAG."""
    return [str(dphi), str(seed), str(n), str(PARTICLE[shape]), str(count), "1", tag]


def sdbd_command(arguments: list[str]) -> list[str]:
    return [sys.executable, "-m", "sdbd", "deposit", *arguments, "--quiet"]


def original_command(arguments: list[str]) -> list[str]:
    if not ORIGINAL.is_file():
        sys.exit(f"the original program is not built at {ORIGINAL} (see shared/tools/build-original.sh)")
    return [str(ORIGINAL), *arguments]


def measure(command: list[str], folder: Path) -> Usage:
    """Run ``command`` in ``folder`` (stdout discarded) and return its resource usage, reaped
    with ``os.wait4`` so that the figures are this child's alone."""
    with open(os.devnull, "wb") as devnull, tempfile.TemporaryFile() as stderr:
        start = time.perf_counter()
        child = subprocess.Popen(command, cwd=folder, stdout=devnull, stderr=stderr)
        _, status, usage = os.wait4(child.pid, 0)
        wall = time.perf_counter() - start
        child.returncode = os.waitstatus_to_exitcode(status)  # reaped here, not by Popen
        if child.returncode != 0:
            stderr.seek(0)
            raise RuntimeError(f"{' '.join(command)} failed: {stderr.read().decode(errors='replace')[-500:]}")
    return Usage(usage.ru_utime + usage.ru_stime, usage.ru_maxrss * 1024 / 1e6, wall)


def median_range(values: list[float], digits: str = ".3g") -> str:
    """``median (min–max)``."""
    return f"{format(statistics.median(values), digits)} ({format(min(values), digits)}–{format(max(values), digits)})"
