"""The grid searches against their naive twins (`tests.naive.collisions`, `tests.naive.fall`), which
try every fixed sphere in every periodic image: the collision search along an arc (dense sampling
of the rotation, then bisection) and the free fall, on small cells so that arcs and columns cross
the periodic boundary."""

from __future__ import annotations

import numpy as np
import pytest

from sdbd.config import TOLERANCES
from sdbd.descent.falling import fall
from sdbd.descent.rolling import ClusterSpheres, Excluded, earliest_collision, no_candidate, rotation_frame
from sdbd.descent.state import NONE, ONE_COLLISION, STATE, make_rules
from sdbd.geometry import horizontal_axis
from sdbd.pile import Pile

from . import naive
from .compiled import from_python

fall, earliest_collision, no_candidate, rotation_frame, horizontal_axis = (  # inner kernels, callable here
    from_python(f) for f in (fall, earliest_collision, no_candidate, rotation_frame, horizontal_axis)
)

BOX = 400.0
RNG = np.random.default_rng(88)
RULES = make_rules(TOLERANCES, 0.01)
IMAGES = naive.images((BOX, BOX))


def v(a):
    return tuple(float(x) for x in a)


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
