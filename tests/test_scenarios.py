"""Scenarios with analytic answers (spec §12.11-13): one sphere dropped on fixed spheres."""

from __future__ import annotations

import numpy as np
import pytest

from sdbd.config import Config
from sdbd.deposition import Deposition
from sdbd.descent.state import FALL_ON_SPHERE, LOCKED, ON_GROUND
from sdbd.shape_library import sphere

MID = 1500.0  # centre of the default 3000 x 3000 cell


def drop_one(fixed, x, y):
    """Deposit one sphere (R = 30) at (x, y) over fixed spheres of radius 30; return it and its trace."""
    fixed = np.asarray(fixed, dtype=float)
    config = Config(
        shape=sphere(),
        count=1,
        boundary=(fixed, np.full(len(fixed), 30.0)),
        drop_position=lambda stream, box: (x, y),
    )
    run = Deposition(config)
    trace = run.trace_next()
    settled = run.step()
    return settled, trace


@pytest.mark.parametrize("b", [5.0, 23.7, 41.0, 59.0])
def test_sphere_rolls_off_a_sphere_on_the_floor(b):
    settled, trace = drop_one([(MID, MID, 30.0)], MID + b, MID)
    assert trace.events[0]["state"]["event"] == FALL_ON_SPHERE
    first_contact_height = trace.events[0]["centre"][2]
    assert first_contact_height == pytest.approx(30 + np.sqrt(3600 - b * b), abs=1e-9)
    # rolls in the xz plane, away from the fixed sphere, down to the floor beside it
    assert np.allclose(trace.events["centre"][:, 1], MID, atol=1e-9)
    assert settled.status == ON_GROUND
    assert np.allclose(settled.centres[0], (MID + 60.0, MID, 30.0), atol=1e-9)


@pytest.mark.parametrize("d, x0", [(70.0, 3.0), (100.0, -12.5), (119.0, 40.0)])
def test_sphere_between_two_spheres_leaves_the_degenerate_plane(d, x0):
    """The pair rotation starts with the cm exactly above the axis (§7.1): the sphere must still
    end on the floor touching both fixed spheres, on one side or the other."""
    fixed = [(MID - d / 2, MID, 30.0), (MID + d / 2, MID, 30.0)]
    settled, _ = drop_one(fixed, MID + x0, MID)
    side = np.sqrt(3600 - d * d / 4)
    final = settled.centres[0]
    assert settled.status == ON_GROUND
    assert final[0] == pytest.approx(MID, abs=1e-7)
    assert abs(final[1] - MID) == pytest.approx(side, abs=1e-7)
    assert final[2] == pytest.approx(30.0, abs=1e-9)


def triangle(circumradius):
    angles = np.pi / 2 + 2 * np.pi * np.arange(3) / 3
    return [(MID + circumradius * np.cos(a), MID + circumradius * np.sin(a), 30.0) for a in angles]


@pytest.mark.parametrize("circumradius", [20 * np.sqrt(3) + 1e-3, 40.0, 52.0, 59.0])
def test_sphere_rests_on_a_triangle_of_spheres(circumradius):
    settled, _ = drop_one(triangle(circumradius), MID + 0.37, MID - 0.21)
    assert settled.status == LOCKED
    expected = (MID, MID, 30 + np.sqrt(3600 - circumradius**2))
    assert np.allclose(settled.centres[0], expected, atol=1e-8)


def test_sphere_dropped_just_outside_an_edge_rolls_off():
    circumradius = 45.0
    # the edge opposite the top vertex lies at y = MID - circumradius / 2
    settled, _ = drop_one(triangle(circumradius), MID + 1.0, MID - circumradius / 2 - 0.5)
    assert settled.status == ON_GROUND
    assert settled.centres[0, 2] == pytest.approx(30.0, abs=1e-9)


def square_floor(side=3000.0, spacing=60.0):
    """Fixed spheres R = 30 touching in a square lattice on the floor, filling the cell."""
    ticks = np.arange(spacing / 2, side, spacing)
    x, y = np.meshgrid(ticks, ticks)
    return np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 30.0)])


def test_spheres_roll_on_a_floor_of_fixed_spheres():
    """A rough floor (spec §1.4 of the original's description): the pockets of a square lattice
    are too narrow to reach the sticky ground, so every sphere of the first layer ends in a
    pocket, touching four floor spheres, at 30 + sqrt(3600 - 2 * 30**2)."""
    floor = square_floor()
    run = Deposition(Config(shape=sphere(), count=300, boundary=(floor, np.full(len(floor), 30.0))))
    settled = run.run()
    assert not any(s.status == ON_GROUND for s in settled)
    packing = run.packing()
    assert np.array_equal(packing.centres[: len(floor)], floor)  # boundary first, unchanged
    pocket = 30 + np.sqrt(3600 - 2 * 30.0**2)
    lowest = min(s.centres[0, 2] for s in settled)
    assert lowest == pytest.approx(pocket, abs=1e-7)
    first_layer = [s for s in settled if s.centres[0, 2] < pocket + 1e-6]
    assert len(first_layer) > 200
    for s in first_layer:  # sits over a pocket centre of the lattice
        offset = np.mod(s.centres[0, :2] + 30.0, 60.0) - 30.0  # lattice nodes at multiples of 60
        assert np.allclose(offset, 0.0, atol=1e-6)
