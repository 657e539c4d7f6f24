"""Mode selection (spec §3.5): on a set of closed contacts, the steepest feasible motion.

Motions are fall, rotation on one contact, rotation on a pair of contacts; a motion is feasible
when it opens every other contact (normalised opening rate above ``eps_t``). Fewer contacts are
steeper (fall, then any single, then pairs, §3.3), and among the feasible ones the steepest wins,
the first enumerated on ties.

The formula helpers take the spec's symbols: ``c`` the centre of mass, ``p`` a fixed centre, ``d``
a cluster sphere's centre, ``m`` the pair axis.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..geometry import cross, dot, horizontal_axis, norm, row, sub, unit
from ..jit import helper
from .state import FIRST, LOCKED, SECOND, set_contact

FALL, SINGLE, PAIR, NO_MOTION = (np.int64(mode) for mode in range(4))


class ContactList(NamedTuple):
    """Scratch list of closed contacts for a mode selection: entry ``i`` is cluster sphere
    ``contact_sphere[i]`` (centre ``moving[i]``) touching fixed sphere ``fixed_sphere[i]`` (the
    image of its centre ``fixed[i]``). Made once per settle call, with room for ``len(...)``."""

    contact_sphere: np.ndarray  # (capacity,) int64
    fixed_sphere: np.ndarray  # (capacity,) int64
    fixed: np.ndarray  # (capacity, 3)
    moving: np.ndarray  # (capacity, 3)


@helper
def contact_list(capacity):
    return ContactList(
        np.empty(capacity, dtype=np.int64),
        np.empty(capacity, dtype=np.int64),
        np.empty((capacity, 3)),
        np.empty((capacity, 3)),
    )


@helper
def put_contact(contacts, i, sphere, fixed_sphere, fixed, moving):
    """Entry ``i`` of a `ContactList`: vectors ``fixed`` and ``moving``."""
    contacts.contact_sphere[i] = sphere
    contacts.fixed_sphere[i] = fixed_sphere
    for x in range(3):
        contacts.fixed[i, x] = fixed[x]
        contacts.moving[i, x] = moving[x]


@helper
def opening_rate_one(p_axis, c, d, p):
    """g1: opening rate of contact (d, p) under rotation on the contact with fixed centre
    ``p_axis`` (spec §3.5); positive = the gap grows."""
    axis = horizontal_axis(c, p_axis)
    lever = sub(d, p_axis)
    normal = sub(d, p)
    denominator = norm(lever) * norm(normal)
    if denominator == 0.0:
        return 0.0
    return dot(cross(axis, lever), normal) / denominator


@helper
def pair_axis(p_a, p_b, c):
    """Direction of the two-contact rotation: along p_b - p_a, oriented so the cm descends."""
    m = unit(sub(p_b, p_a))
    if cross(m, sub(c, p_a))[2] > 0.0:
        m = (-m[0], -m[1], -m[2])
    return m


@helper
def opening_rate_two(p_a, m, d, p):
    """g2: cosine between the velocity of ``d`` under rotation about (p_a, m) and the outward
    normal of contact (d, p)."""
    velocity = unit(cross(m, sub(d, p_a)))
    normal = sub(d, p)
    length = norm(normal)
    if length == 0.0:
        return 0.0
    return dot(velocity, normal) / length


@helper
def steepness_one(c, p):
    """gamma_1 = -(horizontal distance of c from p) / |c - p|."""
    r = sub(c, p)
    return -math.hypot(r[0], r[1]) / norm(r)


@helper
def steepness_two(p_a, m, c):
    return unit(cross(m, sub(c, p_a)))[2]


@helper
def select_mode(contacts, count, centre, eps_t):
    """Steepest feasible motion on the first ``count`` entries of the `ContactList` for the
    centre of mass ``centre``.

    Returns ``(mode, first, second)``: ``FALL``; ``SINGLE`` on contact ``first``; ``PAIR`` with
    ``first < second`` (the earlier list entry becomes contact 1); ``NO_MOTION`` (stable).
    """
    fixed = contacts.fixed
    moving = contacts.moving
    best_mode = NO_MOTION
    best_first = -1
    best_second = -1
    best_gamma = np.inf
    falls = True
    for i in range(count):
        if not moving[i, 2] < fixed[i, 2]:
            falls = False
            break
    if falls:
        return FALL, -1, -1
    for i in range(count):
        p_i = row(fixed, i)
        feasible = True
        for j in range(count):
            if j != i and not (opening_rate_one(p_i, centre, row(moving, j), row(fixed, j)) > eps_t):
                feasible = False
                break
        if feasible:
            gamma = steepness_one(centre, p_i)
            if gamma < best_gamma:
                best_mode, best_first, best_second, best_gamma = SINGLE, i, -1, gamma
    for i in range(1, count):
        p_i = row(fixed, i)
        for j in range(i):
            m = pair_axis(p_i, row(fixed, j), centre)
            feasible = True
            for k in range(count):
                if k != i and k != j and not (
                    opening_rate_two(p_i, m, row(moving, k), row(fixed, k)) > eps_t
                ):
                    feasible = False
                    break
            if feasible:
                gamma = steepness_two(p_i, m, centre)
                if gamma < best_gamma:
                    best_mode, best_first, best_second, best_gamma = PAIR, j, i, gamma
    return best_mode, best_first, best_second


@helper
def adopt_mode(state, mode, first, second, contacts, count):
    """Set the motion state from a mode selection on the first ``count`` entries of the
    `ContactList`: fall, one contact, a pair, or locked on (up to three of) them (stable)."""
    sphere = contacts.contact_sphere
    fixed = contacts.fixed_sphere
    if mode == FALL:
        state.contacts = 0
    elif mode == SINGLE:
        state.contacts = 1
        set_contact(state, FIRST, sphere[first], fixed[first])
    elif mode == PAIR:
        state.contacts = 2
        set_contact(state, FIRST, sphere[first], fixed[first])
        set_contact(state, SECOND, sphere[second], fixed[second])
    else:
        state.status = LOCKED
        state.contacts = min(count, 3)
        for i in range(min(count, 3)):
            set_contact(state, i, sphere[i], fixed[i])
