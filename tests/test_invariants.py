"""Invariants on piles of every shape (spec §12.1-10), checked independently of the engine."""

from __future__ import annotations

import numpy as np
import pytest

from sdbd.config import TOLERANCES, Cell, Config
from sdbd.deposition import Deposition
from sdbd.descent.state import COLLAPSED, GROUND, HANGING_ONE, HANGING_TWO, STALLED
from sdbd.mixture import SizeDistribution, Species
from sdbd.shape_library import cube, sphere, spiky
from sdbd.shapes import Shape
from sdbd.source import random_rotation

from . import naive

CELL = Cell.square(900.0)
SHAPES = {
    "sphere": (sphere(), 400),
    "spiky3": (spiky(3), 150),
    "cube3": (cube(3), 80),
    "dimer": (Shape.custom([(0, 0, 0), (60.5, 0, 0)], [30.0, 29.0], jitter=True), 250),
}
TOUCH = 1e-6  # gap below which spheres count as touching in these checks (residuals are ~1e-8)


@pytest.fixture(scope="module", params=sorted(SHAPES))
def pile(request):
    shape, count = SHAPES[request.param]
    run = Deposition(Config(shape=shape, count=count, cell=CELL, seed=7))
    settled = run.run()
    return request.param, run, settled


def test_no_overlaps_and_nothing_below_the_floor(pile):
    _, run, _ = pile
    packing = run.packing()
    c, r = packing.centres, packing.radii
    for i in range(len(r)):
        gap = np.linalg.norm(naive.minimum_image(c[i + 1 :] - c[i], packing.box), axis=1) - (r[i + 1 :] + r[i])
        assert gap.min(initial=np.inf) >= -TOLERANCES.overlap, f"sphere {i} overlaps"
    assert np.all(c[:, 2] - r >= -TOLERANCES.overlap)


def test_clusters_stay_rigid(pile):
    _, run, settled = pile
    for s in settled:
        body = run.particles[s.index].offsets
        generated = np.linalg.norm(body[:, None] - body[None], axis=-1)
        final = np.linalg.norm(naive.minimum_image(s.centres[:, None] - s.centres[None], CELL.box), axis=-1)
        assert np.abs(final - generated).max() < 1e-8


def contacts_of(index, cm, run):
    """Proximity contacts of particle ``index`` (centre of mass ``cm``) with earlier particles:
    (fixed centre image, cluster sphere centre) pairs, the spheres taken next to the cm (the
    pile stores them wrapped one by one), and whether it touches the floor."""
    packing = run.packing()
    mine = packing.particle == index
    earlier = packing.particle < index
    fixed, moving = [], []
    for centre, radius in zip(packing.centres[mine], packing.radii[mine]):
        centre = cm + naive.minimum_image(centre - cm, packing.box)
        delta = naive.minimum_image(packing.centres[earlier] - centre, packing.box)
        gap = np.linalg.norm(delta, axis=1) - (packing.radii[earlier] + radius)
        for k in np.flatnonzero(gap < TOUCH):
            fixed.append(centre + delta[k])
            moving.append(centre)
    floor = np.any(packing.centres[mine, 2] - packing.radii[mine] < TOUCH)
    return np.array(fixed), np.array(moving), floor


def is_stable(fixed, moving, floor, cm):
    """Spec §12.3: on the floor, hanging on one or two contacts, or no feasible motion."""
    if floor:
        return True
    for p in fixed:
        if cm[2] < p[2] and np.hypot(*(cm - p)[:2]) < 1e-6:
            return True
    for i in range(len(fixed)):
        for j in range(i):
            axis = fixed[j] - fixed[i]
            if np.linalg.norm(axis) < 1e-9:
                continue
            axis = axis / np.linalg.norm(axis)
            radial = cm - fixed[i] - np.dot(cm - fixed[i], axis) * axis
            plane_normal = np.cross(axis, [0.0, 0.0, 1.0])
            if np.linalg.norm(plane_normal) > 1e-9 and radial[2] < 0:
                if abs(np.dot(radial, plane_normal / np.linalg.norm(plane_normal))) < 1e-6:
                    return True
    return len(fixed) >= 3 and naive.select_mode(fixed, moving, cm, TOLERANCES.eps_t) == ("stable",)


def test_every_settled_particle_is_stable(pile):
    _, run, settled = pile
    unstable = []
    for s in settled:
        if s.status in (COLLAPSED, STALLED):
            continue  # frozen by a guard, reported separately
        fixed, moving, floor = contacts_of(s.index, s.centre_of_mass, run)
        if not is_stable(fixed, moving, floor, s.centre_of_mass):
            unstable.append((s.index, s.status_name, len(fixed)))
    assert not unstable


def test_events_keep_contacts_descend_and_miss_no_collision(pile):
    """Every event of a sample of particles (§12.5-8): the cm rises by at most eps_z, active
    contacts stay closed, no sphere penetrates the pile, angles are forward, the cm is wrapped."""
    name, run, settled = pile
    packing = run.packing()
    for index in range(0, len(settled), max(1, len(settled) // 12)):
        trace = run.trace_particle(index)
        earlier = packing.particle < index
        pile_c, pile_r = packing.centres[earlier], packing.radii[earlier]
        offsets, radii = trace.particle.offsets, trace.particle.radii
        cm_before = trace.start_centre
        for row in trace.events:
            rotation = row["rotation"]
            cm = row["centre"]
            spheres = cm + offsets @ rotation.T
            assert cm[2] <= cm_before[2] + TOLERANCES.eps_z
            assert 0.0 <= cm[0] <= CELL.lx and 0.0 <= cm[1] <= CELL.ly
            if row["axis_direction"].any():
                assert row["angle"] > -1e-6
            if len(pile_r):
                for k in range(len(radii)):
                    delta = naive.minimum_image(pile_c - spheres[k], CELL.box)
                    gap = np.linalg.norm(delta, axis=1) - (pile_r + radii[k])
                    assert gap.min() >= -TOLERANCES.overlap
            state = row["state"]
            live = state["status"] not in (COLLAPSED, STALLED, HANGING_ONE, HANGING_TWO)
            for i in range(min(state["contacts"], 2) if live else 0):
                d, p = state["contact_sphere"][i], state["fixed_sphere"][i]
                if p == GROUND or p < 0:
                    continue
                delta = naive.minimum_image(packing.centres[p] - spheres[d], CELL.box)
                residual = np.linalg.norm(delta) - (packing.radii[p] + radii[d])
                assert abs(residual) < 1e-8
            cm_before = cm


def test_same_seed_same_pile_other_seed_other_pile():
    shape = spiky(3)
    first = Deposition(Config(shape=shape, count=60, cell=CELL, seed=11))
    again = Deposition(Config(shape=shape, count=60, cell=CELL, seed=11))
    other = Deposition(Config(shape=shape, count=60, cell=CELL, seed=12))
    for run in (first, again, other):
        run.run()
    assert np.array_equal(first.packing().centres, again.packing().centres)
    assert not np.allclose(first.packing().centres, other.packing().centres)


def uniform_drop(dx=0.0, turn=False):
    """The default drop position, shifted by ``dx`` or turned by 90° about the cell centre."""

    def drop(stream, box):
        x = box[0] / 2 + box[0] / 2 * stream.symmetric()
        y = box[1] / 2 + box[1] / 2 * stream.symmetric()
        return (box[0] - y, x) if turn else (x + dx, y)

    return drop


@pytest.mark.parametrize("shape, count, agree", [(sphere(), 300, 300), (spiky(3), 60, 30)])
def test_shifting_the_drops_shifts_the_pile(shape, count, agree):
    """§12.8: shifted initial placements (also across the boundary) give the shifted pile, up to
    round-off; spiky piles are compared over a leading part (rounding is amplified later)."""
    dx = 437.25
    plain = Deposition(Config(shape=shape, count=count, cell=CELL, drop_position=uniform_drop()))
    moved = Deposition(Config(shape=shape, count=count, cell=CELL, drop_position=uniform_drop(dx)))
    plain.run()
    moved.run()
    k = len(shape.radii)
    a = plain.packing().centres[: agree * k]
    b = moved.packing().centres[: agree * k] - (dx, 0.0, 0.0)
    assert np.abs(naive.minimum_image(b - a, CELL.box)).max() < 1e-7


def test_turning_the_problem_turns_the_pile():
    """§12.10 for spheres (orientation plays no part): drops turned by 90° about the cell centre
    give the turned pile."""
    plain = Deposition(Config(shape=sphere(), count=300, cell=CELL, drop_position=uniform_drop()))
    turned = Deposition(Config(shape=sphere(), count=300, cell=CELL, drop_position=uniform_drop(turn=True)))
    plain.run()
    turned.run()
    a = plain.packing().centres
    b = turned.packing().centres
    expected = np.column_stack([CELL.lx - a[:, 1], a[:, 0], a[:, 2]])
    assert np.abs(naive.minimum_image(b - expected, CELL.box)).max() < 1e-7


def test_random_rotations_are_isotropic_and_proper():
    from sdbd.random_stream import RandomStream

    stream = RandomStream(3)
    axes = np.array([random_rotation(stream.state) for _ in range(4000)])
    assert np.allclose(np.linalg.det(axes), 1.0)
    assert np.allclose(np.einsum("nij,nik->njk", axes, axes), np.eye(3), atol=1e-12)
    third = axes[:, :, 2]
    assert np.abs(third.mean(0)).max() < 0.05
    assert abs((third[:, 2] ** 2).mean() - 1 / 3) < 0.02


@pytest.mark.parametrize("particles, count", [
    ({"shape": sphere()}, 500), ({"shape": spiky(3)}, 120), ({"shape": cube(3)}, 40),
    ({"shape": sphere(), "size": SizeDistribution("lognormal", 1.0, 0.3)}, 400),
    ({"species": (Species(spiky(3), 0.4), Species(cube(2), 0.3, SizeDistribution("normal", 1.0, 0.1)),
                  Species(sphere(), 0.3, SizeDistribution("uniform", 1.2, 0.1)))}, 100),
])
def test_batched_run_equals_step_by_step(particles, count):
    """`Deposition.run` (many particles per kernel call, of one shape or of a mixture with sizes)
    and `step` give bit-identical piles, events and final states."""
    batched = Deposition(Config(**particles, count=count, cell=CELL, seed=5))
    stepped = Deposition(Config(**particles, count=count, cell=CELL, seed=5))
    a = batched.run()
    b = [stepped.step() for _ in range(count)]
    assert np.array_equal(batched.packing().centres, stepped.packing().centres)
    assert [(s.events, s.status, s.contacts) for s in a] == [(s.events, s.status, s.contacts) for s in b]
    assert all(np.array_equal(x.rotation, y.rotation) for x, y in zip(a, b))


def test_numpy_stream_mode_gives_its_own_valid_pile():
    reference = Deposition(Config(shape=spiky(3), count=40, cell=CELL, seed=5))
    modern = Deposition(Config(shape=spiky(3), count=40, cell=CELL, seed=5, rng="numpy"))
    again = Deposition(Config(shape=spiky(3), count=40, cell=CELL, seed=5, rng="numpy"))
    for run in (reference, modern, again):
        run.run()
    assert not np.allclose(reference.packing().radii, modern.packing().radii)
    assert np.array_equal(modern.packing().centres, again.packing().centres)
    c, r = modern.packing().centres, modern.packing().radii
    gaps = np.linalg.norm(naive.minimum_image(c[:, None] - c[None], CELL.box), axis=-1) - (r[:, None] + r[None])
    np.fill_diagonal(gaps, np.inf)
    assert gaps.min() >= -TOLERANCES.overlap
