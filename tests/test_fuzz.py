"""Fuzz tests of the command line's contract: on any input, exit 0 with a sane result, or exit 2
with one clean line (never a traceback), in bounded time.

`test_fuzz_the_command_line` mutates valid inputs of every command; the families below take one
class of issue 18 each (sizes refused before they are built, files that block or never end, numbers out of range from every source,
unexpected exceptions, a closed or full stderr, resuming another run, the work after a stop).

Each case is drawn from its own seeded stream (so a failure is replayed by its index): the CLI's
arguments, the `input` file, cluster files, boundary files, positions and pile files and
checkpoints, built from valid ones by mutation (values at and beyond their limits, wrong types,
truncation, random bytes). Commands run in-process (`sdbd.cli.main`) in a fresh folder, with
tiny runs, so the few hundred cases take about a minute.
"""

from __future__ import annotations

import contextlib
import errno
import gzip
import io
import json
import math
import os
import random
import resource
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from sdbd.cli import main

SEED = 9
CASES = 400
DEBUG = False
CASE_SECONDS = 60.0
"""Bound on one case (they take ~0.1-1 s): a case beyond it counts as a hang."""

NUMBERS = ["0", "1", "-1", "2", "3", "30", "60", "0.5", "1e-9", "1e-320", "1e300", "1e308", "inf", "-inf",
           "nan", "-nan", "1.5", "2.5", "1e6", "1e7", "3.2e-6", "x", "", "0x10", "1_0", "٣", "1e12"]
PATH_BITS = ["positions/positions", "details/state", "cms/cms", "out/x", "a b/c", "deep/er/p", "/proc/sdbd/p",
             "/sys/p", "/dev/null", "positions/../positions/positions", "x" * 300, "é/ü"]


def pick(rng: random.Random, valid, weird=NUMBERS, p: float = 0.08) -> str:
    """``valid`` most of the time, a weird value with probability ``p``."""
    return str(rng.choice(weird)) if rng.random() < p else str(valid)


# ---- file builders -------------------------------------------------------------------------------


def rows_text(rng: random.Random, rows: list[tuple], p_bad: float = 0.15) -> str:
    lines = []
    for row in rows:
        fields = [repr(float(v)) for v in row]
        if rng.random() < p_bad:
            k = rng.randrange(4)
            fields[k] = rng.choice(NUMBERS)
        if rng.random() < 0.03:
            fields = fields[: rng.randrange(4)] + (["7"] if rng.random() < 0.5 else [])
        lines.append(" ".join(fields))
    if rng.random() < 0.1:
        lines.insert(rng.randrange(len(lines) + 1), "# a comment")
    if rng.random() < 0.1:
        lines.insert(rng.randrange(len(lines) + 1), "")
    return "\n".join(lines) + ("\n" if rng.random() < 0.9 else "")


def pile_rows(rng: random.Random, count: int, box=(3000.0, 3000.0), radius: float = 30.0) -> list[tuple]:
    """A plausible pile: spheres on a coarse lattice (no overlaps), a few layers."""
    rows = []
    for k in range(count):
        i, j, layer = k % 20, (k // 20) % 20, k // 400
        rows.append((70.0 + 140.0 * i % box[0], 70.0 + 140.0 * j % box[1], radius + 60.0 * layer, radius))
    return rows


def cluster_text(rng: random.Random) -> str:
    kind = rng.random()
    if kind < 0.4:  # a valid rod of 1-4 spheres
        return rows_text(rng, [(60.0 * k, 0.0, 0.0, 29.0) for k in range(rng.randint(1, 4))], p_bad=0.2)
    if kind < 0.6:  # overlapping or degenerate
        return rows_text(rng, [(0, 0, 0, 30), (rng.choice([0, 10, 59.99, 60]), 0, 0, 30)], p_bad=0.1)
    if kind < 0.7:
        return "0 0 0 30\n" * rng.randint(0, 3)
    if kind < 0.8:
        return "".join(rng.choice(["1 2 3", "a b c d", "nan 0 0 1", "0 0 0 0", "\x00\xff", "1 2 3 4 5"]) + "\n"
                       for _ in range(rng.randint(1, 3)))
    return rows_text(rng, [(60.0 * k, 0.0, 0.0, float(rng.choice(["0.03", "0.02", "1e6", "2e6", "30"])))
                           for k in range(2)], p_bad=0.0)


def positions_bytes(rng: random.Random) -> bytes:
    kind = rng.random()
    if kind < 0.6:
        text = rows_text(rng, pile_rows(rng, rng.randint(0, 60)), p_bad=0.01).encode()
    elif kind < 0.7:
        text = b"100 100 30 30\n" * rng.randint(1, 3000)  # identical spheres
    elif kind < 0.8:
        text = rows_text(rng, [(rng.uniform(-10, 3100), rng.uniform(-10, 3100), rng.uniform(-50, 1e4),
                                rng.choice([30.0, 1e-300, 1e5, 0.5])) for _ in range(rng.randint(1, 20))], 0.1).encode()
    else:
        text = bytes(rng.randrange(256) for _ in range(rng.randint(0, 300)))
    if rng.random() < 0.3:
        text = gzip.compress(text)
        if rng.random() < 0.2:
            text = text[: rng.randrange(len(text) + 1)]
    return text


def pile_bytes(rng: random.Random) -> bytes:
    rows = np.array(pile_rows(rng, rng.randint(0, 40)) or np.empty((0, 4)), dtype=np.float64).reshape(-1, 4)
    arrays = {
        "centres": rows[:, :3],
        "radii": rows[:, 3],
        "particle": np.arange(len(rows)) // rng.choice([1, 1, 2]),
        "box": np.array([3000.0, 3000.0]),
        "header": np.array('{"format": "sdbd-pile", "version": 1, "metadata": {"seed": 1}}'),
    }
    for _ in range(rng.choice([0, 0, 1, 2])):
        name = rng.choice(list(arrays))
        change = rng.random()
        if change < 0.2:
            arrays.pop(name)
        elif change < 0.4 and arrays[name].dtype.kind == "f" and arrays[name].size:
            values = arrays[name].copy().reshape(-1)
            values[rng.randrange(values.size)] = rng.choice([np.nan, np.inf, -1.0, 1e300, 0.0, 5000.0])
            arrays[name] = values.reshape(arrays[name].shape)
        elif change < 0.6:
            arrays[name] = arrays[name].reshape(-1)[: max(0, arrays[name].size - 1)]
        elif change < 0.8:
            arrays["header"] = np.array(rng.choice(['[1]', '7', '{"format": "sdbd-pile"}', "{", '"x"',
                                                    '{"format": "sdbd-pile", "version": 1}', "null"]))
        else:
            arrays[name] = np.array(rng.choice(["text", 3, [1, 2, 3]]))
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    raw = buffer.getvalue()
    if rng.random() < 0.1:
        raw = raw[: rng.randrange(len(raw))]
    return raw


def input_text(rng: random.Random) -> str:
    lines = []
    keys = ["N", "nx", "ny", "nz", "dx", "dy", "dz", "xo", "yo", "zo", "phi", "cmsfile", "positonsfile",
            "positionsfile", "detailsfile", "bogus"]
    valid = {"N": "1000", "nx": "25", "ny": "25", "nz": "5000", "dx": "120", "dy": "120", "dz": "120",
             "xo": "0", "yo": "0", "zo": "-1000", "phi": "0.01"}
    for key in rng.sample(keys, rng.randint(0, 5)):
        if key.endswith("file"):
            value = rng.choice(PATH_BITS)
        else:
            value = pick(rng, valid.get(key, "1"), p=0.3)
        lines.append(f"{key}: {value}" if rng.random() < 0.95 else f"{key} {value}")
    return "\n".join(lines) + "\n"


# ---- commands ------------------------------------------------------------------------------------


def deposit_case(rng: random.Random, folder, checkpoint: bytes) -> list[str]:
    p = 0.0 if rng.random() < 0.5 else 0.12  # half the cases keep the arguments valid
    particle = pick(rng, rng.choice([0, 1, 1, 2]), p=p)
    n = pick(rng, {"0": 1, "1": rng.choice([2, 3]), "2": 2}.get(particle, 2), p=p)
    args = ["deposit", pick(rng, rng.choice(["0.01", "0.05", "0.3"]), p=2 * p), pick(rng, rng.randint(0, 99), p=p),
            n, particle, pick(rng, rng.randint(1, 4), p=p), pick(rng, rng.choice([0, 1]), p=p),
            rng.choice(["t"] * 60 + ["run1", "", "../x", "a\nb", "x" * 250, "é", "x.tmp", "-", ".."])]
    if rng.random() < 0.25:
        (folder / "input").write_text(input_text(rng))
    if rng.random() < 0.2:
        (folder / "c.txt").write_text(cluster_text(rng))
        args += ["--custom", "c.txt"]
    if rng.random() < 0.1:
        (folder / "b.txt").write_text(rows_text(rng, [(30.0 + 61 * k, 1500.0, 30.0, 30.0) for k in range(4)], 0.2))
        args += ["--boundary", "b.txt"]
    if rng.random() < 0.15:
        args += ["--pile", rng.choice(["p.npz", "out/p.npz", "positions/positionst", "/proc/p.npz", "p dir/"])]
    if rng.random() < 0.2:
        args += ["--checkpoint", rng.choice(["ck.npz", "ck.npz", "/sys/ck", "c.txt"]),
                 "--every", pick(rng, rng.randint(1, 3), p=0.3)]
        if rng.random() < 0.5:
            args.append("--resume")
            raw = checkpoint
            if rng.random() < 0.5:
                raw = bytearray(raw)
                for _ in range(rng.randint(1, 8)):
                    raw[rng.randrange(len(raw))] ^= 1 << rng.randrange(8)
                raw = bytes(raw[: rng.randrange(len(raw) // 2, len(raw) + 1)])
            (folder / "ck.npz").write_bytes(raw)
    if rng.random() < 0.1:
        args += ["--rng", rng.choice(["numpy", "reference", "mt", ""])]
    args.append("--quiet")
    return args


def packing_input(rng: random.Random, folder) -> str:
    if rng.random() < 0.35:
        (folder / "pile.npz").write_bytes(pile_bytes(rng))
        return "pile.npz"
    (folder / "p.txt").write_bytes(positions_bytes(rng))
    return rng.choice(["p.txt", "p.txt", "p.txt", "missing.txt", "."])


def packing_options(rng: random.Random) -> list[str]:
    args = []
    if rng.random() < 0.25:
        args += ["--per-particle", pick(rng, rng.choice([1, 2, 13]), p=0.3)]
    if rng.random() < 0.25:
        args += ["--cell", pick(rng, "3000", p=0.2), pick(rng, "3000", p=0.2)]
    return args


def analyze_case(rng, folder, _):
    args = ["analyze", packing_input(rng, folder), *packing_options(rng), "--json"]
    if rng.random() < 0.08:
        args += ["--plots", rng.choice(["plots", "/proc/plots", "p.txt"])]
    return args


def export_case(rng, folder, _):
    out = rng.choice(["o.vtu", "o.vtp", "o.xyz", "o.data", "o.csv", "o.npz", "o.vtk", "o.txt", "o", "/proc/o.csv",
                      "/dev/full", "p.txt", "out dir/o.csv", "x" * 300 + ".csv"])
    args = ["export", packing_input(rng, folder), *packing_options(rng), "--out", out]
    if rng.random() < 0.15:
        args += ["--format", "positions"]
    return args


def verify_case(rng, folder, _):
    (folder / "v.txt").write_bytes(positions_bytes(rng) if rng.random() < 0.5 else b"1500 1500 30 30\n")
    return ["verify", "v.txt", pick(rng, "0.01"), pick(rng, "1"), pick(rng, "1"), pick(rng, "0"),
            "--count", pick(rng, "1"), "--json"]


def garbage_case(rng, folder, _):
    tokens = ["deposit", "analyze", "export", "verify", "--json", "--out", "--cell", "-x", "--", "-inf", "help",
              *NUMBERS[:10]]
    return [rng.choice(tokens) for _ in range(rng.randint(0, 8))]


COMMANDS = [(deposit_case, 0.45), (analyze_case, 0.2), (export_case, 0.17), (verify_case, 0.08),
            (garbage_case, 0.1)]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory, warm_numba) -> bytes:
    """A valid checkpoint of ``deposit 0.01 1 3 1 4 1 t --every 2``: the base of the mutated ones."""
    folder = tmp_path_factory.mktemp("ck")
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(folder)
        assert main(["deposit", "0.01", "1", "3", "1", "4", "1", "t", "--checkpoint", "ck.npz", "--every", "2",
                     "--quiet"]) == 0
    return (folder / "ck.npz").read_bytes()


def check_positions(path) -> None:
    """A written positions file: lines of four finite numbers, radii > 0, spheres above the floor."""
    text = path.read_text()
    for line in text.splitlines():
        values = [float(v) for v in line.split()]
        assert len(values) == 4 and all(math.isfinite(v) for v in values), line
        assert values[3] > 0 and values[2] >= values[3] - 1e-6, line


def run_case(index: int, folder, checkpoint: bytes, capsys) -> tuple[str, str]:
    """Run case ``index`` in ``folder``; returns (outcome, '' or what broke the contract)."""
    rng = random.Random(f"{SEED}-{index}")
    make = rng.choices([c for c, _ in COMMANDS], weights=[w for _, w in COMMANDS])[0]
    argv = make(rng, folder, checkpoint)
    started = time.perf_counter()
    try:
        code = main(argv)
    except SystemExit as exit_:  # argparse: --help (0) or a usage error (2)
        code = exit_.code
    except BaseException as error:  # noqa: BLE001 - any escape breaks the contract
        capsys.readouterr()
        return "raised", f"case {index}: sdbd {argv!r} raised {type(error).__name__}: {error}"
    took = time.perf_counter() - started
    out, err = capsys.readouterr()
    outcome = f"{argv[0] if argv else '-'} {code}"
    context = f"case {index}: sdbd {argv!r} exit {code}\n  stdout: {out[-300:]!r}\n  stderr: {err[-600:]!r}"
    if DEBUG and code == 2:
        print(index, err.strip()[:150], file=sys.__stdout__)
    if "Traceback" in out + err:
        return outcome, "traceback: " + context
    if took > CASE_SECONDS:
        return outcome, f"took {took:.1f} s: " + context
    if code not in ((0, 1, 2) if argv[:1] == ["verify"] else (0, 2)):
        return outcome, "exit code: " + context
    lines = [line for line in err.splitlines() if line.strip()]
    if code == 2 and not (len(lines) == 1 and lines[0].startswith("sdbd") and "error" in lines[0]):
        return outcome, "not one clean line: " + context
    try:
        if code == 0 and argv[:1] == ["deposit"]:
            for path in (folder / "positions").glob("positions*"):
                if path.is_file():
                    check_positions(path)
        if code == 0 and argv[:1] == ["analyze"]:
            json.loads(out)
    except (AssertionError, ValueError) as error:
        return outcome, f"insane result ({error}): " + context
    return outcome, ""


@pytest.mark.slow  # 400 hostile runs; bad input stays quick in test_reliability, test_cli_deposit
@pytest.mark.timeout(900)
def test_fuzz_the_command_line(tmp_path_factory, checkpoint, monkeypatch, capsys):
    outcomes: dict[str, int] = {}
    broken: list[str] = []
    for index in range(CASES):
        folder = tmp_path_factory.mktemp(f"case{index}")
        monkeypatch.chdir(folder)
        outcome, problem = run_case(index, folder, checkpoint, capsys)
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
        if problem:
            broken.append(problem)
    print(f"\n{CASES} cases: {dict(sorted(outcomes.items()))}")
    assert not broken, f"{len(broken)} of {CASES} cases broke the contract:\n" + "\n".join(broken[:12])
    # the cases reach both outcomes of the main commands (a fuzz that only ever fails early tests little)
    for command in ("deposit", "analyze", "export"):
        assert outcomes.get(f"{command} 0", 0) >= 5 and outcomes.get(f"{command} 2", 0) >= 5, outcomes


# ==== families: one per class of issue 18, each a seeded stream of cases ============================
#
# Each case runs in this process (`sdbd.cli.main`) in a fresh folder, under a guard against a hang
# (an alarm of `GUARD_SECONDS`: a blocking open of a FIFO is interrupted) and against runaway memory
# (an address-space limit of `GUARD_BYTES` above what the process holds). The guards only stop a
# broken case; the time and memory a case takes are measured by ``benchmarks/fuzz_bounds.py`` (each
# case in a process of its own), not asserted here. `run_family_case` is what both call.

FAMILY_SEED = 18
GUARD_SECONDS = 60
GUARD_BYTES = 3 * 2**30
QUICK_CASES = 5
"""Cases of each family in the quick lane (the whole families are marked slow)."""
GOOD = ["0.01", "1", "3", "1", "3", "1", "t"]
CLUSTER = "0 0 0 30\n60 0 0 30\n"
MIN_RADIUS, MAX_LENGTH = 0.03, 1e6
EXTREMES = ["0", "-0", "1", "30", "1e6", "1000001", "-1e6", "-2e6", "1e300", "-1e300", "1e308", "1e-300", "1e-320",
            "5e-324", "inf", "-inf", "nan", "0.03", "0.029", "1e-4", "2.5"]


class _Hang(BaseException):
    """The alarm of a case: it ran past `GUARD_SECONDS` (a blocked read, a loop); a BaseException,
    so no handler of the command takes it for its own error."""


@contextlib.contextmanager
def _guarded():
    """The time and address-space guards of one case."""
    def alarm(signum, frame):
        raise _Hang

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(GUARD_SECONDS)
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    with open("/proc/self/status") as status:
        size = next(int(line.split()[1]) * 1024 for line in status if line.startswith("VmSize:"))
    limit = size + GUARD_BYTES
    resource.setrlimit(resource.RLIMIT_AS, (limit if hard == resource.RLIM_INFINITY else min(limit, hard), hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


class _Full(io.TextIOBase):
    """A stderr on a full disk: every write fails (``2>/dev/full``)."""

    def write(self, text):
        raise OSError(errno.ENOSPC, "No space left on device")

    def flush(self):
        raise OSError(errno.ENOSPC, "No space left on device")


def _command(argv: list[str], stderr: str = "capture") -> dict:
    """``sdbd ARGV`` in this process and folder: exit code, stdout, stderr, or what escaped."""
    out, err = io.StringIO(), io.StringIO()
    saved = sys.stdout, sys.stderr
    sys.stdout = out
    sys.stderr = {"capture": err, "closed": None, "full": _Full()}[stderr]
    outcome = {"argv": argv}
    try:
        with _guarded():
            outcome["code"] = main(argv)
    except SystemExit as exit_:
        outcome["code"] = exit_.code
    except _Hang:
        outcome["escaped"] = f"no end within {GUARD_SECONDS} s"
    except BaseException as error:  # noqa: BLE001 - anything escaping main breaks the contract
        outcome["escaped"] = f"{type(error).__name__}: {str(error)[:200]}"
    finally:
        sys.stdout, sys.stderr = saved
    outcome["out"], outcome["err"] = out.getvalue(), err.getvalue()
    return outcome


def _broken(outcome: dict, codes=(0, 2), names=()) -> str:
    """'' when ``outcome`` keeps the contract: an exit code of ``codes``, no traceback, a refusal
    (2) one line naming each of ``names``; else what broke."""
    where = f"sdbd {' '.join(map(str, outcome['argv']))[:300]}"
    if "escaped" in outcome:
        return f"{where}: {outcome['escaped']}"
    text = outcome["out"] + outcome["err"]
    lines = [line for line in outcome["err"].splitlines() if line.strip()]
    if "Traceback" in text:
        return f"{where}: a traceback: {outcome['err'][-300:]!r}"
    if outcome["code"] not in codes:
        return f"{where}: exit {outcome['code']} ({lines[-1][:200] if lines else ''})"
    if outcome["code"] == 2:
        if not (len(lines) == 1 and lines[0].startswith("sdbd") and "error" in lines[0]):
            return f"{where}: not one clean line: {outcome['err'][-300:]!r}"
        missing = [name for name in names if name not in lines[0]]
        if missing:
            return f"{where}: {missing} not named in {lines[0][:300]!r}"
    return ""


def _sane_positions(folder: Path) -> str:
    """'' when every positions file a deposit wrote has finite lines 'x y z R', radii in
    [MIN_RADIUS, MAX_LENGTH] (the jitter's 0.006 below allowed) and spheres above the floor."""
    for path in (folder / "positions").glob("positions*"):
        for line in path.read_text().splitlines():
            values = [float(v) for v in line.split()]
            if len(values) != 4 or not all(math.isfinite(v) for v in values):
                return f"{path.name}: {line!r}"
            if not (MIN_RADIUS - 0.0061 <= values[3] <= MAX_LENGTH) or values[2] < values[3] - 1e-6:
                return f"{path.name}: {line!r} (a radius out of range or a sphere below the floor)"
    return ""


# ---- family "reads": every file of every command, given a FIFO, a device, a folder, a gzip bomb --

_HUGE_LINE: list[bytes] = []


def _huge_line_gzip() -> bytes:
    """A gzip of 256 MiB in one line without a newline (250 kB; made once)."""
    if not _HUGE_LINE:
        buffer = io.BytesIO()
        with gzip.GzipFile(fileobj=buffer, mode="wb", compresslevel=9) as handle:
            block = b"1" * 2**20
            for _ in range(256):
                handle.write(block)
        _HUGE_LINE.append(buffer.getvalue())
    return _HUGE_LINE[0]


def _hazard(kind: str, path: Path) -> None:
    if kind == "fifo":
        os.mkfifo(path)
    elif kind in ("zero", "null", "urandom"):
        os.symlink(f"/dev/{kind}", path)
    elif kind == "folder":
        path.mkdir()
    elif kind == "fifo-link":
        os.mkfifo(path.with_name("pipe"))
        os.symlink("pipe", path)
    elif kind == "huge-line":
        path.write_bytes(_huge_line_gzip())


def _spec(folder: Path, key: str, value: str) -> str:
    (folder / "s.toml").write_text(f'[grid]\nshape = "sphere"\ncount = 3\n{key} = "{value}"\n')
    return "s.toml"


READ_SITES = {
    # site: (name of the hazard file, the command given it, the name the refusal must give)
    "analyze": ("h", lambda f: ["analyze", "h", "--json"], "h"),
    "analyze pile": ("h.npz", lambda f: ["analyze", "h.npz", "--json"], "h.npz"),
    "export": ("h", lambda f: ["export", "h", "--out", "o.csv"], "h"),
    "verify": ("h", lambda f: ["verify", "h", "0.01", "1", "1", "0", "--count", "1"], "h"),
    "custom": ("h", lambda f: ["deposit", *GOOD, "--custom", "h", "--quiet"], "h"),
    "boundary": ("h", lambda f: ["deposit", *GOOD, "--boundary", "h", "--quiet"], "h"),
    "size table": ("h", lambda f: ["deposit", *GOOD, "--size-distribution", "table(h)", "--quiet"], "h"),
    "species size table": ("h", lambda f: ["deposit", *GOOD, "--species", "spiky:size=table(h)", "1", "--quiet"], "h"),
    "mesh": ("h.stl", lambda f: ["deposit", *GOOD, "--mesh", "h.stl", "--quiet"], "h.stl"),
    "input": ("input", lambda f: ["deposit", *GOOD, "--quiet"], "input"),
    "sweep spec": ("h", lambda f: ["sweep", "h", "--out", "o"], "h"),
    "sweep custom": ("h", lambda f: ["sweep", _spec(f, "custom", "h"), "--out", "o"], "h"),
    "sweep boundary": ("h", lambda f: ["sweep", _spec(f, "boundary", "h"), "--out", "o"], "h"),
    "sweep size table": ("h", lambda f: ["sweep", _spec(f, "size", "table(h)"), "--out", "o"], "h"),
}
HAZARDS = ("fifo", "zero", "null", "urandom", "folder", "fifo-link", "huge-line")


def reads_case(rng: random.Random, folder: Path, index: int) -> str:
    combinations = [(site, hazard) for site in sorted(READ_SITES) for hazard in HAZARDS
                    if not (hazard == "folder" and site == "input")]  # a folder named input is no input file
    random.Random(FAMILY_SEED).shuffle(combinations)
    site, hazard = combinations[index % len(combinations)]
    name, argv, named = READ_SITES[site]
    _hazard(hazard, folder / name)
    return _broken(_command(argv(folder)), codes=(2,), names=(named,))


# ---- family "numbers": numbers from every source at and beyond their limits ------------------------


def _positions_line(rng: random.Random) -> str:
    values = ["100", "100", "30", "30"]
    for k in rng.sample(range(4), rng.randint(1, 2)):
        values[k] = rng.choice(EXTREMES)
    return " ".join(values)


def numbers_case(rng: random.Random, folder: Path, index: int) -> str:
    kind = rng.choice(["positions", "positions", "pile", "size", "size", "table", "species size", "mesh species",
                       "spec", "nested spec", "checkpoint", "dashboard", "cell"])
    if kind == "positions":
        (folder / "p.txt").write_text("100 100 30 30\n" + _positions_line(rng) + "\n")
        argv = rng.choice([["analyze", "p.txt", "--json"], ["export", "p.txt", "--out", "o.csv"],
                           ["verify", "p.txt", "0.01", "1", "1", "0", "--json"]])
        outcome = _command(argv)
        problem = _broken(outcome, codes=(0, 1, 2) if argv[0] == "verify" else (0, 2))
        if not problem and outcome["code"] == 0 and argv[0] == "analyze":
            json.loads(outcome["out"])  # a NaN or inf would have raised in the command already
        return problem
    if kind == "pile":
        value = float(rng.choice(EXTREMES))
        centres, radii = np.array([[100.0, 100.0, 30.0]]), np.array([30.0])
        (centres if rng.random() < 0.6 else radii).reshape(-1)[rng.randrange(3 if rng.random() < 0.6 else 1)] = value
        np.savez(folder / "p.npz", centres=centres, radii=radii, particle=np.zeros(1, np.int64),
                 box=np.array([3000.0, 3000.0]), header=np.array('{"format": "sdbd-pile", "version": 1, "metadata": {}}'))
        return _broken(_command(rng.choice([["analyze", "p.npz", "--json"], ["export", "p.npz", "--out", "o.xyz"]])))
    if kind in ("size", "species size"):
        distribution = f"{rng.choice(['normal', 'lognormal', 'uniform'])}({rng.choice(EXTREMES)},{rng.choice(EXTREMES)})"
        if rng.random() < 0.5:
            (folder / "input").write_text("nx: 4\nny: 4\n")  # a small cell: the grid's memory says nothing
        extra = (["--size-distribution", distribution] if kind == "size"
                 else ["--species", f"spiky:n=3,size={distribution}", "1"])
        problem = _broken(_command(["deposit", *GOOD, *extra, "--quiet"]))
        return problem or _sane_positions(folder)
    if kind == "table":
        (folder / "s.txt").write_text(f"{rng.choice(EXTREMES)} 0.5\n{rng.choice(EXTREMES)} 0.5\n")
        problem = _broken(_command(["deposit", *GOOD, "--size-distribution", "table(s.txt)", "--quiet"]))
        return problem or _sane_positions(folder)
    if kind == "mesh species":
        key = rng.choice(["spheres", "resolution", "diameter", "precision", "scale"])
        argv = ["deposit", *GOOD, "--species", f"mesh:path=m.stl,{key}={rng.choice(EXTREMES)}", "1", "--quiet"]
        return _broken(_command(argv), codes=(2,))
    if kind in ("spec", "nested spec"):
        from sdbd.errors import ConfigError
        from sdbd.sweep.spec import load_spec

        key = rng.choice(["dphi", "count", "seed", "cell", "n", "redrop"])
        value = rng.choice(EXTREMES)
        value = {"inf": "inf", "-inf": "-inf", "nan": "nan"}.get(value, value)
        depth = rng.choice([1, 2, 3, 50, 400, 1000, 5000]) if kind == "nested spec" else 0
        (folder / "s.toml").write_text(f'[grid]\nshape = "sphere"\n{key} = {"[" * depth}{value}{"]" * depth}\n')
        try:
            with _guarded():
                load_spec(folder / "s.toml")  # what `sdbd sweep` checks before any cluster starts
        except ConfigError:
            return ""
        except BaseException as error:  # noqa: BLE001
            return f"load_spec of {key} = {'[' * min(depth, 3)}{value}: {type(error).__name__}: {str(error)[:200]}"
        return ""
    if kind == "checkpoint":
        assert _command(["deposit", *GOOD, "--checkpoint", "ck.npz", "--every", "2", "--quiet"])["code"] == 0
        with np.load(folder / "ck.npz", allow_pickle=False) as data:
            arrays = {name: np.asarray(data[name]) for name in data.files}
        meta = json.loads(bytes(arrays["meta"]).decode())
        junk = rng.choice([[1, 2], "x", 7, None, [[{"a": 1}]], True, {"dphi": [0.01]}, 1e300])
        meta["fingerprint"] = meta["identity"] = junk  # the run's identity (an older sdbd called it fingerprint)
        if rng.random() < 0.5:
            meta[rng.choice(["settled", "events", "redrops", "digest"])] = junk
        arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
        np.savez(folder / "ck.npz", **arrays)
        return _broken(_command(["deposit", *GOOD, "--checkpoint", "ck.npz", "--every", "2", "--resume", "--quiet"]),
                       codes=(2,), names=("checkpoint",))
    if kind == "dashboard":
        (folder / "s.toml").write_text('[grid]\nshape = "sphere"\ncount = 2\n')
        address = rng.choice(["nothing:xx", "127.0.0.1:99999", ":8787", "8787", "a:b:c", "127.0.0.1:-1", "x" * 300 + ":",
                              "127.0.0.1:1e3", " :1"])
        return _broken(_command(["sweep", "s.toml", "--out", "o", "--dashboard", address]), codes=(2,),
                       names=("dashboard",))
    (folder / "p.txt").write_text("100 100 30 30\n")
    return _broken(_command(["analyze", "p.txt", "--cell", rng.choice(EXTREMES), rng.choice(EXTREMES), "--json"]))


# ---- family "guard": an unexpected exception anywhere is one line, exit 70 --------------------------

GUARD_TARGETS = [
    # (module, attribute, command)
    ("sdbd.cli.analyze", "analyse", ["analyze", "p.txt", "--json"]),
    ("sdbd.cli.analyze", "read_packing", ["analyze", "p.txt"]),
    ("sdbd.cli.export", "export", ["export", "p.txt", "--out", "o.csv"]),
    ("sdbd.cli.verify", "verify", ["verify", "p.txt", "0.01", "1", "1", "0"]),
    ("sdbd.cli.deposit", "Deposition", ["deposit", *GOOD, "--quiet"]),
    ("sdbd.cli.deposit", "append_line", ["deposit", *GOOD, "--quiet"]),
    ("sdbd.cli.deposit", "save_pile", ["deposit", *GOOD, "--pile", "p.npz", "--quiet"]),
    ("sdbd.cli.deposit", "save_checkpoint", ["deposit", *GOOD, "--checkpoint", "ck.npz", "--every", "1", "--quiet"]),
    ("sdbd.deposition.Deposition", "run", ["deposit", *GOOD, "--quiet"]),  # in the worker thread
    ("sdbd.cli.shape", "write_cluster", ["shape", "rod:aspect=4", "--out", "c.txt"]),
    ("sdbd.sweep.spec", "load_spec", ["sweep", "s.toml", "--out", "o"]),
]
GUARD_ERRORS = [RuntimeError, TypeError, AttributeError, KeyError, IndexError, ZeroDivisionError, RecursionError,
                AssertionError, UnicodeDecodeError, LookupError, NotImplementedError, StopIteration]


def guard_case(rng: random.Random, folder: Path, index: int) -> str:
    import importlib

    module_name, attribute, argv = GUARD_TARGETS[index % len(GUARD_TARGETS)]
    kind = rng.choice(GUARD_ERRORS)
    error = kind("utf-8", b"\xff", 0, 1, "a test") if kind is UnicodeDecodeError else kind(f"a test {index}")
    owner_name, _, cls = module_name.partition(".Deposition")
    owner = importlib.import_module(owner_name)
    if cls or module_name.endswith("Deposition"):
        owner = owner.Deposition

    def raising(*args, **kwargs):
        raise error

    (folder / "p.txt").write_text("100 100 30 30\n")
    (folder / "s.toml").write_text('[grid]\nshape = "sphere"\n')
    with pytest.MonkeyPatch.context() as patch, tempfile.TemporaryDirectory() as scratch:
        patch.setattr(owner, attribute, raising)
        patch.setenv("TMPDIR", scratch)
        patch.setattr(tempfile, "tempdir", None)
        patch.delenv("SDBD_DEBUG", raising=False)
        outcome = _command(argv)
    return _broken(outcome, codes=(70,)) or (
        "" if "internal error" in outcome["err"] and kind.__name__ in outcome["err"]
        else f"sdbd {' '.join(argv)}: the line does not say internal error {kind.__name__}: {outcome['err'][-200:]!r}")


# ---- family "stderr": a closed or full stderr changes nothing ----------------------------------------


def _files(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and not p.name.endswith(".npz")}  # an .npz holds zip time stamps


def stderr_case(rng: random.Random, folder: Path, index: int) -> str:
    (folder / "p.txt").write_text("".join(f"{100 + 140 * (k % 20)} {100 + 140 * (k // 20)} 30 30\n" for k in range(30)))
    argv = rng.choice([
        ["deposit", *GOOD[:-1], "a"], ["deposit", *GOOD[:-1], "a", "--quiet"],
        ["deposit", *GOOD[:-1], "a", "--checkpoint", "ck.npz", "--every", "1"],
        ["deposit", "0.01", "1", "3", "0", "4", "1", "a", "--size-distribution", "normal(1,0.1)"],
        ["analyze", "p.txt"], ["analyze", "p.txt", "--json"], ["export", "p.txt", "--out", "o.xyz"],
        ["verify", "p.txt", "0.01", "1", "1", "0", "--count", "1"], ["shape", "rod:aspect=3", "--out", "c.txt"],
    ])
    mode = rng.choice(["closed", "full"])
    results = {}
    for run in ("capture", mode):
        here = folder / run
        here.mkdir()
        for name in ("p.txt",):
            (here / name).write_bytes((folder / name).read_bytes())
        os.chdir(here)
        outcome = _command(argv, stderr=run)
        results[run] = (outcome, _files(here))
    os.chdir(folder)
    (normal, normal_files), (other, other_files) = results["capture"], results[mode]
    if "escaped" in other:
        return f"sdbd {' '.join(argv)} with stderr {mode}: {other['escaped']}"
    if other["code"] != normal["code"] or other["out"] != normal["out"] or other_files != normal_files:
        differ = "exit code" if other["code"] != normal["code"] else "stdout" if other["out"] != normal["out"] else "files"
        return (f"sdbd {' '.join(argv)} with stderr {mode}: {differ} differ (exit {other['code']} against "
                f"{normal['code']})")
    return ""


# ---- family "resume": a checkpoint resumes only the same run -----------------------------------------

RESUME_VARIANTS = {
    "dphi": ["0.01", "0.010000000000000002"],
    "seed": ["1", "2"],
    "particle": ["1", "rod:aspect=3", "rod:aspect=3.0000001"],
    "size": [None, "normal(1,0.1)", "normal(1,0.1000001)", "table A", "table B", "table A commented"],
    "custom": [None, CLUSTER, CLUSTER.replace("60 0 0", "60.000000001 0 0")],
    "input": [None, "nx: 24\n", "N: 5\n"],
    "rng": ["reference", "numpy"],
}
TABLES = {"table A": "0.8 0.5\n1.2 0.5\n", "table B": "0.8 0.5\n1.3 0.5\n", "table A commented": "# c\n0.8 0.5\n1.2 0.5\n"}


def _resume_run(folder: Path, choice: dict, resume: bool) -> dict:
    argv = ["deposit", choice["dphi"], choice["seed"], "3", choice["particle"], "4", "1", "r"]
    for name in ("s.txt", "c.txt", "input"):
        (folder / name).unlink(missing_ok=True)
    if choice["size"] in TABLES:
        (folder / "s.txt").write_text(TABLES[choice["size"]])
        argv += ["--size-distribution", "table(s.txt)"]
    elif choice["size"]:
        argv += ["--size-distribution", choice["size"]]
    if choice["custom"]:
        (folder / "c.txt").write_text(choice["custom"])
        argv += ["--custom", "c.txt"]
    if choice["input"]:
        (folder / "input").write_text(choice["input"])
    argv += ["--rng", choice["rng"], "--checkpoint", "ck.npz", "--every", "2", "--quiet"]
    return _command(argv + (["--resume"] if resume else []))


def resume_case(rng: random.Random, folder: Path, index: int) -> str:
    first = {key: rng.choice(values) for key, values in RESUME_VARIANTS.items()}
    if first["custom"]:
        first["particle"] = "1"  # --custom replaces PARTICLE: vary one of them only
    second = dict(first)
    if rng.random() < 0.8:
        for key in rng.sample([k for k in RESUME_VARIANTS if not (k == "particle" and first["custom"])], rng.randint(1, 2)):
            second[key] = rng.choice([v for v in RESUME_VARIANTS[key] if v != first[key]])
    started = _resume_run(folder, first, resume=False)
    if started.get("code") != 0:
        return _broken(started)
    resumed = _resume_run(folder, second, resume=True)
    if second == first:
        return _broken(resumed, codes=(0,))
    return _broken(resumed, codes=(2,), names=("checkpoint", "differs")) or (
        "" if resumed["code"] == 2 else f"resumed another run: {first} -> {second}")


# ---- family "stop": the work after a stop is bounded, whatever the pile's size ----------------------

STOP_BACKLOG = 200
STOP_CHUNK = 8
STOP_SHAPES = {"sphere": ("0", 1, (1200, 2400)), "spiky": ("1", 13, (100, 300)), "cube": ("2", 26, (150, 400)),
               "rod": ("rod:aspect=3", 5, (400, 800))}


def stop_case(rng: random.Random, folder: Path, index: int) -> str:
    """Stop (SIGTERM) once the pile holds a random 30-70 % of its spheres: the spheres formatted
    and the spheres whose overlaps are counted after the stop must stay within the writer's
    backlog and the last chunks, and the outputs must hold whole particles; before, the whole pile
    was formatted and counted. The stop follows the pile, not the number of kernel calls: before
    issue 18 the chunks doubled up to 4096 particles, so a count of calls was never reached and
    every case ended before its stop."""
    import sdbd.deposition
    import sdbd.packing_files
    import sdbd.pile

    shape = rng.choice(sorted(STOP_SHAPES))
    particle, spheres, counts = STOP_SHAPES[shape]
    count = rng.randint(*counts)
    stop_at = int(rng.uniform(0.3, 0.7) * count * spheres)  # the pile's spheres that trigger the stop
    stopped: list[int] = []  # the pile's spheres when the stop was sent
    work = {"formatted": 0, "counted": 0}
    real_run = sdbd.deposition.Deposition.run

    def run(self, *args, **kwargs):
        result = real_run(self, *args, **kwargs)
        if not stopped and self.pile.count >= stop_at:
            stopped.append(self.pile.count)
            os.kill(os.getpid(), signal.SIGTERM)  # handled in the main thread: the command's stop
        return result

    def formatting(real):
        def formatted(centres, radii):
            if stopped:
                work["formatted"] += len(radii)
            return real(centres, radii)
        return formatted

    real_overlaps = sdbd.pile.Pile.overlaps

    def overlaps(self, tolerance, *args, **kwargs):
        first = kwargs.get("first", args[0] if args else 0)
        if stopped:
            work["counted"] += self.count - first
        return real_overlaps(self, tolerance, *args, **kwargs)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(sdbd.deposition.Deposition, "run", run)
        patch.setattr(sdbd.pile.Pile, "overlaps", overlaps)
        sites = (("sdbd.packing_files", "position_lines"), ("sdbd.packing_files", "_position_lines"),
                 ("sdbd.cli.streaming", "position_lines"))
        for module, _ in sites:  # every module imported before any is patched: one imported later
            with contextlib.suppress(ImportError):  # would take the wrapped function and count twice
                __import__(module, fromlist=["x"])
        for module, name in sites:
            try:
                owner = __import__(module, fromlist=["x"])
            except ImportError:
                continue
            if hasattr(owner, name):
                patch.setattr(owner, name, formatting(getattr(owner, name)))
        with contextlib.suppress(ImportError):
            import sdbd.cli.deposit
            import sdbd.cli.streaming

            patch.setattr(sdbd.cli.streaming, "BACKLOG_SPHERES", STOP_BACKLOG)
            patch.setattr(sdbd.cli.deposit, "MAX_CHUNK", STOP_CHUNK)
        outcome = _command(["deposit", "0.01", "1", "3", particle, str(count), "1", "s", "--quiet"])
    problem = _broken(outcome, codes=(0, 143))
    if problem or outcome["code"] == 0:
        return problem  # ended before the stop: nothing to bound
    lines = (folder / "positions" / "positionss").read_text().splitlines()
    state = (folder / "details" / "states").read_text()
    if len(lines) % spheres or f"particles:  {len(lines) // spheres} " not in state:
        return f"{shape} x {count}: {len(lines)} lines, state {state!r}: not whole particles"
    # what settled after the stop was sent (until the main thread's handler ran), and one chunk
    # settled before it, may be written and counted after it; a busy machine makes the first larger
    later = len(lines) - stopped[0] + STOP_CHUNK * spheres
    if work["formatted"] > STOP_BACKLOG + later or work["counted"] > later:
        return (f"{shape} x {count}, stopped at {len(lines) // spheres} particles: {work['formatted']} spheres "
                f"formatted and {work['counted']} counted after the stop (bounds {STOP_BACKLOG + later}, {later})")
    return _sane_positions(folder)


# ---- family "sizes": what a command would build, refused from its inputs before it is built ------

SIZE_VALUES = ["1", "2", "3", "10", "60", "100", "1e3", "1e4", "1e7", "1e300", "1e308", "5000", "10001"]


def _load_spec_bounded(folder: Path, what: str):
    """`load_spec` of ``folder/s.toml`` under tracemalloc and the case guard: ``(cases, '')``, or
    ``(None, '')`` for a refusal within 32 MiB, or ``(None, what broke)`` naming ``what``."""
    import tracemalloc

    from sdbd.errors import ConfigError
    from sdbd.sweep.spec import load_spec

    tracemalloc.start()
    try:
        with _guarded():
            return load_spec(folder / "s.toml"), ""
    except ConfigError:
        peak = tracemalloc.get_traced_memory()[1]
        return None, "" if peak < 2**25 else f"{what}: refused after {peak / 2**20:.0f} MiB"
    except BaseException as error:  # noqa: BLE001
        return None, f"{what}: {type(error).__name__}: {str(error)[:200]}"
    finally:
        tracemalloc.stop()


def sizes_case(rng: random.Random, folder: Path, index: int) -> str:
    """A library shape of random parameters through a random face, or a sweep of a random
    number of cases, or a mesh at a random resolution: refused at once (exit 2 naming the limit)
    or built; tracemalloc's peak of a refusal stays under 32 MiB (a refused oblate:aspect=1e3
    took 10 GB, a sweep of 10^6 seeds 5 GB, a box at resolution 1500 7.8 GB)."""
    import tracemalloc

    from sdbd.shape_library import LIBRARY

    kind = rng.choice(["shape"] * 4 + ["sweep", "mesh"])
    if kind == "shape":
        name = rng.choice([n for n in sorted(LIBRARY) if LIBRARY[n].parameters])
        keys = [p.name for p in LIBRARY[name].parameters]
        spec = name + ":" + ",".join(f"{key}={rng.choice(SIZE_VALUES)}" for key in rng.sample(keys, rng.randint(1, len(keys))))
        face = rng.choice(["deposit", "species", "shape", "sweep"])
        (folder / "s.toml").write_text(f'[grid]\nshape = "{spec}"\ncount = 2\n')
        argv = {"deposit": ["deposit", "0.01", "1", "3", spec, "2", "1", "t", "--quiet"],
                "species": ["deposit", "0.01", "1", "3", "1", "2", "1", "t", "--species", spec, "1", "--quiet"],
                "shape": ["shape", spec, "--out", "c.txt"], "sweep": ["sweep", "s.toml", "--out", "o"]}[face]
        if face == "sweep":  # only what load_spec checks: running the sweep's cases starts a cluster
            return _load_spec_bounded(folder, f"load_spec of shape {spec}")[1]
    elif kind == "sweep":
        ranges = {key: rng.choice(["{first = 1, last = %d}" % rng.choice([3, 99, 10_000, 10_001, 10**6]),
                                   "{first = 0.01, last = 0.1, num = %d}" % rng.choice([2, 100, 10_001, 10**8])])
                  for key in rng.sample(["seed", "dphi"], rng.randint(1, 2))}
        ranges = {key: (value if key == "dphi" or "num" not in value else "{first = 1, last = 9, step = 1}")
                  for key, value in ranges.items()}
        (folder / "s.toml").write_text('[grid]\nshape = "sphere"\ncount = 2\n'
                                       + "".join(f"{key} = {value}\n" for key, value in ranges.items()))
        cases, problem = _load_spec_bounded(folder, f"sweep {ranges}")
        if cases is None:
            return problem
        return "" if len(cases) <= 10_000 else f"{len(cases)} cases expanded"
    else:
        import trimesh

        extents = rng.choice([(1, 1, 1), (1, 1, 20), (60, 60, 3600), (1, 1, 1e5), (1, 2, 3)])
        trimesh.creation.box(extents).export(folder / "m.stl")
        resolution = rng.choice(["300", "1500", "100000", "60"]) if extents != (1, 1, 1) else rng.choice(["300", "1500"])
        if extents in ((1, 1, 20), (1, 2, 3)) and resolution == "60":
            resolution = "1500"  # a conversion that runs takes minutes: the family checks refusals
        argv = rng.choice([["shape", "m.stl", "--resolution", resolution, "--out", "c.txt"],
                           ["deposit", "0.01", "1", "3", "1", "2", "1", "t", "--mesh", "m.stl", "--resolution", resolution,
                            "--quiet"]])
        tracemalloc.start()
        try:
            outcome = _command(argv)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        return _broken(outcome, codes=(2,), names=("resolution", "voxels")) or (
            "" if peak < 2**25 else f"mesh {extents} at resolution {resolution}: refused after {peak / 2**20:.0f} MiB")
    tracemalloc.start()
    try:
        outcome = _command(argv)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    problem = _broken(outcome)
    if problem or outcome["code"] == 0:
        return problem
    return "" if peak < 2**25 else f"sdbd {' '.join(argv)}: refused after {peak / 2**20:.0f} MiB"


FAMILIES = {"sizes": (sizes_case, 120), "reads": (reads_case, 98), "numbers": (numbers_case, 150), "guard": (guard_case, 44),
            "stderr": (stderr_case, 40), "resume": (resume_case, 40), "stop": (stop_case, 24)}
"""family: (case function, cases); 516 cases in all."""


def run_family_case(family: str, index: int, folder: Path) -> str:
    """Run case ``index`` of ``family`` in ``folder`` (made empty): '' or what broke the contract."""
    make, _ = FAMILIES[family]
    rng = random.Random(f"{FAMILY_SEED}-{family}-{index}")
    here = os.getcwd()
    os.chdir(folder)
    try:
        return make(rng, folder, index)
    finally:
        os.chdir(here)


def _family(family: str, cases, tmp_path_factory) -> None:
    broken = []
    for index in cases:
        problem = run_family_case(family, index, tmp_path_factory.mktemp(f"{family}{index}"))
        if problem:
            broken.append(f"case {index}: {problem}")
    assert not broken, f"{len(broken)} of {len(cases)} {family} cases broke the contract:\n" + "\n".join(broken[:15])


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_family_sample(family, tmp_path_factory, warm_numba):
    """The first `QUICK_CASES` cases of each family (the quick lane)."""
    _family(family, range(QUICK_CASES), tmp_path_factory)


@pytest.mark.slow
@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_family(family, tmp_path_factory, warm_numba):
    """Every case of each family (the 511 after the samples took 21 s in all)."""
    _family(family, range(QUICK_CASES, FAMILIES[family][1]), tmp_path_factory)
