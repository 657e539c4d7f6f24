"""Every path of the descent kernels, driven by hand-made scenarios (tiny piles, chosen poses,
small limits), and the batch kernel against the one-particle path on piles with collapses and
nudges.

The reference runs never reach some of these paths (hanging on one contact, the on-top nudge,
the slow-progress and event-count guards, a stop request), so each gets a scenario whose outcome
is known from geometry alone.
"""

from __future__ import annotations

import dataclasses
import threading

import numpy as np
import pytest

from sdbd.config import TOLERANCES, Cell, Config
from sdbd.deposition import Deposition
from sdbd.results import RunStopped
from sdbd.descent.settle import settle
from sdbd.descent.state import (
    COLLAPSED,
    EVENT_LIMIT,
    HANGING_ONE,
    ON_GROUND,
    STALLED,
    STATE,
    STOPPED,
    TRACE_EVENT,
    Body,
    make_rules,
)
from sdbd.pile import Pile
from sdbd.random_stream import reference_state
from sdbd.shape_library import sphere, spiky

MID = 1500.0


def descend(offsets, radii, centre, fixed, fixed_radii, rotation=None, tolerances=TOLERANCES, trace_rows=1000, stop=False):
    """One cluster (body ``offsets`` about its cm, ``radii``) dropped from ``centre`` onto the fixed
    spheres, with the engine's kernel: ``(status, events, centre, rotation, trace, stream)``."""
    pile = Pile((3000.0, 3000.0), max(30.0, float(np.max(fixed_radii))))
    pile.add(np.asarray(fixed, float), np.asarray(fixed_radii, float), particle=-1)
    pile.reserve_height(float(np.max(np.asarray(fixed)[:, 2])) + 1000.0)
    rotation = np.eye(3) if rotation is None else np.array(rotation, float)
    centre = np.array(centre, float)
    states = np.zeros(1, STATE)
    trace = np.zeros(trace_rows, TRACE_EVENT)
    stream = reference_state(1)
    events = settle(
        Body(np.asarray(offsets, float), np.asarray(radii, float), rotation, centre), pile.kernel_arrays(),
        make_rules(tolerances, 0.01), stream, len(radii) == 1, states, trace,
        np.ones(1, np.int64) if stop else np.zeros(1, np.int64),
    )
    return int(states[0]["status"]), events, centre, rotation, trace[: min(events, trace_rows)], stream


def test_hanging_on_one_contact():
    """A crook over a floating sphere: the top sphere lands just off the top of the fixed sphere,
    the arm beside it swings under it, and the centre of mass ends straight below its centre
    (the rotation's bottom, R1-d) with the contact sphere above the fixed centre's level."""
    body = np.array([(0, 0, 0), (60, 0, 0), (80, 0, -100), (80, 0, -160), (80, 0, -220)], float)
    offsets = body - body.mean(axis=0)
    fixed = np.array([(MID, MID, 600.0)])
    start = fixed[0] + (5.0, 0.0, 0.0) - offsets[0] + (0, 0, 100.0)  # sphere 0 above, 5 off
    status, events, cm, rotation, trace, _ = descend(offsets, np.full(5, 30.0), start, fixed, [30.0])
    assert status == HANGING_ONE
    assert trace[-1]["state"]["contacts"] == 1 and trace[-1]["state"]["fixed_sphere"][0] == 0
    assert np.allclose(cm[:2], fixed[0, :2], atol=1e-8)  # straight below the fixed centre
    assert cm[2] < fixed[0, 2]
    top = cm + rotation @ offsets[0]
    assert top[2] > fixed[0, 2]
    assert np.linalg.norm(top - fixed[0]) == pytest.approx(60.0, abs=1e-8)


def test_on_top_nudge_draws_and_rolls_off():
    """A sphere dropped exactly over a fixed sphere: the one-contact axis is undefined, the fixed
    centre is nudged (two draws, spec §7.1) and the sphere rolls off onto the floor beside it."""
    fixed = np.array([(MID, MID, 30.0)])
    status, _, cm, _, trace, stream = descend(np.zeros((1, 3)), [30.0], (MID, MID, 200.0), fixed, [30.0])
    assert trace[1]["state"]["draws"] == 2  # the roll after the fall drew the nudge
    assert not np.array_equal(stream, reference_state(1))
    assert status == ON_GROUND
    assert np.hypot(*(cm[:2] - fixed[0, :2])) == pytest.approx(60.0, abs=1e-6)
    assert cm[2] == pytest.approx(30.0, abs=1e-9)


def test_stop_flag_leaves_the_particle_unsettled():
    status, events, *_ = descend(np.zeros((1, 3)), [30.0], (MID, MID, 200.0), np.array([(MID, MID + 10, 30.0)]), [30.0], stop=True)
    assert (status, events) == (STOPPED, 0)


def test_event_limit_freezes_the_particle():
    limited = dataclasses.replace(TOLERANCES, max_events=2)
    fixed = np.array([(MID, MID, 30.0)])
    status, events, *_ = descend(np.zeros((1, 3)), [30.0], (MID + 20.0, MID, 200.0), fixed, [30.0], tolerances=limited)
    assert (status, events) == (EVENT_LIMIT, 2)
    run = Deposition(Config(shape=spiky(3), count=30, tolerances=limited))
    settled = run.run()
    assert len(settled) == 30 and max(s.events for s in settled) <= 2
    assert any(s.status == EVENT_LIMIT for s in settled)


def test_slow_progress_stops_the_particle():
    """A window of 2 events and a progress required larger than any descent: every particle
    still moving after the second window (events 3-4) is STALLED; without redrop it stays."""
    slow = dataclasses.replace(TOLERANCES, slow_events=2, slow_distance=1e6)
    run = Deposition(Config(shape=spiky(3), count=40, redrop=False, tolerances=slow))
    settled = run.run()
    stalled = [s for s in settled if s.status == STALLED]
    assert stalled and all(s.events == 4 for s in stalled)
    assert all(s.events <= 4 for s in settled)
    assert run.packing().n_particles == 40


def test_redrop_false_freezes_a_collapsed_particle():
    """Spiky n = 2, Δφ = 0.05, seed 1: particle 257 collapses (a fixed sphere touching two of
    its spheres); without redrop it is placed where it stopped, and the run goes on."""
    run = Deposition(Config(shape=spiky(2), count=300, dphi=0.05, redrop=False))
    settled = run.run()
    assert settled[257].status == COLLAPSED and run.redrops == 0
    assert run.packing().n_particles == 300
    again = Deposition(Config(shape=spiky(2), count=300, dphi=0.05, redrop=True))
    again.run()
    assert again.redrops >= 1  # the same particle is redropped when asked


def same_run(a: Deposition, b: Deposition) -> None:
    assert np.array_equal(a.packing().centres, b.packing().centres)
    assert np.array_equal(a.stream.state, b.stream.state)
    assert a.total_events == b.total_events and a.redrops == b.redrops


@pytest.mark.slow
def test_batch_equals_step_through_a_redrop():
    """Spiky, Δφ = 0.003 on a 1200 x 1200 cell, seed 21: particle 47 collapses and is redropped;
    the batch kernel (which hands it to the one-particle path) gives the step-by-step run exactly.
    (Seed 1 on the 3000 cell redropped particle 2686 where this test was first written; with numba
    0.68.1 here it does not: whether a descent ends in a collapse is sensitive to rounding.)"""
    config = Config(shape=spiky(3), count=60, dphi=0.003, seed=21, cell=Cell.square(1200.0))
    batch, steps = Deposition(config), Deposition(config)
    batch.run()
    for _ in range(config.count):
        steps.step()
    assert batch.redrops == 1 and np.flatnonzero(batch.outcomes().redrops).tolist() == [47]
    same_run(batch, steps)


def test_batch_equals_step_with_nudges():
    """Every sphere dropped at the same point lands exactly on top of the first: on-top nudges
    draw from the stream (the batch kernel returns after each)."""
    config = Config(shape=sphere(), count=40, cell=Cell.square(900.0), drop_position=lambda s, box: (450.0, 450.0))
    batch, steps = Deposition(config), Deposition(config)
    batch.run()
    for _ in range(config.count):
        steps.step()
    assert len(batch._stream_marks) > 3  # the stream moved during the deposition
    same_run(batch, steps)


def test_trace_longer_than_its_buffer():
    run = Deposition(Config(shape=spiky(3), count=60, seed=3))
    run.run(50)
    full = run.trace_next()
    while len(full) < 6:  # a particle with a few events
        run.step()
        full = run.trace_next()
    short = run.trace_next(max_events=3)
    assert len(full) > 3 and not full.truncated
    assert len(short) == 3 and short.truncated and short.total_events == len(full)
    assert np.array_equal(short.events, full.events[:3])
    assert np.array_equal(short.settled.centres, full.settled.centres)


def test_trace_pose_is_the_engine_pose():
    run = Deposition(Config(shape=spiky(3), count=60, seed=3))
    run.run(50)
    trace = run.trace_next()
    for k in range(len(trace)):
        rotation, centre = trace.pose(k, 1.0)
        assert np.array_equal(rotation, trace.events[k]["rotation"])
        assert np.array_equal(centre, trace.events[k]["centre"])
        rotation, centre = trace.pose(k, 0.0)
        before = trace.pose_after(k)
        assert np.array_equal(rotation, before[0]) and np.array_equal(centre, before[1])
    assert np.array_equal(trace.pose(len(trace) - 1, 1.0)[1], trace.settled.centre_of_mass)
    with pytest.raises(IndexError):
        trace.pose(len(trace), 0.5)


@pytest.mark.slow  # two runs of a pile
def test_request_stop_mid_run_then_continue_identically():
    """A stop requested from another thread while the batch kernel runs: the run returns with
    whole particles, the stream as before the particle in flight; cleared, it continues to the
    same pile as an uninterrupted run."""
    config = Config(shape=spiky(3), count=8000)
    run = Deposition(config)
    timer = threading.Timer(0.2, run.request_stop)
    timer.start()
    run.run()
    timer.join()
    if run.done:
        pytest.skip("the run finished before the stop request")
    assert run.stop_requested
    stopped_at = run.settled
    assert run.packing().n_particles == stopped_at
    with pytest.raises(RunStopped):
        run.step()
    assert run.settled == stopped_at
    run.stop_flag[0] = 0
    run.run()
    whole = Deposition(config)
    whole.run()
    same_run(whole, run)



def test_numba_cache_is_keyed_on_the_engine_sources():
    """tests/conftest.py points numba's cache at a folder named by a hash of engine/**/*.py."""
    import hashlib
    import os
    from pathlib import Path

    import numba

    engine = Path(__file__).resolve().parent.parent / "engine"
    digest = hashlib.sha256()
    for path in sorted(engine.rglob("*.py")):
        digest.update(path.relative_to(engine).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    folder = Path(os.environ["NUMBA_CACHE_DIR"])
    assert folder.name == digest.hexdigest()[:16]
    assert Path(numba.config.CACHE_DIR) == folder


def test_redrops_are_limited(monkeypatch):
    """A particle that stalls wherever it lands is redropped REDROP_LIMIT times, then left: spheres
    on a floor of touching spheres (they never fall to the ground in one event) with a window of
    one event and a progress no descent makes."""
    import sdbd.deposition

    monkeypatch.setattr(sdbd.deposition, "REDROP_LIMIT", 5)
    slow = dataclasses.replace(TOLERANCES, slow_events=1, slow_distance=1e6)
    ticks = np.arange(30.0, 3000.0, 60.0)
    x, y = np.meshgrid(ticks, ticks)
    floor = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 30.0)])
    run = Deposition(Config(shape=sphere(), count=3, tolerances=slow, boundary=(floor, np.full(len(floor), 30.0))))
    settled = run.run()
    assert [s.status for s in settled] == [STALLED] * 3
    assert [s.redrops for s in settled] == [5] * 3
