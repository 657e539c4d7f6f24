"""Fuzz test of the command line's contract: on any input, exit 0 with a sane result, or exit 2
with one clean line (never a traceback), in bounded time.

Each case is drawn from its own seeded stream (so a failure is replayed by its index): the CLI's
arguments, the `input` file, cluster files, boundary files, positions and pile files and
checkpoints, built from valid ones by mutation (values at and beyond their limits, wrong types,
truncation, random bytes). Commands run in-process (`sdbd.cli.main`) in a fresh folder, with
tiny runs, so the few hundred cases take about a minute.
"""

from __future__ import annotations

import gzip
import io
import json
import math
import random
import sys
import time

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
