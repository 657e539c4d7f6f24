"""Parallel deposition (`sdbd.descent.speculative`): the pile of ``threads=K`` is the serial pile.

Each case deposits the same configuration with ``threads=1`` (the serial kernel) and with more
threads, and compares everything a run produces: sphere centres, radii and particle numbers,
every particle's events, status, contacts and redrops, the stream's state and the event count.
The cases are chosen to reach every branch of the commit loop: conflicts (a narrow cell, a
point-like source, big particles), a pile top that rises under a round, descents that draw from
the stream, collapses redropped or frozen; the test asserts that those branches were taken.
"""

from __future__ import annotations

import numpy as np
import os

import pytest

import sdbd.deposition
from sdbd.cli import main
from sdbd.config import Cell, Config
from sdbd.deposition import Deposition
from sdbd.descent.state import COLLAPSED
from sdbd.errors import ConfigError
from sdbd.mixture import SizeDistribution, Species
from sdbd.shape_library import cube, sphere, spiky
from sdbd.sweep.spec import expand

CELL = Cell.square(1200.0)


def _floor(cell: Cell) -> tuple[np.ndarray, np.ndarray]:
    """A rough floor of fixed spheres: a square lattice of spacing 90, centres 25-65 high."""
    xs = np.arange(20.0, cell.lx, 90.0)
    x, y = np.meshgrid(xs, xs)
    z = 25.0 + 20.0 * (1.0 + np.sin(x / 130.0) * np.cos(y / 170.0))
    return np.column_stack([x.ravel(), y.ravel(), z.ravel()]), np.full(x.size, 25.0)


def _point_source(stream, box):
    """Drops within a few units of the cell's centre: every particle lands on the last ones."""
    return box[0] / 2 + 4.0 * stream.symmetric(), box[1] / 2 + 4.0 * stream.symmetric()


CASES = {
    "spheres": dict(shape=sphere(), count=500),
    "spheres seed 2, default cell": dict(shape=sphere(), count=400, seed=2, cell=Cell()),
    "spiky": dict(shape=spiky(3), count=80),
    "cube frozen": dict(shape=cube(3), count=50, redrop=False),
    "lognormal spheres": dict(shape=sphere(), size=SizeDistribution("lognormal", 1.0, 0.2), count=400, seed=3),
    "mixture": dict(species=(Species(spiky(3), 0.5), Species(cube(3), 0.3, SizeDistribution("normal", 1.0, 0.1)),
                             Species(sphere(), 0.2, SizeDistribution("uniform", 2.0, 0.3))), count=80, seed=4,
                    cell=Cell.square(1500.0)),
    "boundary": dict(shape=sphere(), count=300, boundary=_floor(CELL), seed=5),
    "narrow cell": dict(shape=sphere(), count=300, cell=Cell.square(320.0), seed=6),
    "big particles": dict(shape=sphere(), size=SizeDistribution("uniform", 4.0, 0.5), count=150, seed=7,
                          cell=Cell.square(1500.0)),
    "big spiky, narrow": dict(shape=spiky(5), count=25, cell=Cell.square(1300.0), seed=8),
    "a collapse redropped": dict(shape=spiky(3), count=60, dphi=0.003, seed=21),  # particle 47
    "a collapse frozen": dict(shape=spiky(2), count=300, dphi=0.05, redrop=False, cell=Cell()),  # particle 257
    "point source": dict(shape=spiky(3), count=60, drop_position=_point_source, seed=9),
    "point source, spheres": dict(shape=sphere(), count=200, drop_position=_point_source, seed=10, dphi=0.03),
}


def _deposit(options: dict, threads: int) -> Deposition:
    run = Deposition(Config(**{"cell": CELL, **options}, threads=threads))
    run.run()
    return run


def assert_same_run(a: Deposition, b: Deposition) -> None:
    """Bit for bit the same pile, outcomes and stream."""
    pa, pb = a.packing(), b.packing()
    assert a.settled == b.settled
    assert np.array_equal(pa.centres, pb.centres)
    assert np.array_equal(pa.radii, pb.radii)
    assert np.array_equal(pa.particle, pb.particle)
    oa, ob = a.outcomes(), b.outcomes()
    for field in ("events", "status", "contacts", "redrops"):
        assert np.array_equal(getattr(oa, field), getattr(ob, field)), field
    assert np.array_equal(a.stream.state, b.stream.state)
    assert (a.total_events, a.redrops) == (b.total_events, b.redrops)


@pytest.fixture(scope="module")
def serial_runs():
    return {}


def _serial(serial_runs, name):
    if name not in serial_runs:
        serial_runs[name] = _deposit(CASES[name], 1)
    return serial_runs[name]


# what the commit loop did, summed over the cases of each window (every branch must be taken)
TAKEN: dict[int, dict[str, int]] = {}


@pytest.mark.parametrize("window", [4, 16])
@pytest.mark.parametrize("name", list(CASES))
def test_threads_give_the_serial_pile(name, window, serial_runs, monkeypatch):
    """Two threads, a window of ``window`` particles a thread: the serial run to the bit."""
    monkeypatch.setattr(sdbd.deposition, "WINDOW_PER_THREAD", window)
    serial = _serial(serial_runs, name)
    parallel = _deposit(CASES[name], 2)
    assert parallel.speculation is not None  # the speculative kernel ran
    assert_same_run(serial, parallel)
    tally = {key: int(value[0]) for key, value in parallel.speculation.tally._asdict().items()}
    assert 0 < tally["committed"] <= parallel.settled
    taken = TAKEN.setdefault(window, {"cases": 0})
    for key, value in tally.items():
        taken[key] = taken.get(key, 0) + value
    taken["redrops"] = taken.get("redrops", 0) + parallel.redrops
    taken["collapsed"] = taken.get("collapsed", 0) + int(np.count_nonzero(parallel.outcomes().status == COLLAPSED))
    taken["cases"] += 1


@pytest.mark.parametrize("window", [4, 16])
def test_the_cases_take_every_branch(window):
    """The cases above conflict, see the top rise, descend serially (stream draws) and redrop."""
    taken = TAKEN.get(window, {"cases": 0})
    if taken["cases"] < len(CASES):
        pytest.skip("needs every case of test_threads_give_the_serial_pile run first in this session")
    for key in ("conflicts", "serial", "top_changes", "discarded", "redrops", "collapsed"):
        assert taken[key] > 0, (key, taken)


def test_a_stop_request_leaves_whole_particles_continued_identically():
    """A run stopped and continued on two threads ends as the serial run (the stop leaves the
    stream and the pile as after the last particle committed)."""
    options = CASES["spheres"]
    serial = _deposit(options, 1)
    run = Deposition(Config(**{"cell": CELL, **options}, threads=2))
    run.run(123)
    run.run(77)
    run.request_stop()
    run.run()
    assert run.settled == 200
    run.stop_flag[0] = 0
    run.run()
    assert_same_run(serial, run)


def test_threads_is_checked():
    for bad in (0, -1, 1.5, "2", True, 10**6):
        with pytest.raises(ConfigError, match="threads"):
            Config(shape=sphere(), threads=bad)
    assert Config(shape=sphere(), threads=3).thread_count == 3
    assert Config(shape=sphere()).thread_count == 1  # serial unless asked
    assert Config(shape=sphere(), threads=None).thread_count == max(1, len(os.sched_getaffinity(0)))


def test_the_cli_takes_threads(tmp_path, monkeypatch, capsys):
    """``sdbd deposit --threads K`` writes the files of ``--threads 1``; a bad K is one line, exit 2."""
    monkeypatch.chdir(tmp_path)
    outputs = {}
    for threads in ("1", "2", "auto"):
        assert main(["deposit", "0.01", "7", "3", "0", "150", "1", f"t{threads}", "--threads", threads, "--quiet"]) == 0
        outputs[threads] = (tmp_path / "positions" / f"positionst{threads}").read_bytes()
    assert outputs["1"] == outputs["2"] == outputs["auto"] and len(outputs["1"]) > 1000
    assert main(["deposit", "0.01", "7", "3", "0", "15", "1", "bad", "--threads", "0", "--quiet"]) == 2
    message = capsys.readouterr().err.strip().splitlines()
    assert len(message) == 1 and message[0].startswith("sdbd deposit") and "threads" in message[0], message


def test_a_sweep_case_runs_on_one_thread_unless_told():
    (case,) = expand({"grid": {"shape": "sphere", "count": 10}})
    assert case.config.threads == 1
    (told,) = expand({"grid": {"shape": "sphere", "count": 10, "threads": 2}})
    assert told.config.threads == 2 and told.folder == case.folder  # the pile does not depend on it
    for bad in ([1, 2], 0, "x", {"first": 1, "last": 2}):
        with pytest.raises(ConfigError, match="grid.threads"):
            expand({"grid": {"shape": "sphere", "threads": bad}})
