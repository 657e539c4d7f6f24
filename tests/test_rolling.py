"""The events of rolling on one and on two contacts (`roll_on_one`, `roll_on_two`) against their
naive twins (`tests.naive.roll_on_one`, `roll_on_two`: every candidate of spec §4.1 and §4.2 from
its definition, the rotation by scipy, roots by sampling).

Random seeded configurations: clusters of one to four spheres touching one fixed sphere, or two
(with one cluster sphere or two), over small random piles on a small periodic cell (the cm near
its edges, so that the contact and the collisions go through periodic images), some right above
the floor, with steps Δφ from 0.01 to 1.5 (a large step lets the later events win). Each
configuration's event, angle, axis and the state after it (status, contacts, tabu) must agree, and
over the seeds every kind of event must occur. The kernels are reached through
``tests/compiled.py``.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from sdbd.config import TOLERANCES
from sdbd.descent.state import (
    HANGING_ONE,
    HANGING_TWO,
    LOCKED,
    MOVING,
    ON_GROUND,
    ONE_BOTTOM,
    ONE_COLLISION,
    ONE_DPHI,
    ONE_GROUND,
    ONE_HORIZONTAL,
    TWO_BOTTOM,
    TWO_COLLISION,
    TWO_DISCONNECT,
    TWO_DPHI,
    TWO_GROUND,
    TWO_HORIZONTAL,
    make_rules,
)
from sdbd.random_stream import reference_state

from . import naive
from .compiled import descent_state, make_pile, roll

RMAX = 30.0
EZ = np.array((0.0, 0.0, 1.0))
KINDS = {
    ONE_DPHI: "dphi", ONE_COLLISION: "collision", ONE_HORIZONTAL: "horizontal", ONE_BOTTOM: "bottom",
    ONE_GROUND: "ground", TWO_COLLISION: "collision", TWO_DISCONNECT: "disconnect", TWO_DPHI: "dphi",
    TWO_HORIZONTAL: "horizontal", TWO_BOTTOM: "bottom", TWO_GROUND: "ground",
}
STATUS = {MOVING: "moving", ON_GROUND: "on the floor", LOCKED: "locked", HANGING_ONE: "hanging",
          HANGING_TWO: "hanging"}
STEPS = (0.01, 0.1, 0.5, 1.5)
#: how close the kernel's angles and axes are to the twin's (its roots are bisected to 1e-15)
ANGLE = 1e-9


def random_unit(rng, lowest=-1.0, highest=1.0):
    """A random direction whose z component lies in [lowest, highest]."""
    z = rng.uniform(lowest, highest)
    a = rng.uniform(0, 2 * np.pi)
    s = np.sqrt(1 - z * z)
    return np.array((s * np.cos(a), s * np.sin(a), z))


def apart(x, r, q, s, box, gap=1e-3):
    """Sphere (x, r) and fixed sphere (q, s) are more than ``gap`` apart in every image."""
    return all(np.linalg.norm(x - (q + shift)) > r + s + gap for shift in naive.images(box))


def make_configuration(rng, two):
    """A cluster touching one fixed sphere (``two``: two, by one or two of its spheres) over a
    small random pile; None when the draw is unusable (overlaps, below the floor, degenerate)."""
    box = (float(rng.choice([300.0, 360.0])), float(rng.choice([300.0, 420.0])))
    size = int(rng.integers(1, 5))
    radii = rng.uniform(15.0, 30.0, size)
    offsets = rng.uniform(-40.0, 40.0, (size, 3)) if size > 1 else np.zeros((1, 3))
    low = rng.random() < 0.35  # right above the floor
    base = rng.uniform(0.0, 40.0) if low else rng.uniform(100.0, 250.0)
    contact_spheres = [int(rng.integers(size))]
    if two:
        contact_spheres.append(contact_spheres[0] if rng.random() < 0.25 or size == 1 else int(rng.integers(size)))
    near_edge = rng.random() < 0.6
    c0 = np.array((rng.uniform(-25, 25) % box[0] if near_edge else rng.uniform(0, box[0]),
                   rng.uniform(-25, 25) % box[1] if near_edge else rng.uniform(0, box[1]), base + 60.0))
    weights = radii**3
    world = c0 + offsets - weights @ offsets / weights.sum()
    fixed, fixed_radii = [], []
    for k in contact_spheres:  # the touched fixed spheres: beside the cluster when it is low
        s = rng.uniform(15.0, RMAX)
        u = random_unit(rng, -0.4, 0.4) if low else random_unit(rng, -0.95, 0.6 if two else 0.9)
        fixed.append(world[k] - (radii[k] + s) * u)
        fixed_radii.append(s)
    if two and np.linalg.norm(fixed[0] - fixed[1]) < 1.0:
        return None
    for i, (q, s) in enumerate(zip(fixed, fixed_radii)):
        if q[2] - s < 0.0:
            return None
        for k in range(size):
            if k != contact_spheres[i] and not apart(world[k], radii[k], q, s, box):
                return None
    if np.min(world[:, 2] - radii) < 0.5:
        return None
    while len(fixed) < int(rng.integers(15, 40)):  # the rest of the pile, none touching the cluster
        s = rng.uniform(15.0, RMAX)
        z = rng.uniform(s, base + 120.0) if rng.random() < 0.8 else s + rng.uniform(0.0, 3.0)
        q = np.array((rng.uniform(0, box[0]), rng.uniform(0, box[1]), z))
        if all(apart(world[k], radii[k], q, s, box) for k in range(size)):
            fixed.append(q)
            fixed_radii.append(s)
    centre = weights @ world / weights.sum()
    contacts = [(contact_spheres[i], i) for i in range(len(contact_spheres))]
    fixed = np.array(fixed)
    fixed[:, 0] %= box[0]
    fixed[:, 1] %= box[1]
    p = naive.nearest_image(fixed[0], centre, box)
    if np.hypot(*(centre - p)[:2]) < 1.0:  # the one-contact axis is undefined (nudged, spec §7.1)
        return None
    if two:
        q2 = naive.nearest_image(fixed[1], centre, box)
        tilt = naive.unit(np.cross(naive.unit(q2 - p), naive.unit(centre - p)))
        if abs(tilt[2]) < 1e-3:  # the cm in the vertical plane of the axis (nudged, spec §7.1)
            return None
    return dict(world=world, radii=radii, centre=centre, fixed=fixed, fixed_radii=np.array(fixed_radii), box=box,
                contacts=contacts, dphi=float(rng.choice(STEPS)))


def groove_configuration(rng, heights=(80.0, 150.0)):
    """A cluster whose sphere ``d`` lies in the groove of two fixed spheres side by side (at
    about one height, drawn from ``heights``), touching both, over a small random pile; None
    when unusable."""
    box = (360.0, 420.0)
    size = int(rng.integers(1, 5))
    radii = rng.uniform(15.0, 30.0, size)
    offsets = rng.uniform(-40.0, 40.0, (size, 3)) if size > 1 else np.zeros((1, 3))
    s_a, s_b = rng.uniform(15.0, RMAX, 2)
    a = np.array((rng.uniform(0, box[0]), rng.uniform(0, box[1]), rng.uniform(*heights)))
    heading = rng.uniform(0, 2 * np.pi)
    b = a + rng.uniform(0.5, 1.9) * (s_a + s_b) * np.array((np.cos(heading), np.sin(heading), 0.0))
    b[2] += rng.uniform(-8.0, 8.0)
    d = int(rng.integers(size))
    reach_a, reach_b, distance = radii[d] + s_a, radii[d] + s_b, np.linalg.norm(b - a)
    if not abs(reach_a - reach_b) < distance < reach_a + reach_b:
        return None
    e = (b - a) / distance  # the apex of the two contact spheres, tilted about the line a b
    along = (reach_a**2 - reach_b**2 + distance**2) / (2 * distance)
    up = naive.unit(np.cross(e, np.cross(EZ, e)))
    tilt = rng.uniform(-0.6, 0.6)
    x = a + along * e + np.sqrt(reach_a**2 - along**2) * (np.cos(tilt) * up + np.sin(tilt) * np.cross(e, up))
    weights = radii**3
    world = x + offsets - offsets[d]
    fixed, fixed_radii = [a, b], [s_a, s_b]
    if any(k != d and not apart(world[k], radii[k], q, s, box) for q, s in zip(fixed, fixed_radii)
           for k in range(size)) or np.min(world[:, 2] - radii) < 0.5:
        return None
    while len(fixed) < 20:
        s = rng.uniform(15.0, RMAX)
        q = np.array((rng.uniform(0, box[0]), rng.uniform(0, box[1]), rng.uniform(s, 250.0)))
        if all(apart(world[k], radii[k], q, s, box) for k in range(size)):
            fixed.append(q)
            fixed_radii.append(s)
    fixed = np.array(fixed)
    fixed[:, 0] %= box[0]
    fixed[:, 1] %= box[1]
    return dict(world=world, radii=radii, centre=weights @ world / weights.sum(), fixed=fixed,
                fixed_radii=np.array(fixed_radii), box=box, contacts=[(d, 0), (d, 1)],
                dphi=float(rng.choice(STEPS)))


def kernel_event(case, tabu=(-1, -1, 0)):
    """The kernel's event as a `naive.Event`, with its axis."""
    pile = make_pile(case["fixed"], case["fixed_radii"], case["box"], RMAX)
    states = descent_state(case["contacts"], tabu)
    a, n, angle = roll(case["world"], case["radii"], case["centre"], pile, states, make_rules(TOLERANCES, case["dphi"]),
                       reference_state(1))
    state = states[0]
    contacts = [(int(state["contact_sphere"][i]), int(state["fixed_sphere"][i])) for i in range(state["contacts"])]
    event = naive.Event(KINDS[int(state["event"])], float(angle), int(state["event_sphere"]), int(state["event_fixed"]),
                        STATUS[int(state["status"])], contacts,
                        (int(state["tabu_sphere"]), int(state["tabu_fixed"]), int(state["tabu_rolling"])))
    return a, n, event


def twin_event(case, tabu=(-1, -1, 0)):
    args = (case["world"], case["radii"], case["centre"], case["fixed"], case["fixed_radii"], case["box"])
    if len(case["contacts"]) == 1:
        return naive.roll_on_one(*args, case["contacts"][0], tabu, case["dphi"], TOLERANCES)
    return naive.roll_on_two(*args, case["contacts"], case["dphi"], TOLERANCES)


def compare(case, tabu=(-1, -1, 0), where=""):
    a, n, got = kernel_event(case, tabu)
    twin_a, twin_n, expected = twin_event(case, tabu)
    assert got.kind == expected.kind, f"{where}: {got} != {expected}"
    assert got.angle == pytest.approx(expected.angle, abs=ANGLE), where
    np.testing.assert_allclose(a, twin_a, atol=1e-9, err_msg=where)
    np.testing.assert_allclose(n, twin_n, atol=1e-12, err_msg=where)
    assert (got.status, got.contacts, got.tabu) == (expected.status, expected.contacts, expected.tabu), (
        f"{where}: {got} != {expected}")
    if expected.sphere is not None:  # the contact the event concerns
        assert (got.sphere, got.fixed) == (expected.sphere, expected.fixed), where
    return expected


def run_seeds(configuration, seeds):
    """Compare kernel and twin on the configurations ``configuration(rng)`` draws from each seed
    (drawing again while it gives None); the kinds of event seen."""
    seen = Counter()
    for seed in seeds:
        rng = np.random.default_rng(seed)
        case = None
        while case is None:
            case = configuration(rng)
        expected = compare(case, where=f"seed {seed}")
        seen[expected.kind] += 1
        fixed = case["fixed"][case["contacts"][0][1]]
        if np.any(naive.nearest_image(fixed, case["centre"], case["box"]) != fixed):
            seen["contact through an image"] += 1
        if expected.kind == "collision" and len(case["contacts"]) == 1 and rng.random() < 0.5:
            tabu = (expected.sphere, expected.fixed, 1)  # the tabu contact stays out of the search
            seen["tabu"] += 1
            again = compare(case, tabu, where=f"seed {seed}, tabu {tabu}")
            assert (again.kind, again.sphere, again.fixed) != ("collision", tabu[0], tabu[1])
        if expected.kind == "disconnect":
            seen["delayed" if expected.tabu[2] == 0 else "clean"] += 1
    return seen


def one_contact(rng):
    return make_configuration(rng, two=False)


def two_contacts(rng):
    """Two contacts by one or two cluster spheres, or one sphere in a groove (a third of them,
    half of those right above the floor)."""
    draw = rng.random()
    if draw < 1 / 6:
        return groove_configuration(rng, heights=(20.0, 50.0))
    return groove_configuration(rng) if draw < 1 / 3 else make_configuration(rng, two=True)


#: seeds of `groove_configuration` whose event is the release delayed by condition (31), found by
#: a search over 10 000 seeds with the kernel (the event expected is still the twin's)
DELAYED_RELEASE = (128, 3512, 4995)


def test_rolling_on_one_contact_matches_its_twin_quick():
    seen = run_seeds(one_contact, range(30))
    assert {"collision", "horizontal", "dphi", "contact through an image"} <= set(seen), seen


def test_rolling_on_two_contacts_matches_its_twin_quick():
    seen = run_seeds(two_contacts, range(30))
    assert {"collision", "disconnect", "dphi", "contact through an image"} <= set(seen), seen
    assert run_seeds(groove_configuration, DELAYED_RELEASE[:1])["delayed"] == 1


@pytest.mark.slow
def test_rolling_on_one_contact_matches_its_twin_on_many_configurations():
    seen = run_seeds(one_contact, range(1000, 1400))
    print(f"\nrolling on one contact, events: {dict(seen)}")
    for kind in ("dphi", "collision", "horizontal", "bottom", "ground", "tabu", "contact through an image"):
        assert seen[kind] >= 5, (kind, seen)


@pytest.mark.slow
def test_rolling_on_two_contacts_matches_its_twin_on_many_configurations():
    seen = run_seeds(two_contacts, range(2000, 2400))
    seen += run_seeds(groove_configuration, DELAYED_RELEASE)
    print(f"\nrolling on two contacts, events: {dict(seen)}")
    for kind in ("dphi", "collision", "disconnect", "horizontal", "bottom", "ground", "clean",
                 "contact through an image"):
        assert seen[kind] >= 5, (kind, seen)
    assert seen["delayed"] == len(DELAYED_RELEASE)
