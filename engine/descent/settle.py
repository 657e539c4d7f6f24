"""The descent of one cluster (spec §6): events until it is stable.

The cluster is a rigid body: body-frame sphere offsets, a rotation matrix and the centre of mass.
Each event moves the pose (a vertical fall or a rotation about an axis); world positions are
recomputed from the pose, so the cluster stays exactly rigid however many events it makes.

Loop, per event::

    count the event; remember the cm
    dispatch on the number of contacts: fall / roll on one / roll on two
    apply the motion to the pose
    if the cm barely moved and the cluster is still moving (not for single spheres):
        re-detect contacts by proximity; a fixed sphere touching two cluster spheres collapses
        the cluster, otherwise the mode selection on all contacts gives the new state
    every `slow_events` events: stop the cluster if its cm advanced less than `slow_distance`
    wrap the cm into the periodic cell
    record the event in the trace (when tracing)
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..geometry import rotation_matrix
from ..pile import PERIOD_X, PERIOD_Y, RMAX, wrap_coordinate
from .falling import fall
from .modes import adopt_mode, select_mode
from .neighbours import spheres_in_box
from .one_contact import roll_on_one
from .state import (
    ANGLE,
    AXIS_DIRECTION,
    AXIS_POINT,
    COLLAPSED,
    CONTACTS,
    D1,
    D2,
    D3,
    DROP,
    EPS_COLLAPSE,
    EPS_CONTACT,
    EPS_T,
    EPS_Z,
    GROUND,
    MOTION_SIZE,
    MOVING,
    NONE,
    ON_GROUND,
    P1,
    P2,
    P3,
    SLOW_DISTANCE,
    STALLED,
    STATE_SIZE,
    STATUS,
    TABU_D,
    TABU_P,
)
from .two_contacts import roll_on_two

#: Columns of a trace row of floats: the motion, then the pose after the event.
TRACE_MOTION, TRACE_ROTATION, TRACE_CM, TRACE_WRAP = 0, MOTION_SIZE, MOTION_SIZE + 9, MOTION_SIZE + 12
TRACE_FLOATS = MOTION_SIZE + 14


@njit(cache=True)
def world_positions(offsets, rotation, c, out):
    """Sphere centres of the pose: ``c + rotation @ offset``."""
    for k in range(len(offsets)):
        for i in range(3):
            out[k, i] = (
                c[i]
                + rotation[i, 0] * offsets[k, 0]
                + rotation[i, 1] * offsets[k, 1]
                + rotation[i, 2] * offsets[k, 2]
            )


@njit(cache=True)
def _turn_pose(turn, a, rotation, c):
    """Rotate the pose by ``turn`` about the point ``a``: ``rotation <- turn rotation``,
    ``c <- a + turn (c - a)``, written out (no BLAS, which numba would take from scipy)."""
    for j in range(3):
        r0, r1, r2 = rotation[0, j], rotation[1, j], rotation[2, j]
        for i in range(3):
            rotation[i, j] = turn[i, 0] * r0 + turn[i, 1] * r1 + turn[i, 2] * r2
    d0, d1, d2 = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    for i in range(3):
        c[i] = a[i] + turn[i, 0] * d0 + turn[i, 1] * d1 + turn[i, 2] * d2


@njit(cache=True)
def start_height(offsets, radii, rotation, c, top, clearance):
    """Height of the cm at which the lowest sphere is ``clearance`` above the pile's ``top``."""
    world = np.empty((len(offsets), 3))
    world_positions(offsets, rotation, c, world)
    lowest = np.inf
    for k in range(len(offsets)):
        lowest = min(lowest, world[k, 2] - c[2] - radii[k])
    return top + clearance - lowest


@njit(cache=True)
def wrapped_positions(offsets, rotation, c, gf, out):
    """Sphere centres of the pose with x and y wrapped into the cell one by one (as stored)."""
    world_positions(offsets, rotation, c, out)
    for k in range(len(offsets)):
        out[k, 0] = wrap_coordinate(out[k, 0], gf[PERIOD_X])
        out[k, 1] = wrap_coordinate(out[k, 1], gf[PERIOD_Y])


@njit(cache=True)
def _redetect(r, radii, c, centres, fixed_radii, next_in_cell, head, gf, gi, state, tol):
    """Contacts by proximity (gap < eps_contact), then the mode selection on all of them.

    Keeps the contact the last event released out (spec §11.12a); the floor counts (§11.10).
    """
    count = 0
    sphere_of = np.empty(16, dtype=np.int64)
    fixed_of = np.empty(16, dtype=np.int64)
    fixed = np.empty((16, 3))
    moving = np.empty((16, 3))
    candidates = np.empty(64, dtype=np.int64)
    images = np.empty((64, 3))
    for k in range(len(radii)):
        if r[k, 2] - radii[k] < tol[EPS_CONTACT]:
            state[STATUS] = ON_GROUND
            state[CONTACTS] = 1
            state[D1] = k
            state[P1] = GROUND
            return
        reach = radii[k] + gf[RMAX] + tol[EPS_CONTACT]
        near, candidates, images = spheres_in_box(
            r[k] - reach, r[k] + reach, centres, next_in_cell, head, gf, gi, candidates, images
        )
        for index in range(near):
            j = candidates[index]
            if k == state[TABU_D] and j == state[TABU_P]:
                continue
            q = images[index]
            gap = math.sqrt((r[k, 0] - q[0]) ** 2 + (r[k, 1] - q[1]) ** 2 + (r[k, 2] - q[2]) ** 2) - (
                radii[k] + fixed_radii[j]
            )
            if gap < tol[EPS_CONTACT]:
                if count == len(sphere_of):
                    sphere_of = np.concatenate((sphere_of, np.empty_like(sphere_of)))
                    fixed_of = np.concatenate((fixed_of, np.empty_like(fixed_of)))
                    fixed = np.concatenate((fixed, np.empty_like(fixed)))
                    moving = np.concatenate((moving, np.empty_like(moving)))
                sphere_of[count] = k
                fixed_of[count] = j
                fixed[count] = q
                moving[count] = r[k]
                count += 1
    for a in range(count):
        for b in range(a):
            if fixed_of[a] == fixed_of[b]:
                state[STATUS] = COLLAPSED
                return
    mode, first, second = select_mode(fixed, moving, count, c, tol[EPS_T])
    state[D1] = NONE
    state[P1] = NONE
    state[D2] = NONE
    state[P2] = NONE
    state[D3] = NONE
    state[P3] = NONE
    adopt_mode(state, mode, first, second, sphere_of[:count], fixed_of[:count])


@njit(cache=True, nogil=True)
def settle(
    offsets, radii, rotation, c, single,
    centres, fixed_radii, next_in_cell, head, column_top, gf, gi,
    tol, slow_events, dphi, rng, state, trace_ints, trace_floats,
):
    """Let one cluster descend until it is stable; ``rotation`` and ``c`` are updated in place.

    ``state`` (see `state`) comes in fresh and leaves with the final status and contacts.
    ``trace_ints``/``trace_floats`` receive one row per event while rows are left (pass empty
    arrays not to trace). Returns the number of events.
    """
    r = np.empty((len(radii), 3))
    world_positions(offsets, rotation, c, r)
    motion = np.zeros(MOTION_SIZE)
    picks_i = np.empty((2, 6), dtype=np.int64)
    picks_f = np.empty((2, 5))
    window_start = c.copy()
    unwrap = np.zeros(2)
    events = 0
    while state[STATUS] == MOVING:
        events += 1
        previous = c.copy()
        contacts = state[CONTACTS]
        if contacts == 0:
            fall(r, radii, centres, fixed_radii, next_in_cell, head, column_top, gf, gi, state, motion, tol[EPS_Z])
            motion[AXIS_POINT : AXIS_POINT + 6] = 0.0
            motion[ANGLE] = 0.0
            c[2] -= motion[DROP]
        else:
            if contacts == 1:
                roll_on_one(
                    r, radii, c, centres, fixed_radii, next_in_cell, head, gf, gi, state,
                    motion, tol, dphi, rng, picks_i, picks_f,
                )
            else:
                roll_on_two(
                    r, radii, c, centres, fixed_radii, next_in_cell, head, gf, gi, state,
                    motion, tol, dphi, rng, picks_i, picks_f,
                )
            motion[DROP] = 0.0
            a = motion[AXIS_POINT : AXIS_POINT + 3].copy()
            n = motion[AXIS_DIRECTION : AXIS_DIRECTION + 3].copy()
            turn = rotation_matrix(n, motion[ANGLE])
            _turn_pose(turn, a, rotation, c)
        world_positions(offsets, rotation, c, r)
        if not single and state[STATUS] == MOVING:
            moved = math.sqrt(
                (c[0] - previous[0]) ** 2 + (c[1] - previous[1]) ** 2 + (c[2] - previous[2]) ** 2
            )
            if moved < tol[EPS_COLLAPSE]:
                _redetect(r, radii, c, centres, fixed_radii, next_in_cell, head, gf, gi, state, tol)
        if events % slow_events == 0 and state[STATUS] == MOVING:
            if events > slow_events:  # the first window always passes, as in the reference
                progress = math.sqrt(
                    (c[0] + unwrap[0] - window_start[0]) ** 2
                    + (c[1] + unwrap[1] - window_start[1]) ** 2
                    + (c[2] - window_start[2]) ** 2
                )
                if progress < tol[SLOW_DISTANCE]:
                    state[STATUS] = STALLED
            window_start[0] = c[0] + unwrap[0]
            window_start[1] = c[1] + unwrap[1]
            window_start[2] = c[2]
        shift_x = 0.0
        shift_y = 0.0
        if c[0] < 0.0:
            shift_x = gf[PERIOD_X]
        elif c[0] > gf[PERIOD_X]:
            shift_x = -gf[PERIOD_X]
        if c[1] < 0.0:
            shift_y = gf[PERIOD_Y]
        elif c[1] > gf[PERIOD_Y]:
            shift_y = -gf[PERIOD_Y]
        if shift_x != 0.0 or shift_y != 0.0:
            c[0] += shift_x
            c[1] += shift_y
            unwrap[0] -= shift_x
            unwrap[1] -= shift_y
            world_positions(offsets, rotation, c, r)
        row = events - 1
        if row < len(trace_ints):
            trace_ints[row, :STATE_SIZE] = state
            trace_floats[row, TRACE_MOTION : TRACE_MOTION + MOTION_SIZE] = motion
            for i in range(3):
                for j in range(3):
                    trace_floats[row, TRACE_ROTATION + 3 * i + j] = rotation[i, j]
            trace_floats[row, TRACE_CM : TRACE_CM + 3] = c
            trace_floats[row, TRACE_WRAP] = shift_x
            trace_floats[row, TRACE_WRAP + 1] = shift_y
    return events
