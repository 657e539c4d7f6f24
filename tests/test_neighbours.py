"""The periodic cell's images and the grid's cells (`sdbd.neighbours`), and the grid searches
against their naive twins (`tests.naive.collisions`, `tests.naive.fall`), which try every fixed
sphere in every periodic image: the collision search along an arc (dense sampling of the rotation,
then bisection) and the free fall, on small cells so that arcs and columns cross the periodic
boundary."""

from __future__ import annotations

import numpy as np
import pytest

from sdbd.config import TOLERANCES
from sdbd.descent.falling import fall
from sdbd.descent.rolling import ClusterSpheres, Excluded, earliest_collision, no_candidate, rotation_frame
from sdbd.descent.state import NONE, ONE_COLLISION, STATE, make_rules
from sdbd.geometry import horizontal_axis
from sdbd.neighbours import (
    around,
    box_cells,
    cell_shift,
    fold,
    image_near,
    minimum_image,
    minimum_image_array,
    nearest_image,
    wrapped_cell,
)
from sdbd.pile import Grid, Pile

from . import naive
from .compiled import from_python

fall, earliest_collision, no_candidate, rotation_frame, horizontal_axis = (  # inner kernels, callable here
    from_python(f) for f in (fall, earliest_collision, no_candidate, rotation_frame, horizontal_axis)
)
around, box_cells, cell_shift, minimum_image, nearest_image, wrapped_cell = (
    from_python(f) for f in (around, box_cells, cell_shift, minimum_image, nearest_image, wrapped_cell)
)

BOX = 400.0
RNG = np.random.default_rng(88)
RULES = make_rules(TOLERANCES, 0.01)
IMAGES = naive.images((BOX, BOX))


def v(a):
    return tuple(float(x) for x in a)


def test_minimum_images_are_the_shortest_images_in_both_forms():
    delta = RNG.uniform(-1.4, 1.4, (500, 3)) * (BOX, 0.7 * BOX, 1000.0)
    box = (BOX, 0.7 * BOX)
    expected = naive.minimum_image(delta, box)
    assert np.array_equal(minimum_image_array(delta, box), expected)
    assert np.array_equal(fold(delta[:, 0], BOX), expected[:, 0])
    assert all(minimum_image(float(d), BOX) == e for d, e in zip(delta[:50, 0], expected[:50, 0]))  # the kernel form
    around_point = RNG.uniform(-0.4, 1.4, (500, 2)) * box
    images = image_near(delta[:, :2] % box, around_point, np.array(box))
    assert np.allclose(images, around_point + naive.minimum_image(delta[:, :2] % box - around_point, box), atol=1e-9)
    grid = Pile(box, 30.0).grid
    for point, centre in zip(delta[:50] % (*box, 2000.0), around_point[:50]):
        image = nearest_image(point[None, :], 0, (centre[0], centre[1], 0.0), grid)
        assert np.allclose(image, (*images_near(point, centre, box), point[2]), atol=1e-9)


def images_near(point, centre, box):
    """The image of ``point`` (x, y) nearest ``centre``, tried among the nine around the cell."""
    tried = [point[:2] + np.multiply(shift[:2], box) / BOX for shift in IMAGES]
    return min(tried, key=lambda image: float(np.hypot(*(image - centre))))


def test_the_cm_shift_brings_a_coordinate_back_into_the_cell():
    for x, shift in ((-1e-9, BOX), (0.0, 0.0), (BOX, 0.0), (BOX + 1e-9, -BOX), (BOX / 2, 0.0)):
        assert cell_shift(x, BOX) == shift


@pytest.mark.parametrize("cells", [1, 2, 3, 5])
def test_around_visits_a_cell_and_its_neighbours_each_once(cells):
    for cell in range(cells):
        visited = [around(cell, step, cells) for step in range(min(3, cells))]
        assert sorted(visited) == sorted({(cell + d) % cells for d in (-1, 0, 1)})


def test_box_cells_cover_the_box_with_each_cell_once():
    grid = Pile((BOX, 0.6 * BOX), 30.0).grid
    assert isinstance(grid, Grid) and grid.cells_x >= 3
    for _ in range(200):
        lo = RNG.uniform(-BOX, 2 * BOX, 3)
        hi = lo + RNG.uniform(0.0, 1.5 * BOX, 3)
        ix0, ix1, iy0, iy1, iz0, iz1 = box_cells(tuple(lo), tuple(hi), grid, 8)
        for first, last, low, high, width, cells, period in (
            (ix0, ix1, lo[0], hi[0], grid.cell_x, grid.cells_x, grid.period_x),
            (iy0, iy1, lo[1], hi[1], grid.cell_y, grid.cells_y, grid.period_y),
        ):
            assert first <= low / width < first + 1
            assert last <= high / width < last + 1 or last - first == cells - 1  # covered, or a whole period
            wrapped = [wrapped_cell(i, cells, period) for i in range(first, last + 1)]
            assert len({w for w, _ in wrapped}) == last - first + 1  # each stored cell once
            assert all(0 <= w < cells and shift == (i - w) // cells * period
                       for i, (w, shift) in zip(range(first, last + 1), wrapped))
        assert 0 <= iz0 and iz1 <= 7


def random_pile(count, cluster, cluster_radii, radius=30.0):
    """Fixed spheres at random, none touching the cluster in any image, and the grid of them."""
    centres = []
    while len(centres) < count:
        q = np.array((RNG.uniform(0, BOX), RNG.uniform(0, BOX), RNG.uniform(60.0, 320.0)))
        if all(np.linalg.norm(x - (q + s)) > r + radius + 1e-3 for x, r in zip(cluster, cluster_radii) for s in IMAGES):
            centres.append(q)
    pile = Pile((BOX, BOX), radius)
    pile.add(np.array(centres), np.full(count, radius), particle=-1)
    pile.reserve_height(1000.0)
    return pile


@pytest.mark.parametrize("cases, least_hits", [(8, 1), pytest.param(40, 10, marks=pytest.mark.slow)])
def test_collision_search_along_an_arc_matches_every_image_sampled(cases, least_hits):
    across = hits = 0
    for case in range(cases):
        c = np.array((RNG.uniform(-30, 30) % BOX, RNG.uniform(-30, 30) % BOX, 200.0))
        offsets = RNG.uniform(-60, 60, (3, 3))
        world = c + offsets
        radii = np.full(3, 30.0)
        pile = random_pile(120, world, radii)
        p = c + np.array((RNG.uniform(-50, 50), RNG.uniform(-50, 50), RNG.uniform(-60, -10)))
        n = horizontal_axis(v(c), v(p))
        frame = rotation_frame(v(c), v(p), n)
        towards = (c - p) / np.linalg.norm(c - p)
        bottom = np.arctan2(np.dot(n, np.cross(towards, (0, 0, -1.0))), np.dot(towards, (0, 0, -1.0)))
        best = earliest_collision(
            ClusterSpheres(world, radii), frame, bottom, Excluded(NONE, NONE, NONE, NONE),
            pile.kernel_arrays(), RULES, no_candidate(), ONE_COLLISION,
        )
        found = naive.collisions(world, radii, p, n, pile.centres[: pile.count], pile.radii[: pile.count], (BOX, BOX),
                                 lo=0.0, hi=bottom)
        expected = min(found, key=lambda hit: hit[0]) if found else None
        if expected is None:
            assert best.kind == -1, f"case {case}: a collision the sampling does not see"
            continue
        hits += 1
        across += bool(np.any(expected[3] != pile.centres[expected[2]]))
        assert best.kind == ONE_COLLISION, f"case {case}: missed {expected}"
        assert best.angle == pytest.approx(expected[0], abs=1e-8)
        assert (best.sphere, best.fixed) == expected[1:3]
        assert np.allclose(best.image, expected[3])
    assert hits >= least_hits and across >= least_hits // 5  # collisions found, some through an image


@pytest.mark.parametrize("cases, least_across", [(10, 0), pytest.param(60, 3, marks=pytest.mark.slow)])
def test_fall_matches_every_image_tried(cases, least_across):
    across = 0
    for case in range(cases):
        c = np.array((RNG.uniform(-40, 40) % BOX, RNG.uniform(-40, 40) % BOX, 420.0))
        world = c + RNG.uniform(-70, 70, (4, 3))
        radii = RNG.uniform(20.0, 30.0, 4)
        pile = random_pile(150, world, radii)
        state = np.zeros(1, STATE)
        state["tabu_sphere"] = state["tabu_fixed"] = NONE
        drop = fall(world, radii, pile.kernel_arrays(), state[0], TOLERANCES.eps_z)
        expected, _, j, q = naive.fall(world, radii, pile.centres[: pile.count], pile.radii[: pile.count], (BOX, BOX),
                                       TOLERANCES.eps_z)
        across += j != naive.GROUND and bool(np.any(q != pile.centres[j]))
        assert drop == pytest.approx(expected, abs=1e-9), f"case {case}"
    assert across >= least_across
