"""Rolling on two contacts (spec §3.3, §4.2): rotation about the line through the two fixed
centres, oriented so that the cm descends.

Candidates, in the reference's insertion order: collisions (R2-a), release of a contact
("disconnect", R2-b, with the condition (31) test), the Δφ step towards a steeper motion (R2-c),
a contact sphere reaching the horizontal while the other is below its fixed centre (R2-d), the
cm reaching the bottom (R2-e, hanging), a sphere reaching the floor (R2-f).
"""

from __future__ import annotations

from ..geometry import (
    TANGENT_ROOTS,
    ZERO,
    circle_frame,
    cross,
    dot,
    height_roots,
    norm,
    row,
    signed_angle,
    solve_sinusoid,
    sub,
    unit,
)
from ..jit import helper
from ..neighbours import nearest_image
from ..random_stream import symmetric
from .modes import PAIR, adopt_mode, opening_rate_one, pair_axis, put_contact, select_mode
from .rolling import (
    AT_ROOT,
    DELAYED,
    Candidate,
    ClusterSpheres,
    Contact,
    Excluded,
    cm_at,
    cm_height_at,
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
    HANGING_TWO,
    NONE,
    ON_GROUND,
    SECOND,
    THIRD,
    THREE_CONTACTS,
    TWO_BOTTOM,
    TWO_COLLISION,
    TWO_DISCONNECT,
    TWO_DPHI,
    TWO_GROUND,
    TWO_CONTACTS,
    TWO_HORIZONTAL,
    clear_tabu,
    set_contact,
    set_event,
)


@helper
def disconnect_roots(c, m, p_keep, p_lose, d_lose):
    """Angles of the pair rotation about (p_keep, m) at which rotating on p_keep alone stops
    closing contact (d_lose, p_lose), i.e. g1(p_keep, c; d_lose, p_lose) = 0 (condition (25)).

    With C = c - p_keep, P = p_lose - p_keep, D = d_lose - p_keep, g1 is proportional to
    (C.D) P_z - (C.P) D_z; C.D, C.P and P are invariant under the pair rotation, so this is a
    height condition on d_lose, solved without dividing by C.P.
    """
    big_c = sub(c, p_keep)
    big_p = sub(p_lose, p_keep)
    cp = dot(big_c, big_p)
    foot, rho, u, w = circle_frame(d_lose, p_keep, m)
    return solve_sinusoid(
        cp * rho * u[2],
        cp * rho * w[2],
        big_p[2] * dot(big_c, sub(d_lose, p_keep)) - cp * (foot[2] - p_keep[2]),
        TANGENT_ROOTS,
        0.0,
    )


@helper
def offer_release(best, frame, phi, released, delayed):
    """``best``, or the release of the `Contact` ``released`` (``TWO_DISCONNECT``) at angle ``phi``,
    ``delayed`` or not, if its cm is strictly higher."""
    cz = cm_height_at(frame, phi)
    if cz > best.cz:
        return Candidate(cz, phi, TWO_DISCONNECT, released.sphere, released.fixed, ZERO, released.slot, delayed,
                         NONE, NONE)
    return best


@helper
def offer_step(best, frame, phi, next_mode, next_first):
    """``best``, or the Δφ step on two contacts (``TWO_DPHI``) to angle ``phi``, after which the
    motion is ``next_mode`` on contact ``next_first``, if its cm is strictly higher."""
    cz = cm_height_at(frame, phi)
    if cz > best.cz:
        return Candidate(cz, phi, TWO_DPHI, NONE, NONE, ZERO, NONE, AT_ROOT, next_mode, next_first)
    return best


@helper
def _offer_disconnect(frame, centre, p_keep, p_lose, d_lose, rules, best, lost):
    """R2-b for losing the `Contact` ``lost`` (sphere centre ``d_lose``, fixed centre ``p_lose``)
    while keeping the rotation on p_keep; ``centre`` is the cm at the start of the pair rotation
    `Frame`."""
    if not opening_rate_one(p_keep, centre, d_lose, p_lose) < 0.0:
        return best
    count, phi1, phi2 = disconnect_roots(centre, frame.n, p_keep, p_lose, d_lose)
    for root in range(count):
        phi = phi1 if root == 0 else phi2
        if not right_side(frame, phi):
            continue
        c_root = cm_at(frame, phi)
        d_root = point_at(d_lose, frame, phi)
        axis_one = unit((-(c_root[1] - p_keep[1]), c_root[0] - p_keep[0], 0.0))
        lever = sub(d_root, p_keep)
        twice = 2.0 * dot(axis_one, lever)
        d_half_turn = (
            p_keep[0] + twice * axis_one[0] - lever[0],
            p_keep[1] + twice * axis_one[1] - lever[1],
            p_keep[2] + twice * axis_one[2] - lever[2],
        )
        if norm(sub(d_half_turn, p_lose)) > norm(sub(d_root, p_lose)):
            if no_rise(frame, phi, rules.eps_z):  # clean release, tabu the grazing contact
                best = offer_release(best, frame, phi, lost, AT_ROOT)
        else:  # condition (31): delay the release by one Δφ
            delayed = phi + rules.dphi
            if right_side(frame, delayed) and no_rise(frame, delayed, rules.eps_z):
                c_later = cm_at(frame, delayed)
                d_later = point_at(d_lose, frame, delayed)
                if opening_rate_one(p_keep, c_later, d_later, p_lose) > rules.eps_t:
                    best = offer_release(best, frame, delayed, lost, DELAYED)
    return best


@helper
def _offer_horizontal(frame, d_up, p_up, d_other, p_other, eps_z, best, up):
    """R2-d: ``d_up`` (above ``p_up``), the sphere of the `Contact` ``up``, reaches its level while
    the other sphere is below its own."""
    if not d_up[2] > p_up[2]:
        return best
    count, phi1, phi2 = height_roots(circle_frame(d_up, frame.a, frame.n), p_up[2])
    for root in range(count):
        phi = phi1 if root == 0 else phi2
        if right_side(frame, phi) and point_at(d_other, frame, phi)[2] < p_other[2]:
            if no_rise(frame, phi, eps_z):
                best = offer_event(best, frame, phi, TWO_HORIZONTAL, up.sphere, up.fixed)
    return best


@helper
def roll_on_two(world, radii, centre, pile, state, rules, rng, contacts):
    """Find the end of the rotation on contacts 0 and 1 of ``state`` (cluster spheres
    ``state.contact_sphere[:2]`` touching fixed spheres ``state.fixed_sphere[:2]``); update
    ``state``. Arguments as `sdbd.descent.one_contact.roll_on_one`.

    Returns
    -------
    ``(axis_point, axis_direction, angle)`` of the rotation.
    """
    sphere_1 = state.contact_sphere[0]
    fixed_1 = state.fixed_sphere[0]
    sphere_2 = state.contact_sphere[1]
    fixed_2 = state.fixed_sphere[1]
    q1 = nearest_image(pile.centres, fixed_1, centre, pile.grid)
    q2 = nearest_image(pile.centres, fixed_2, centre, pile.grid)
    tilt = unit(cross(unit(sub(q2, q1)), unit(sub(centre, q1))))
    if abs(tilt[2]) < rules.in_plane:
        # cm in the vertical plane of the axis: direction undefined, nudge p1 (spec §7.1)
        xi = symmetric(rng)
        state.draws += 1
        while abs(xi) < 0.5:
            xi = symmetric(rng)
            state.draws += 1
        size = rules.in_plane * xi
        q1 = (q1[0] + size * tilt[0], q1[1] + size * tilt[1], q1[2] + size * tilt[2])
    m = pair_axis(q1, q2, centre)
    frame = rotation_frame(centre, q1, m)
    lowest = unit((m[0] * m[2] - 0.0, m[1] * m[2] - 0.0, m[2] * m[2] - 1.0))
    bottom = signed_angle(unit(sub(centre, frame.cm.foot)), lowest, m)
    d1 = row(world, sphere_1)
    d2 = row(world, sphere_2)
    contact_1 = Contact(FIRST, sphere_1, fixed_1)
    contact_2 = Contact(SECOND, sphere_2, fixed_2)
    best = no_candidate()
    later = no_candidate()
    later = _offer_disconnect(frame, centre, q1, q2, d2, rules, later, contact_2)  # R2-b:
    later = _offer_disconnect(frame, centre, q2, q1, d1, rules, later, contact_1)  # lose 2, then 1
    put_contact(contacts, FIRST, sphere_1, fixed_1, q1, d1)  # R2-c
    put_contact(contacts, SECOND, sphere_2, fixed_2, q2, d2)
    mode, first, second = select_mode(contacts, TWO_CONTACTS, centre, rules.eps_t)
    if mode != PAIR and right_side(frame, rules.dphi):
        put_contact(contacts, FIRST, sphere_1, fixed_1, q1, point_at(d1, frame, rules.dphi))
        put_contact(contacts, SECOND, sphere_2, fixed_2, q2, point_at(d2, frame, rules.dphi))
        mode, first, second = select_mode(contacts, TWO_CONTACTS, cm_at(frame, rules.dphi), rules.eps_t)
        if mode != PAIR:
            later = offer_step(later, frame, rules.dphi, mode, first)
    later = _offer_horizontal(frame, d1, q1, d2, q2, rules.eps_z, later, contact_1)  # R2-d
    later = _offer_horizontal(frame, d2, q2, d1, q1, rules.eps_z, later, contact_2)
    later = offer_event(later, frame, bottom, TWO_BOTTOM, NONE, NONE)  # R2-e
    cluster = ClusterSpheres(world, radii)
    later = earliest_ground(cluster, frame, rules.eps_z, later, TWO_GROUND)  # R2-f
    excluded = Excluded(fixed_1, fixed_2, NONE, NONE)
    end = search_end(bottom, later)
    # R2-a, inserted before all the others
    best = earliest_collision(cluster, frame, end, excluded, pile, rules, best, TWO_COLLISION)
    best = take_later(best, later)

    phi = best.angle
    kind = best.kind
    set_event(state, kind, best.sphere, best.fixed)
    clear_tabu(state)
    if kind == TWO_COLLISION:
        k = best.sphere
        put_contact(contacts, FIRST, sphere_1, fixed_1, q1, point_at(d1, frame, phi))
        put_contact(contacts, SECOND, sphere_2, fixed_2, q2, point_at(d2, frame, phi))
        put_contact(contacts, THIRD, k, best.fixed, best.image, point_at(row(world, k), frame, phi))
        mode, first, second = select_mode(contacts, THREE_CONTACTS, cm_at(frame, phi), rules.eps_t)
        adopt_mode(state, mode, first, second, contacts, THREE_CONTACTS)
    elif kind == TWO_DISCONNECT:
        state.contacts = 1
        if best.released == FIRST:  # the second contact stays, as the first
            set_contact(state, FIRST, sphere_2, fixed_2)
        if not best.delayed:
            state.tabu_sphere = best.sphere
            state.tabu_fixed = best.fixed
            state.tabu_rolling = 1
    elif kind == TWO_DPHI:
        adopt_mode(state, best.next_mode, best.next_first, NONE, contacts, TWO_CONTACTS)
    elif kind == TWO_HORIZONTAL:
        state.contacts = 0
        state.tabu_sphere = best.sphere
        state.tabu_fixed = best.fixed
    elif kind == TWO_BOTTOM:
        state.status = HANGING_TWO
    else:  # TWO_GROUND
        state.status = ON_GROUND
        state.contacts = 3
        set_contact(state, THIRD, best.sphere, GROUND)
        state.event_fixed = GROUND
    return q1, m, phi
