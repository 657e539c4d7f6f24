"""Rolling on one contact (spec §3.2, §4.1): rotation about the horizontal axis through the
centre of the fixed sphere, perpendicular to the vertical plane through it and the cm.

Candidates, in the reference's insertion order: the Δφ step (R1-a), collisions (R1-b), the
contact sphere reaching the horizontal (R1-c), the cm reaching the bottom (R1-d, hanging), a
sphere reaching the floor (R1-e).
"""

from __future__ import annotations

import math

from ..geometry import cross, dot, horizontal_axis, row, signed_angle, sub, unit
from ..jit import helper
from ..neighbours import nearest_image
from ..random_stream import symmetric
from .modes import adopt_mode, put_contact, select_mode
from .rolling import (
    ClusterSpheres,
    Excluded,
    cm_at,
    earliest_collision,
    earliest_ground,
    no_candidate,
    no_rise,
    offer_event,
    point_at,
    right_side,
    rotation_frame,
    search_end,
    take_later,
)
from .state import (
    FIRST,
    GROUND,
    HANGING_ONE,
    NONE,
    ON_GROUND,
    ONE_BOTTOM,
    ONE_COLLISION,
    ONE_DPHI,
    ONE_GROUND,
    ONE_HORIZONTAL,
    SECOND,
    TWO_CONTACTS,
    clear_tabu,
    set_contact,
    set_event,
)


@helper
def roll_on_one(world, radii, centre, pile, state, rules, rng, contacts):
    """Find the end of the rotation on the contact of cluster sphere ``state.contact_sphere[0]``
    with fixed sphere ``state.fixed_sphere[0]``; update ``state``.

    Parameters
    ----------
    world : (K, 3) float64
        Cluster sphere centres; ``radii`` (K,) their radii; ``centre`` the centre of mass (a vector).
    pile : PileArrays
        The fixed spheres and their grid.
    state : STATE record
        Descent state, updated in place.
    rules : Rules
        Step and tolerances.
    rng : (625,) uint32
        Random stream, for the on-top nudge.
    contacts : ContactList
        Scratch for the mode selection.

    Returns
    -------
    ``(axis_point, axis_direction, angle)`` of the rotation.
    """
    contact_sphere = state.contact_sphere[0]
    fixed_sphere = state.fixed_sphere[0]
    p = nearest_image(pile.centres, fixed_sphere, centre, pile.grid)
    if abs(centre[0] - p[0]) < rules.on_top and abs(centre[1] - p[1]) < rules.on_top:
        # undefined axis: nudge the fixed centre for this event only (spec §7.1)
        nudge_x = p[0] + rules.eps * symmetric(rng)
        nudge_y = p[1] + rules.eps * symmetric(rng)
        p = (nudge_x, nudge_y, p[2])
        state.draws += 2
    n = horizontal_axis(centre, p)
    frame = rotation_frame(centre, p, n)
    down = (0.0, 0.0, -1.0)
    towards_cm = unit(sub(centre, p))
    bottom = math.atan2(dot(n, cross(towards_cm, down)), dot(towards_cm, down))
    best = no_candidate()
    later = no_candidate()
    d = row(world, contact_sphere)
    if d[2] < p[2] and right_side(frame, rules.dphi):  # R1-a
        if point_at(d, frame, rules.dphi)[2] < p[2]:
            best = offer_event(best, frame, rules.dphi, ONE_DPHI, contact_sphere, fixed_sphere)
    lever = sub(d, p)  # R1-c
    along = dot(lever, n)
    in_plane = (lever[0] - along * n[0], lever[1] - along * n[1], lever[2] - along * n[2])
    horizontal = unit(cross(n, (0.0, 0.0, 1.0)))
    phi = signed_angle(in_plane, horizontal, n)
    if right_side(frame, phi) and no_rise(frame, phi, rules.eps_z):
        later = offer_event(later, frame, phi, ONE_HORIZONTAL, contact_sphere, fixed_sphere)
    later = offer_event(later, frame, bottom, ONE_BOTTOM, contact_sphere, fixed_sphere)  # R1-d
    cluster = ClusterSpheres(world, radii)
    later = earliest_ground(cluster, frame, rules.eps_z, later, ONE_GROUND)  # R1-e
    tabu_sphere = state.tabu_sphere if state.tabu_rolling == 1 else NONE
    tabu_fixed = state.tabu_fixed if state.tabu_rolling == 1 else NONE
    excluded = Excluded(fixed_sphere, NONE, tabu_sphere, tabu_fixed)
    end = search_end(search_end(bottom, best), later)
    # R1-b, inserted after R1-a and before the others
    best = earliest_collision(cluster, frame, end, excluded, pile, rules, best, ONE_COLLISION)
    best = take_later(best, later)

    phi = best.angle
    kind = best.kind
    set_event(state, kind, best.sphere, best.fixed)
    clear_tabu(state)
    if kind == ONE_DPHI:
        state.contacts = 0
    elif kind == ONE_COLLISION:
        k = best.sphere
        put_contact(contacts, FIRST, contact_sphere, fixed_sphere, p, point_at(d, frame, phi))
        put_contact(contacts, SECOND, k, best.fixed, best.image, point_at(row(world, k), frame, phi))
        mode, first, second = select_mode(contacts, TWO_CONTACTS, cm_at(frame, phi), rules.eps_t)
        adopt_mode(state, mode, first, second, contacts, TWO_CONTACTS)
    elif kind == ONE_HORIZONTAL:
        state.contacts = 0
        state.tabu_sphere = contact_sphere
        state.tabu_fixed = fixed_sphere
    elif kind == ONE_BOTTOM:
        state.status = HANGING_ONE
    else:  # ONE_GROUND
        state.status = ON_GROUND
        state.contacts = 2
        set_contact(state, SECOND, best.sphere, GROUND)
        state.event_fixed = GROUND
    return p, n, phi
