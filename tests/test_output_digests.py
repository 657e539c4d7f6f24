"""Regression guard for refactors: every output of a set of CLI runs is byte-identical to the
outputs recorded before the change.

The digests in ``tests/data/output_digests.json`` were written by ``python -m
tests.test_output_digests --record`` at the commit named in that file, *before* a refactor (the
engine's rename to ``sdbd`` and what followed it), so the code under test did not produce its
own expectation. Correctness against the original program is tested elsewhere
(``test_cli_verify``, ``test_cli_deposit``); this file only says "nothing changed".

Text outputs are hashed as written; ``analyze --json`` key by key (a later version may add keys,
never change a recorded one). ``.npz`` files (pile files, checkpoints) carry zip time
stamps, so their arrays are hashed instead (name, dtype, shape, bytes), and a pile file's header
as text; a checkpoint's metadata is left out (its fingerprint may grow new fields).
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

DIGESTS = Path(__file__).parent / "data" / "output_digests.json"

SMALL_INPUT = "N: 1000\n\nnx: 10\nny: 8\nnz: 5000\ndx: 120\ndy: 120\ndz: 120\n\nxo: 0\nyo: 0\nzo: -1000\n\nphi: 0.01\n\ncmsfile: cms/cms\npositonsfile: positions/positions\ndetailsfile: details/state\n"
CLUSTER = "0 0 0 30\n60 0 0 30\n0 62 0 25\n"
SIZE_TABLE = "0.8 0.25\n1.0 0.5\n1.3 0.25\n"
BOUNDARY = "".join(f"{x} {y} 30 30\n" for x in range(100, 2900, 400) for y in (200, 1500, 2700))

#: name -> (files to write first, deposit arguments after ``deposit``, with the tag ``t``)
CASES: dict[str, tuple[dict[str, str], list[str]]] = {
    "spheres": ({}, ["0.01", "1", "1", "0", "400", "1", "t"]),
    "spiky": ({}, ["0.01", "2", "3", "1", "150", "1", "t"]),
    "cube": ({}, ["0.01", "3", "3", "2", "60", "1", "t"]),
    "spiky_dphi_frozen": ({}, ["0.003", "4", "3", "1", "120", "0", "t"]),
    "rod": ({}, ["0.01", "5", "3", "rod:aspect=4", "100", "1", "t"]),
    "trimer_90": ({}, ["0.01", "6", "3", "trimer:angle=90", "100", "1", "t"]),
    "helix": ({}, ["0.01", "7", "3", "helix", "40", "1", "t"]),
    "tetrapod": ({}, ["0.02", "8", "3", "tetrapod", "60", "1", "t"]),
    "custom": ({"cluster.txt": CLUSTER}, ["0.01", "9", "3", "1", "150", "1", "t", "--custom", "cluster.txt"]),
    "lognormal": ({}, ["0.01", "10", "3", "0", "300", "1", "t", "--size-distribution", "lognormal(1,0.2)"]),
    "size_table": ({"sizes.txt": SIZE_TABLE},
                   ["0.01", "11", "3", "1", "80", "1", "t", "--size-distribution", "table(sizes.txt)"]),
    "mixture": ({}, ["0.01", "12", "3", "1", "100", "1", "t", "--species", "spiky:n=3", "0.5",
                     "--species", "cube:n=3,size=normal(1,0.1)", "0.5", "--pile", "pile.npz"]),
    "boundary": ({"floor.txt": BOUNDARY}, ["0.01", "13", "3", "1", "120", "1", "t", "--boundary", "floor.txt"]),
    "numpy_stream": ({}, ["0.01", "14", "3", "1", "100", "1", "t", "--rng", "numpy"]),
    "small_cell": ({"input": SMALL_INPUT}, ["0.01", "15", "3", "1", "200", "1", "t"]),
    "checkpointed": ({}, ["0.01", "16", "3", "2", "50", "1", "t", "--checkpoint", "run.ckpt", "--every", "20"]),
    "pile_file": ({}, ["0.01", "17", "3", "1", "100", "1", "t", "--pile", "pile.npz"]),
}

#: after a case's deposit: (name of the output, command arguments) run in the same folder
FOLLOW_UPS: dict[str, list[tuple[str, list[str]]]] = {
    "spiky": [
        ("analyze.json", ["analyze", "positions/positionst", "--per-particle", "13", "--json"]),
        ("pile.xyz", ["export", "positions/positionst", "--per-particle", "13", "--out", "pile.xyz"]),
        ("pile.data", ["export", "positions/positionst", "--per-particle", "13", "--out", "pile.data"]),
        ("pile.csv", ["export", "positions/positionst", "--per-particle", "13", "--out", "pile.csv"]),
    ],
    "mixture": [("analyze.json", ["analyze", "pile.npz", "--json"])],
    "pile_file": [("analyze.json", ["analyze", "pile.npz", "--json"])],
}


def _npz_digest(raw: bytes, skip: tuple[str, ...] = ()) -> str:
    digest = hashlib.sha256()
    with np.load(io.BytesIO(raw), allow_pickle=False) as npz:
        for name in sorted(npz.files):
            if name in skip:
                continue
            array = np.ascontiguousarray(npz[name])
            digest.update(f"{name}:{array.dtype.str}:{array.shape};".encode())
            digest.update(array.tobytes())
    return digest.hexdigest()


def digest_of(path: Path) -> str | dict[str, str]:
    raw = path.read_bytes()
    if zipfile.is_zipfile(io.BytesIO(raw)):
        return "npz:" + _npz_digest(raw, skip=("meta",))
    if path.suffix == ".json":
        figures = json.loads(raw)
        return {key: hashlib.sha256(json.dumps(value, sort_keys=True).encode()).hexdigest()
                for key, value in figures.items()}
    return hashlib.sha256(raw).hexdigest()


def outputs_of(folder: Path) -> dict[str, str]:
    """Digests of every file a case left in ``folder`` (inputs excluded), by relative path."""
    found = {}
    for path in sorted(folder.rglob("*")):
        relative = path.relative_to(folder).as_posix()
        if path.is_file() and relative not in INPUT_NAMES:
            found[relative] = digest_of(path)
    return found


INPUT_NAMES = {name for files, _ in CASES.values() for name in files}


def command() -> list[str]:
    """How to start the ``sdbd`` command of this checkout."""
    return [sys.executable, "-m", "sdbd"]


def run_case(name: str, folder: Path, sdbd: list[str]) -> dict[str, str]:
    files, args = CASES[name]
    folder.mkdir(parents=True, exist_ok=True)
    for file, text in files.items():
        (folder / file).write_text(text)
    env = dict(os.environ, COLUMNS="100")
    done = subprocess.run([*sdbd, "deposit", *args, "--quiet"], cwd=folder, capture_output=True, text=True,
                          timeout=600, env=env)
    assert done.returncode == 0, f"{name}: {done.stderr}"
    for output, follow in FOLLOW_UPS.get(name, []):
        result = subprocess.run([*sdbd, *follow], cwd=folder, capture_output=True, timeout=600, env=env)
        assert result.returncode == 0, f"{name} {follow}: {result.stderr.decode()}"
        if output.endswith(".json"):
            (folder / output).write_bytes(result.stdout)
    return outputs_of(folder)


@pytest.fixture(scope="module")
def recorded() -> dict:
    return json.loads(DIGESTS.read_text())


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CASES))
def test_outputs_are_byte_identical_to_the_recorded_ones(name, recorded, tmp_path, warm_numba):
    assert set(recorded["cases"]) == set(CASES), "the recorded cases and the cases here differ"
    mine = run_case(name, tmp_path / name, command())
    expected = recorded["cases"][name]
    assert set(mine) == set(expected), "the files written differ"
    for output, digest in expected.items():
        if isinstance(digest, dict):  # analyze --json: every recorded figure unchanged
            changed = sorted(key for key in digest if mine[output].get(key) != digest[key])
            assert not changed, f"{output}: figures changed: {changed}"
        else:
            assert mine[output] == digest, f"{output} changed"


def record() -> None:
    """Write ``DIGESTS`` from this checkout (to be run once, before a refactor)."""
    import tempfile

    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                            cwd=Path(__file__).parent).stdout.strip()
    sdbd = command()
    cases = {}
    with tempfile.TemporaryDirectory() as scratch:
        for name in sorted(CASES):
            cases[name] = run_case(name, Path(scratch) / name, sdbd)
            print(name, len(cases[name]), "files", file=sys.stderr)
    DIGESTS.write_text(json.dumps({"recorded_at": commit, "cases": cases}, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--record", action="store_true", help="write tests/data/output_digests.json")
    if parser.parse_args().record:
        record()
