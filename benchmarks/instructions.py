"""Instructions the descent kernels execute on a small fixed deposition, counted by valgrind.

    python benchmarks/instructions.py [--spheres 3000] [--spiky 400] [--repeats 1] [--compile]

Instruction counts do not depend on the machine's load, so two versions of the engine can be
compared on a busy machine, where CPU seconds cannot: run this script from each version's venv.
The measured process runs under ``valgrind --tool=callgrind --instr-atstart=no``; it loads the
kernels (a deposition of 20 particles of each shape), switches callgrind's instrumentation on
(``callgrind_control -i on``), deposits ``--spheres`` single spheres and then ``--spiky`` spiky
n = 3 particles (`Deposition.run`, default cell, seed 1), and switches it off. So the start-up,
the imports and the loading of the kernels are not counted; the two ``callgrind_control`` calls
are (the script prints the count of a run without the deposition: their share).

valgrind reports a CPU of its own (fewer features than the host's), for which numba would compile
every kernel again inside valgrind (an hour). So the script asks for that CPU once, under
valgrind, and has the kernels compiled for it (``NUMBA_CPU_NAME``, ``NUMBA_CPU_FEATURES``) outside
valgrind, into a numba cache of its own named by the digest of the engine's sources.

``--compile`` counts instead what numba's cold compile costs (as `benchmarks/jit.py` times it): the
first deposition of 20 particles of each shape with an empty numba cache, ``import sdbd`` included,
with the instrumentation on from the start (an hour or more under valgrind).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

PROBE = (
    "import llvmlite.binding as ll; ll.initialize_native_target(); "
    "print(ll.get_host_cpu_name()); print(ll.get_host_cpu_features().flatten())"
)


def deposit(spheres: int, spiky: int) -> list[int]:
    """Deposit ``spheres`` single spheres, then ``spiky`` spiky n = 3 particles; their events."""
    from sdbd import Config, Deposition, Shape

    events = []
    for name, count in (("sphere", spheres), ("spiky:n=3", spiky)):
        if count:
            run = Deposition(Config(shape=Shape.from_name(name), count=count, dphi=0.01, seed=1))
            run.run()
            events.append(run.total_events)
    return events


def instrument(state: str) -> None:
    """Switch callgrind's instrumentation of this process on or off (returns once it is)."""
    subprocess.run(["callgrind_control", "-i", state, str(os.getpid())], check=True, capture_output=True)


def child(spheres: int, spiky: int, measured: bool, cold: bool) -> None:
    """The measured process: load the kernels, then deposit with the instrumentation on (``cold``:
    compile the kernels with the instrumentation on, and stop)."""
    if cold:
        instrument("on")
        deposit(20, 20)
        instrument("off")
        return
    deposit(20, 20)  # loads (or compiles) every kernel the deposition calls
    if measured:
        instrument("on")
    events = deposit(spheres, spiky)
    if measured:
        instrument("off")
    print("events", *events, flush=True)


def environment() -> dict:
    """The environment of the measured process: valgrind's CPU, a numba cache of its own, a fixed
    hash seed."""
    from sdbd.kernel_cache import sources_digest

    probe = subprocess.run(["valgrind", "-q", sys.executable, "-c", PROBE], capture_output=True, text=True, check=True)
    name, features = probe.stdout.split()
    cache = Path(tempfile.gettempdir()) / "sdbd-instructions-cache" / f"{sources_digest()[:16]}-{name}"
    return {**os.environ, "NUMBA_CPU_NAME": name, "NUMBA_CPU_FEATURES": features, "NUMBA_CACHE_DIR": str(cache),
            "PYTHONHASHSEED": "0"}


def counted(spheres: int, spiky: int, env: dict, cold: bool = False) -> tuple[int, str]:
    """Instructions callgrind counted with the instrumentation on, and the child's output."""
    out = Path(tempfile.gettempdir()) / f"callgrind.sdbd.{os.getpid()}"
    command = [
        "valgrind", "--tool=callgrind", "--instr-atstart=no", f"--callgrind-out-file={out}",
        sys.executable, __file__, "--child", "--measured", "--spheres", str(spheres), "--spiky", str(spiky),
    ] + (["--cold"] if cold else [])
    done = subprocess.run(command, capture_output=True, text=True, check=True, env=env)
    out.unlink(missing_ok=True)
    found = re.search(r"Collected\s*:\s*(\d+)", done.stderr)
    if found is None:
        raise RuntimeError(f"no instruction count in valgrind's output:\n{done.stderr}")
    return int(found.group(1)), done.stdout.strip()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spheres", type=int, default=3000)
    parser.add_argument("--spiky", type=int, default=400)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--compile", action="store_true", help="count numba's cold compile instead")
    parser.add_argument("--measured", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--cold", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.spheres, args.spiky, args.measured, args.cold)
        return
    import sdbd

    print(f"engine {Path(sdbd.__file__).parent}")
    env = environment()
    if args.compile:
        for _ in range(args.repeats):
            with tempfile.TemporaryDirectory() as empty:
                instructions, _ = counted(0, 0, {**env, "NUMBA_CACHE_DIR": empty}, cold=True)
            print(f"cold compile (20 + 20 particles, empty numba cache): {instructions} instructions")
        return
    # compile the kernels for valgrind's CPU, outside valgrind
    subprocess.run([sys.executable, __file__, "--child", "--spheres", "0", "--spiky", "0"], env=env, check=True,
                   capture_output=True)
    empty, _ = counted(0, 0, env)
    print(f"without the deposition: {empty} instructions")
    for _ in range(args.repeats):
        instructions, events = counted(args.spheres, args.spiky, env)
        print(f"{args.spheres} spheres, {args.spiky} spiky n = 3 ({events}): {instructions} instructions")


if __name__ == "__main__":
    main()
