"""Equation-level tests (spec §12.14): every event equation against slow twins (tests/naive.py)."""

from __future__ import annotations

import numpy as np
import pytest

from sdbd import geometry
from sdbd.descent.modes import (
    contact_list,
    opening_rate_one,
    pair_axis,
    put_contact,
    select_mode,
    steepness_one,
    steepness_two,
)
from sdbd.descent.two_contacts import disconnect_roots

from . import naive
from .compiled import from_python, python_view

g = python_view(geometry)  # the inner kernels, callable from the tests
contact_list, opening_rate_one, pair_axis, put_contact, select_mode, steepness_one, steepness_two, disconnect_roots = (
    from_python(f) for f in (contact_list, opening_rate_one, pair_axis, put_contact, select_mode, steepness_one,
                             steepness_two, disconnect_roots)
)

RNG = np.random.default_rng(20261213)


def v(a):
    """A vector as the kernels take it: a tuple of three floats."""
    return tuple(float(x) for x in a)


def random_unit():
    v = RNG.normal(size=3)
    return v / np.linalg.norm(v)


def test_rotation_matches_scipy_and_is_orthonormal():
    for _ in range(200):
        n, a, x = random_unit(), RNG.uniform(-100, 100, 3), RNG.uniform(-100, 100, 3)
        phi = RNG.uniform(-np.pi, np.pi)
        assert np.allclose(g.rotate_point(v(x), v(a), v(n), phi), naive.rotate(x, a, n, phi), atol=1e-11)
        m = g.rotation_matrix(n, phi)
        assert np.allclose(m @ m.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(m) == pytest.approx(1.0, abs=1e-14)
        assert np.allclose(a + m @ (x - a), naive.rotate(x, a, n, phi), atol=1e-11)


def test_circle_frame_parametrises_the_rotation():
    for _ in range(100):
        n, a, x = random_unit(), RNG.uniform(-100, 100, 3), RNG.uniform(-100, 100, 3)
        circle = g.circle_frame(v(x), v(a), v(n))
        for phi in RNG.uniform(-np.pi, np.pi, 5):
            assert np.allclose(g.point_on_circle(circle, phi), naive.rotate(x, a, n, phi), atol=1e-11)


def test_distance_roots_match_dense_search_and_hit_the_distance():
    checked = 0
    while checked < 60:
        n, a = random_unit(), RNG.uniform(-50, 50, 3)
        x, q = a + RNG.uniform(-80, 80, 3), a + RNG.uniform(-80, 80, 3)
        reach = RNG.uniform(30, 90)
        circle = g.circle_frame(v(x), v(a), v(n))
        count, phi1, phi2 = g.distance_roots(circle, v(q), reach, 6e-9)
        expected = naive.distance_roots(x, a, n, q, reach)
        if len(expected) not in (0, 2):
            continue  # a root at +-pi splits across the sampling ends
        found = sorted([phi1, phi2][:count])
        assert len(found) == len(expected)
        for phi, want in zip(found, sorted(expected)):
            assert phi == pytest.approx(want, abs=1e-9)
            distance = np.linalg.norm(np.array(g.point_on_circle(circle, phi)) - q)
            assert abs(distance - reach) <= 1e-12 * reach
        checked += 1


def test_distance_roots_none_for_a_centre_on_the_axis_and_for_a_graze():
    circle = g.circle_frame((10.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    # fixed centre on the axis: the distance is constant, no collision
    assert g.distance_roots(circle, (0.0, 0.0, 5.0), np.hypot(10, 5), 6e-9)[0] == 0
    # exact tangency (distance reaches exactly `reach` once): not a collision
    assert g.distance_roots(circle, (30.0, 0.0, 0.0), 20.0, 6e-9)[0] == 0


def test_height_roots_match_dense_search():
    for _ in range(60):
        n, a, x = random_unit(), RNG.uniform(-50, 50, 3), RNG.uniform(-50, 50, 3)
        height = RNG.uniform(-60, 60)
        circle = g.circle_frame(v(x), v(a), v(n))
        count, phi1, phi2 = g.height_roots(circle, height)
        expected = naive.height_roots(x, a, n, height)
        if len(expected) not in (0, 2):
            continue
        assert count == len(expected)
        for phi, want in zip(sorted([phi1, phi2][:count]), sorted(expected)):
            assert phi == pytest.approx(want, abs=1e-9)
            assert g.point_on_circle(circle, phi)[2] == pytest.approx(height, abs=1e-11)


def test_disconnect_root_zeroes_the_opening_rate():
    """Condition (25): at a disconnect root, rotating on the kept contact neither closes nor
    opens the lost one (g1 = 0)."""
    tested = 0
    while tested < 50:
        p_keep, p_lose = RNG.uniform(-40, 40, 3), RNG.uniform(-40, 40, 3)
        c, d_lose = RNG.uniform(-80, 80, 3), RNG.uniform(-80, 80, 3)
        m = pair_axis(v(p_keep), v(p_lose), v(c))
        count, phi1, phi2 = disconnect_roots(v(c), m, v(p_keep), v(p_lose), v(d_lose))
        for phi in [phi1, phi2][:count]:
            c_root = naive.rotate(c, p_keep, m, phi)
            d_root = naive.rotate(d_lose, p_keep, m, phi)
            assert abs(opening_rate_one(v(p_keep), v(c_root), v(d_root), v(p_lose))) < 1e-10
            tested += 1


def test_single_contact_is_at_least_as_steep_as_any_pair_containing_it():
    for _ in range(500):
        p_i, p_j, c = RNG.uniform(-60, 60, 3), RNG.uniform(-60, 60, 3), RNG.uniform(-60, 60, 3)
        m = pair_axis(v(p_i), v(p_j), v(c))
        assert steepness_one(v(c), v(p_i)) <= steepness_two(v(p_i), m, v(c)) + 1e-12


def test_mode_selection_matches_the_velocity_twin():
    """Random contact sets, away from the opening threshold: same motion as a twin that derives
    motions and opening rates from velocities."""
    agreed = 0
    while agreed < 200:
        count = int(RNG.integers(2, 5))
        c = RNG.uniform(-30, 30, 3)
        fixed = c + RNG.uniform(-90, 90, (count, 3))
        moving = fixed + 60 * np.array([random_unit() for _ in range(count)])
        rates = []
        for i in range(count):
            for kind in ("single", "pair"):
                for j in range(count):
                    if kind == "pair" and j <= i:
                        continue
                    motion = naive._motion(kind, fixed, c, i, j)
                    others = [k for k in range(count) if k not in (i, j if kind == "pair" else i)]
                    rates += [naive.opening(motion, moving[k], fixed[k]) for k in others]
        if min(abs(r) for r in rates) < 1e-3:
            continue  # too close to the threshold for a fair comparison
        contacts = contact_list(count)
        for i in range(count):
            put_contact(contacts, i, i, i, v(fixed[i]), v(moving[i]))
        mode, first, second = select_mode(contacts, count, v(c), 1e-6)
        engine = [("fall",), ("single", first), ("pair", first, second), ("stable",)][mode]
        assert engine == naive.select_mode(fixed, moving, c)
        agreed += 1


def test_wrap_angle_range():
    for phi in (-7.0, -np.pi, 0.0, np.pi, 7.0, 3 * np.pi):
        w = g.wrap_angle(phi)
        assert -np.pi < w <= np.pi
        assert np.isclose(np.cos(w), np.cos(phi)) and np.isclose(np.sin(w), np.sin(phi))
