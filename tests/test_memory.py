"""Compact storage gives the same run: particles redrawn by block, outcomes in arrays, the pile
shared by `packing()`, the overlap count on the grid, positions written in chunks."""

from __future__ import annotations

import numpy as np
import pytest

import sdbd.packing_files
import sdbd.source
from sdbd.analysis import overlap_audit
from sdbd.checkpoint import load_checkpoint, save_checkpoint
from sdbd.config import Cell, Config
from sdbd.deposition import Deposition
from sdbd.errors import ConfigError
from sdbd.mixture import SizeDistribution, Species
from sdbd.packing_files import format_positions, write_positions
from sdbd.pile import Pile
from sdbd.random_stream import RandomStream
from sdbd.shape_library import cube, rod, sphere, spiky
from sdbd.shapes import Shape
from sdbd.source import DrawnParticles, ParticleSource

from . import naive

CELL = Cell.square(900.0)
SHAPES = {
    "sphere": sphere(),
    "spiky3": spiky(3),
    "cube3": cube(3),
    "dimer": Shape.custom([(0, 0, 0), (60.5, 0, 0)], [30.0, 29.0], jitter=True),
}


#: name -> (species, largest particle's spheres): size distributions and mixtures, drawn in blocks too
MIXTURES = {
    "lognormal spheres": ((Species(sphere(), 1.0, SizeDistribution("lognormal", 1.0, 0.2)),), 1),
    "sized table spiky": ((Species(spiky(3), 1.0, SizeDistribution("table", sizes=(0.8, 1.3), fractions=(0.4, 0.6))),), 13),
    "spiky, cube, spheres": ((Species(spiky(3), 0.3), Species(cube(3), 0.5, SizeDistribution("normal", 1.0, 0.1)),
                              Species(sphere(), 0.2, SizeDistribution("uniform", 2.0, 0.3))), 26),
    "rods, dimers": ((Species(rod(4), 0.5), Species(SHAPES["dimer"], 0.5, SizeDistribution("lognormal", 1.0, 0.1))), 7),
}


def same_particle(a, b) -> bool:
    return all(np.array_equal(getattr(a, f), getattr(b, f)) for f in ("offsets", "radii", "rotation", "centre")) and (
        a.species == b.species)


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_redrawn_blocks_are_the_particles_drawn_one_by_one(monkeypatch, name):
    shape = SHAPES[name]
    monkeypatch.setattr(sdbd.source, "BLOCK_SPHERES", 7 * len(shape.radii))  # 7 particles a block
    one_by_one = ParticleSource(shape, CELL.box, RandomStream(3))
    expected = one_by_one.draw_all(30)
    source = ParticleSource(shape, CELL.box, RandomStream(3))
    drawn = DrawnParticles(source, 30)
    assert drawn.block_size == 7 and len(drawn) == 30
    assert np.array_equal(source.stream.state, one_by_one.stream.state)  # all drawn up front
    for i in [29, 0, 13, 14, 6, 7, 28, 1]:  # blocks out of order: each redrawn from its state
        assert same_particle(drawn[i], expected[i]), i
    assert same_particle(drawn[-1], expected[-1])
    assert np.array_equal(source.stream.state, one_by_one.stream.state)  # redrawing leaves it
    with pytest.raises(IndexError):
        drawn.block_of(30)


@pytest.mark.parametrize("name", sorted(MIXTURES))
def test_redrawn_blocks_of_a_mixture_are_the_particles_drawn_one_by_one(monkeypatch, name):
    """Particles of size distributions and mixtures, drawn and redrawn by block in a kernel, are
    those `ParticleSource.draw` makes one by one in Python, bit for bit."""
    species, largest = MIXTURES[name]
    monkeypatch.setattr(sdbd.source, "BLOCK_SPHERES", 7 * largest)  # 7 particles a block
    one_by_one = ParticleSource(sphere(), CELL.box, RandomStream(3), species=species)
    expected = one_by_one.draw_all(40)
    source = ParticleSource(sphere(), CELL.box, RandomStream(3), species=species)
    drawn = DrawnParticles(source, 40)
    assert drawn.block_size == 7 and not drawn.uniform
    assert np.array_equal(source.stream.state, one_by_one.stream.state)
    assert drawn.species.tolist() == [p.species for p in expected]
    assert drawn.sphere_counts.tolist() == [len(p.radii) for p in expected]
    for i in [39, 0, 13, 14, 6, 7, 38, 1, 20]:
        assert same_particle(drawn[i], expected[i]), i
    assert np.array_equal(source.stream.state, one_by_one.stream.state)
    if len(species) > 1:
        assert len(set(drawn.species.tolist())) == len(species)


def test_a_drop_position_with_state_of_its_own_is_kept_not_redrawn(monkeypatch):
    monkeypatch.setattr(sdbd.source, "BLOCK_SPHERES", 4)

    def counter():
        calls = []

        def along_x(stream, box):
            calls.append(1)
            return 10.0 * len(calls), box[1] * stream.uniform()

        return along_x

    expected = ParticleSource(sphere(), CELL.box, RandomStream(2), counter()).draw_all(10)
    drawn = DrawnParticles(ParticleSource(sphere(), CELL.box, RandomStream(2), counter()), 10)
    assert all(same_particle(drawn[i], expected[i]) for i in (9, 0, 5))
    assert drawn[9].centre[0] == 100.0


@pytest.mark.parametrize("name, count", [("sphere", 300), ("spiky3", 60), ("dimer", 100),
                                         ("lognormal spheres", 300), ("spiky, cube, spheres", 60)])
def test_runs_across_many_blocks_equal_one_block(monkeypatch, name, count):
    """The batch call site numbers particles across blocks: same pile, particle ids, outcomes."""
    if name in MIXTURES:
        config = Config(species=MIXTURES[name][0], count=count, cell=Cell.square(1500.0), seed=4)
        largest = MIXTURES[name][1]
    else:
        config = Config(shape=SHAPES[name], count=count, cell=CELL, seed=4)
        largest = len(SHAPES[name].radii)
    whole = Deposition(config)
    a = whole.run()
    monkeypatch.setattr(sdbd.source, "BLOCK_SPHERES", 11 * largest)
    blocks = Deposition(config)
    b = list(blocks.run(count // 3)) + list(blocks.run())
    assert blocks.particles.block_size == 11
    for field in ("centres", "radii", "particle"):
        assert np.array_equal(getattr(whole.packing(), field), getattr(blocks.packing(), field))
    assert [(s.index, s.events, s.status, s.contacts) for s in a] == [(s.index, s.events, s.status, s.contacts) for s in b]
    assert all(np.array_equal(x.rotation, y.rotation) and np.array_equal(x.centres, y.centres) for x, y in zip(a, b))
    assert whole.total_events == blocks.total_events


def test_outcomes_are_the_settled_values_and_minus_one_for_placed_particles():
    run = Deposition(Config(shape=spiky(3), count=30, cell=CELL, seed=2))
    settled = run.run(20)
    stepped = run.step()
    run.place_next(stepped.centres + np.array([0.0, 0.0, 200.0]))  # put by hand, not simulated
    outcomes = run.outcomes()
    assert len(outcomes.events) == 22
    assert list(outcomes.events[:20]) == [s.events for s in settled]
    assert list(outcomes.status[:20]) == [s.status for s in settled]
    assert list(outcomes.contacts[:20]) == [s.contacts for s in settled]
    assert (outcomes.events[20], outcomes.status[20], outcomes.redrops[20]) == (stepped.events, stepped.status, 0)
    assert (outcomes.events[21], outcomes.status[21], outcomes.contacts[21], outcomes.redrops[21]) == (-1, -1, -1, -1)
    assert run.total_events == int(outcomes.events[:21].sum())
    with pytest.raises(ValueError):
        outcomes.events[0] = 5  # read-only views
    assert settled[-1].index == 19 and settled[-20].index == 0 and len(settled[5:8]) == 3
    with pytest.raises(IndexError):
        settled[20]


def test_place_next_takes_exactly_the_particles_spheres():
    run = Deposition(Config(shape=spiky(3), count=3, cell=CELL, seed=2))
    with pytest.raises(ConfigError, match="13 of each"):
        run.place_next(np.full((12, 3), 100.0))
    assert run.settled == 0 and run.pile.count == 0


def test_packing_shares_the_pile_and_never_changes():
    run = Deposition(Config(shape=sphere(), count=200, cell=CELL, seed=2))
    run.run(100)
    packing = run.packing()
    before = packing.centres.copy()
    run.run()
    assert np.array_equal(packing.centres, before) and packing.n_spheres == 100
    assert np.shares_memory(packing.centres, run.packing().centres)
    assert not packing.centres.flags.writeable


def test_the_pile_keeps_its_own_size_and_top(monkeypatch):
    """The batch kernel adds each particle to the pile through the pile's own arrays (blocks of 11
    particles here): the pile's size, top and particle numbers are what it holds, and nothing else
    can set them."""
    monkeypatch.setattr(sdbd.source, "BLOCK_SPHERES", 11 * 13)
    run = Deposition(Config(shape=spiky(3), count=40, cell=CELL, seed=2))
    run.run(25)
    run.run()
    pile = run.pile
    assert run.particles.block_size == 11
    assert pile.count == 40 * 13 == len(pile.packing().radii)
    assert pile.top == float(np.max(pile.centres[:, 2] + pile.radii))
    assert np.array_equal(pile.particle, np.repeat(np.arange(40), 13))
    with pytest.raises(AttributeError):
        pile.count = 0
    with pytest.raises(AttributeError):
        pile.top = 0.0


def naive_overlaps(centres, radii, box, tolerance):
    """Every pair, minimum image: (count, worst)."""
    delta = naive.minimum_image(centres[:, None, :] - centres[None, :, :], box)
    gap = np.sqrt((delta**2).sum(-1)) - radii[:, None] - radii[None, :]
    upper = np.triu(np.ones_like(gap, dtype=bool), 1)
    bad = upper & (gap < -tolerance)
    return int(bad.sum()), float(-gap[bad].min(initial=0.0))


@pytest.mark.parametrize("side", [100.0, 150.0, 200.0, 900.0])  # 1, 2, 3 and 13 grid cells a period
def test_grid_overlap_count_equals_every_pair_and_the_audit(side):
    rng = np.random.default_rng(int(side))
    count = 300
    radii = rng.uniform(10.0, 30.0, count)
    centres = np.column_stack([rng.uniform(-side, 2 * side, count), rng.uniform(0, side, count), radii + rng.uniform(0, 400, count)])
    pile = Pile((side, side), 30.0)
    pile.add(centres, radii, particle=np.arange(count))
    pairs, worst = pile.overlaps(1e-6)
    expected = naive_overlaps(pile.centres.copy(), radii, (side, side), 1e-6)
    assert pairs > 10
    assert (pairs, worst) == pytest.approx(expected, abs=1e-12)
    audit = overlap_audit(pile.packing(), 1e-6)
    assert (audit.count, audit.worst) == pytest.approx((pairs, worst), abs=1e-12)


def test_a_deposited_pile_has_no_overlaps():
    run = Deposition(Config(shape=spiky(3), count=80, cell=CELL, seed=1))
    run.run()
    assert run.pile.overlaps(run.config.tolerances.overlap) == (0, 0.0)
    assert Pile(CELL.box, 30.0).overlaps(0.0) == (0, 0.0)


def test_positions_written_in_chunks_are_the_whole_text(monkeypatch, tmp_path):
    run = Deposition(Config(shape=spiky(3), count=5, cell=CELL, seed=1))
    run.run()
    monkeypatch.setattr(sdbd.packing_files, "WRITE_CHUNK", 7)  # 65 spheres: 10 chunks
    write_positions(tmp_path / "positions", run.packing())
    text = (tmp_path / "positions").read_text()
    assert text == format_positions(run.packing())
    assert len(text.splitlines()) == 65


def test_restore_with_a_boundary_continues_as_the_uninterrupted_run(tmp_path):
    """Restoring puts a checkpoint's particles back at once (boundary spheres first, skipped):
    the run then goes on exactly as one that was never stopped."""
    floor = np.array([(x, 450.0, 30.0) for x in np.arange(30.0, 900.0, 60.0)])
    config = Config(shape=spiky(3), count=40, cell=CELL, seed=3, boundary=(floor, np.full(len(floor), 30.0)))
    whole = Deposition(config)
    whole.run()
    first = Deposition(config)
    first.run(25)
    save_checkpoint(tmp_path / "ck.npz", first, {"test": 1})
    resumed = Deposition(config)
    load_checkpoint(tmp_path / "ck.npz", resumed, {"test": 1})
    assert resumed.settled == 25 and resumed.total_events == first.total_events
    assert list(resumed.outcomes().events) == [-1] * 25  # a checkpoint keeps totals only
    resumed.run()
    for field in ("centres", "radii", "particle"):
        assert np.array_equal(getattr(whole.packing(), field), getattr(resumed.packing(), field))
    assert whole.total_events == resumed.total_events
