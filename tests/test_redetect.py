"""The contact re-detection (`sdbd.descent.settle.redetect`) against a naive twin that tries
every cluster sphere against every fixed sphere in every periodic image.

Random small piles on a small cell (a few grid cells per period), clusters near the corner of
the cell so that they straddle both periodic boundaries, fixed spheres planted at gaps just
below and just above ``eps_contact`` from cluster spheres (some through a periodic image), one
fixed sphere touching two cluster spheres (the collapse), clusters resting a hair above the
floor, and a tabu contact that must stay out. The twin's contact set (`tests.naive`) is compared
with the contact list the kernel filled, and the state it left with the rule: the floor first,
then the collapse, then the steepest feasible motion on all the contacts (`naive.select_mode`).
"""

from __future__ import annotations

import numpy as np
import pytest

from sdbd.config import TOLERANCES
from sdbd.descent.modes import contact_list
from sdbd.descent.settle import redetect
from sdbd.descent.state import COLLAPSED, GROUND, LOCKED, MOVING, NONE, ON_GROUND, STATE, make_rules
from sdbd.pile import Pile

from . import naive
from .compiled import from_python

redetect, contact_list = from_python(redetect), from_python(contact_list)  # inner kernels, callable here

BOX = 400.0  # six grid cells per period
RMAX = 30.0
EPS = TOLERANCES.eps_contact
RULES = make_rules(TOLERANCES, 0.01)
#: Gaps of the planted fixed spheres: touching (below eps_contact, a slight overlap included)
#: and near misses (just above it).
TOUCHING = EPS * np.array([-0.5, 0.0, 0.5, 0.99])
MISSING = EPS * np.array([1.01, 1.5, 4.0])
IMAGES = [np.array((BOX * i, BOX * j, 0.0)) for i in (-1, 0, 1) for j in (-1, 0, 1)]
UNUSED = -7  # marks the entries of the contact list the kernel did not write


def unit(rng):
    u = rng.normal(size=3)
    return u / np.linalg.norm(u)


def nearest_gap(x, r, q, radius):
    """Smallest gap between sphere (x, r) and fixed sphere (q, radius) over the images."""
    return min(np.linalg.norm(x - (q + s)) for s in IMAGES) - r - radius


def apex(a, b, reach_a, reach_b, rng):
    """A point at distance ``reach_a`` from ``a`` and ``reach_b`` from ``b`` (None if none)."""
    d = np.linalg.norm(b - a)
    if not abs(reach_a - reach_b) < d < reach_a + reach_b:
        return None
    e = (b - a) / d
    along = (reach_a**2 - reach_b**2 + d**2) / (2 * d)
    across = np.sqrt(reach_a**2 - along**2)
    side = np.cross(e, unit(rng))
    side /= np.linalg.norm(side)
    return a + along * e + across * side


def make_case(rng, collapse, on_floor, cradle):
    """A cluster (world centres, radii, cm), the pile's spheres (planted first, then filler) and
    the planted contacts ``(k, j, gap)``: one fixed sphere touching two cluster spheres
    (``collapse``), the lowest sphere a hair above the floor (``on_floor``), three fixed spheres
    holding a sphere right below the cm (``cradle``), and a few at random."""
    size = int(rng.integers(2, 5))
    radii = rng.uniform(15.0, 30.0, size)
    near_corner = rng.random() < 0.75
    c = np.array((
        rng.uniform(-30, 30) % BOX if near_corner else rng.uniform(0, BOX),
        rng.uniform(-30, 30) % BOX if near_corner else rng.uniform(0, BOX),
        200.0,
    ))
    world = c + rng.uniform(-40, 40, (size, 3))
    if cradle:
        world[0] = c - (0.0, 0.0, 20.0)
    if on_floor:  # lowest sphere a hair above the floor, touching it or not
        lowest = int(np.argmin(world[:, 2] - radii))
        drop = world[lowest, 2] - radii[lowest] - EPS * rng.choice([0.5, 0.99, 1.01, 2.0])
        world[:, 2] -= drop
        c[2] -= drop
    centres, fixed_radii, planted = [], [], []

    def clear_of_others(q, radius, keep):
        return all(nearest_gap(world[k], radii[k], q, radius) > 1.0 for k in range(size) if k not in keep)

    if collapse and size >= 2:
        k1, k2 = rng.choice(size, 2, replace=False)
        radius = rng.uniform(15.0, RMAX)
        g1, g2 = rng.choice(TOUCHING, 2)
        q = apex(world[k1], world[k2], radii[k1] + radius + g1, radii[k2] + radius + g2, rng)
        if q is not None and q[2] > radius and clear_of_others(q, radius, (k1, k2)):
            planted += [(int(k1), 0, g1), (int(k2), 0, g2)]
            centres.append(q)
            fixed_radii.append(radius)
    if cradle:
        turn = rng.uniform(0, 2 * np.pi)
        for azimuth in turn + np.array((0.0, 2.0, 4.0)) * np.pi / 3:
            radius = rng.uniform(15.0, RMAX)
            gap = rng.choice(TOUCHING)
            down = np.array((np.cos(azimuth), np.sin(azimuth), -1.2)) / np.sqrt(1 + 1.2**2)
            q = world[0] + down * (radii[0] + radius + gap)
            if q[2] > radius and clear_of_others(q, radius, (0,)):
                planted.append((0, len(centres), gap))
                centres.append(q)
                fixed_radii.append(radius)
    for _ in range(int(rng.integers(1, 6))):
        k = int(rng.integers(size))
        radius = rng.uniform(15.0, RMAX)
        gap = rng.choice(TOUCHING if rng.random() < 0.6 else MISSING)
        q = world[k] + unit(rng) * (radii[k] + radius + gap)
        if q[2] > radius and clear_of_others(q, radius, (k,)):
            planted.append((k, len(centres), gap))
            centres.append(q)
            fixed_radii.append(radius)
    while len(centres) < 60:  # filler: near the cluster or anywhere, never touching it
        q = np.array((rng.uniform(0, BOX), rng.uniform(0, BOX), rng.uniform(c[2] - 90, c[2] + 90)))
        radius = rng.uniform(15.0, RMAX)
        if q[2] > radius and clear_of_others(q, radius, ()):
            centres.append(q)
            fixed_radii.append(radius)
    return world, radii, c, np.array(centres), np.array(fixed_radii), planted


def run_redetect(world, radii, c, pile, tabu, capacity):
    state = np.zeros(1, STATE)
    state["status"] = MOVING
    state["contacts"] = 1
    state["contact_sphere"] = state["fixed_sphere"] = NONE
    state["tabu_sphere"], state["tabu_fixed"] = tabu
    state["event"] = state["event_sphere"] = state["event_fixed"] = NONE
    contacts = contact_list(capacity)
    contacts.contact_sphere[:] = UNUSED
    redetect(world, radii, c, pile.kernel_arrays(), state[0], RULES, contacts)  # writes through state[0]
    return state[0], contacts


def image(q, centre):
    """The periodic image ``(i, j)`` of fixed centre ``centre`` that ``q`` is."""
    return tuple(int(round((q[x] - centre[x]) / BOX)) for x in (0, 1))


def state_contacts(state):
    return {(int(state["contact_sphere"][i]), int(state["fixed_sphere"][i])) for i in range(state["contacts"])}


@pytest.mark.parametrize("cases, least", [(60, 0), pytest.param(240, 5, marks=pytest.mark.slow)])  # every kind seen: slow
def test_redetect_finds_the_contacts_of_every_image_and_applies_the_rules(cases, least):
    rng = np.random.default_rng(808)
    seen = dict.fromkeys(
        ("through an image", "straddling", "near miss", "tabu kept out", "collapsed", "tabu averts collapse",
         "floor", "floor near miss", "fall", "single", "pair", "locked"), 0
    )
    for case in range(cases):
        collapse, on_floor, cradle = case % 3 == 1, case % 5 == 4, case % 7 == 3
        world, radii, c, centres, fixed_radii, planted = make_case(rng, collapse, on_floor, cradle)
        pile = Pile((BOX, BOX), RMAX)
        pile.add(centres, fixed_radii, particle=-1)
        pile.reserve_height(500.0)
        tabu = (NONE, NONE)
        if planted and rng.random() < 0.4:
            k, j, _ = planted[int(rng.integers(len(planted)))]
            tabu = (np.int64(k), np.int64(j))
        state, contacts = run_redetect(world, radii, c, pile, tabu, 64)
        where = f"case {case}"

        floor, found = naive.contacts_by_proximity(world, radii, pile.centres, pile.radii, (BOX, BOX), EPS, tabu)
        seen["straddling"] += bool(np.any((world[:, :2] < 0) | (world[:, :2] > BOX)))
        seen["near miss"] += sum(gap >= EPS for _, _, gap in planted)
        if floor is not None:
            seen["floor"] += 1
            assert state["status"] == ON_GROUND, where
            assert state_contacts(state) == {(floor, GROUND)}, where
            continue
        seen["floor near miss"] += on_floor
        seen["tabu kept out"] += any((k, j) == tabu and gap < EPS for k, j, gap in planted)
        count = int(np.sum(contacts.contact_sphere != UNUSED))
        assert np.all(contacts.contact_sphere[count:] == UNUSED), where  # written in order
        engine = sorted(
            (int(k), int(j), image(contacts.fixed[i], pile.centres[j]))
            for i, (k, j) in enumerate(zip(contacts.contact_sphere[:count], contacts.fixed_sphere[:count]))
        )
        twin = sorted((k, j, image(q, pile.centres[j])) for k, j, q in found)
        assert engine == twin, where
        for i in range(count):
            k, j = contacts.contact_sphere[i], contacts.fixed_sphere[i]
            assert np.array_equal(contacts.moving[i], world[k]), where
            shift = np.array(image(contacts.fixed[i], pile.centres[j]) + (0,)) * BOX
            assert np.allclose(contacts.fixed[i], pile.centres[j] + shift, rtol=0, atol=1e-9), where
        seen["through an image"] += sum(image(q, pile.centres[j]) != (0, 0) for _, j, q in found)

        fixed_of = [j for _, j, _ in found]
        if len(set(fixed_of)) < len(fixed_of):  # one fixed sphere touching two cluster spheres
            seen["collapsed"] += 1
            assert state["status"] == COLLAPSED, where
            continue
        assert state["status"] != COLLAPSED, where
        seen["tabu averts collapse"] += collapse and tabu[1] == 0 and sum(j == 0 for _, j, _ in planted) == 2
        mode = naive.select_mode([q for _, _, q in found], [world[k] for k, _, _ in found], c, RULES.eps_t)
        pairs = [(k, j) for k, j, _ in found]
        if mode[0] == "stable":
            seen["locked"] += 1
            assert state["status"] == LOCKED, where
            assert state["contacts"] == min(len(found), 3), where
            assert state_contacts(state) <= set(pairs), where
        else:
            seen[mode[0]] += 1
            assert state["status"] == MOVING, where
            assert state_contacts(state) == {pairs[i] for i in mode[1:]}, where

        # a contact list too small for the contacts grows inside the kernel: same outcome
        small_state, _ = run_redetect(world, radii, c, pile, tabu, 1)
        assert small_state["status"] == state["status"] and state_contacts(small_state) == state_contacts(state)
    print(seen)
    assert all(count >= least for count in seen.values()), seen
