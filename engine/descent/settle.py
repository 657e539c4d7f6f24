"""The descent of one cluster (spec §6): events until it is stable.

The cluster is a rigid body (`sdbd.descent.state.Body`): body-frame sphere offsets, a rotation
matrix and the centre of mass. Each event moves the pose (a vertical fall or a rotation about an
axis); world positions are recomputed from the pose, so the cluster stays exactly rigid however
many events it makes.

Loop, per event::

    every STOP_CHECK events: return if a stop was requested (status STOPPED)
    count the event; remember the cm
    dispatch on the number of contacts: fall / roll on one / roll on two
    apply the motion to the pose
    if the cm barely moved and the cluster is still moving (not for single spheres):
        re-detect contacts by proximity; a fixed sphere touching two cluster spheres collapses
        the cluster, otherwise the mode selection on all contacts gives the new state
    every `slow_events` events: stop the cluster if its cm advanced less than `slow_distance`
    after `max_events` events: stop the cluster (status EVENT_LIMIT)
    wrap the cm into the periodic cell
    record the event in the trace (while it has rows left)

Nothing is allocated per event: the scratch (`Scratch`) is made once per call (per batch in
`sdbd.descent.batch`), vectors are tuples.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..geometry import turn_pose
from ..jit import helper, njit
from ..neighbours import box_cells, cell_shift, wrap_coordinate, wrapped_cell
from .falling import fall
from .modes import ContactList, adopt_mode, contact_list, put_contact, select_mode
from .one_contact import roll_on_one
from .reads import note_column
from .state import (
    COLLAPSED,
    EVENT_LIMIT,
    FIRST,
    GROUND,
    MOVING,
    NONE,
    ON_GROUND,
    STALLED,
    STOPPED,
    reset_state,
    set_contact,
)
from .two_contacts import roll_on_two

#: Events between two looks at the stop flag.
STOP_CHECK = 1024


class Scratch(NamedTuple):
    """Buffers of one settle (or batch) call: the cluster's sphere centres and the contact list."""

    world: np.ndarray  # (K, 3)
    contacts: ContactList


class Descent(NamedTuple):
    """What one descent reads and writes besides the `Body`, the pile, the rules and the stream:
    ``single``, a single sphere (no contact re-detection: it cannot collapse); ``states`` (1,)
    STATE, which receives the final state; ``trace`` (E,) TRACE_EVENT, which receives the first E
    events (empty: no trace); ``stop_flag`` (1,) int64, looked at every `STOP_CHECK` events (when
    non-zero the descent returns with status STOPPED); ``scratch``, the `Scratch`."""

    single: bool
    states: np.ndarray
    trace: np.ndarray
    stop_flag: np.ndarray
    scratch: Scratch


@njit(cache=True)
def make_scratch(spheres):
    """Scratch for clusters of ``spheres`` spheres (room for 12 contacts per sphere and more;
    a larger contact set gets a bigger list for that one re-detection)."""
    return Scratch(np.empty((spheres, 3)), contact_list(12 * spheres + 16))


@helper
def world_positions(body, out):
    """Sphere centres of the `Body`'s pose: ``centre + rotation @ offset``."""
    offsets, _, rotation, centre = body
    for k in range(len(offsets)):
        for i in range(3):
            out[k, i] = (
                centre[i]
                + rotation[i, 0] * offsets[k, 0]
                + rotation[i, 1] * offsets[k, 1]
                + rotation[i, 2] * offsets[k, 2]
            )


@njit(cache=True)
def start_height(body, top, clearance):
    """Height of the `Body`'s cm at which its lowest sphere is ``clearance`` above the pile's
    ``top``."""
    offsets, radii, rotation, centre = body
    lowest = np.inf
    for k in range(len(offsets)):
        z = centre[2] + rotation[2, 0] * offsets[k, 0] + rotation[2, 1] * offsets[k, 1] + rotation[2, 2] * offsets[k, 2]
        lowest = min(lowest, z - centre[2] - radii[k])
    return top + clearance - lowest


@njit(cache=True)
def wrapped_positions(body, grid, out):
    """Sphere centres of the `Body`'s pose with x and y wrapped into the cell one by one (as
    stored)."""
    world_positions(body, out)
    for k in range(len(out)):
        out[k, 0] = wrap_coordinate(out[k, 0], grid.period_x)
        out[k, 1] = wrap_coordinate(out[k, 1], grid.period_y)


@helper
def _grown(contacts):
    bigger = contact_list(2 * len(contacts.contact_sphere))
    for i in range(len(contacts.contact_sphere)):
        put_contact(
            bigger, i, contacts.contact_sphere[i], contacts.fixed_sphere[i],
            (contacts.fixed[i, 0], contacts.fixed[i, 1], contacts.fixed[i, 2]),
            (contacts.moving[i, 0], contacts.moving[i, 1], contacts.moving[i, 2]),
        )
    return bigger


@helper
def redetect(world, radii, centre, pile, state, rules, contacts):
    """Contacts by proximity (gap < eps_contact), then the mode selection on all of them.

    Keeps the contact the last event released out (spec §11.12a); the floor counts (§11.10). A
    fixed sphere touching two cluster spheres collapses the cluster. The walk over the cells is
    written out here for speed (see `sdbd.neighbours`).
    """
    grid = pile.grid
    head = pile.head
    count = np.int64(0)  # not the literal 0, for which numba would compile the callees again
    for k in range(len(radii)):
        x, y, z = world[k, 0], world[k, 1], world[k, 2]
        if z - radii[k] < rules.eps_contact:
            state.status = ON_GROUND
            state.contacts = 1
            set_contact(state, FIRST, k, GROUND)
            return
        reach = radii[k] + grid.rmax + rules.eps_contact
        ix0, ix1, iy0, iy1, iz0, iz1 = box_cells(
            (x - reach, y - reach, z - reach), (x + reach, y + reach, z + reach), grid, head.shape[2]
        )
        for ix in range(ix0, ix1 + 1):
            wx, shift_x = wrapped_cell(ix, grid.cells_x, grid.period_x)
            for iy in range(iy0, iy1 + 1):
                wy, shift_y = wrapped_cell(iy, grid.cells_y, grid.period_y)
                if iz0 <= iz1:
                    note_column(pile.reads, wx * grid.cells_y + wy, iz0, iz1, False)
                for iz in range(iz0, iz1 + 1):
                    j = head[wx, wy, iz]
                    while j >= 0:
                        if not (k == state.tabu_sphere and j == state.tabu_fixed):
                            q = (pile.centres[j, 0] + shift_x, pile.centres[j, 1] + shift_y, pile.centres[j, 2])
                            gap = math.sqrt((x - q[0]) ** 2 + (y - q[1]) ** 2 + (z - q[2]) ** 2) - (
                                radii[k] + pile.radii[j]
                            )
                            if gap < rules.eps_contact:
                                if count == len(contacts.contact_sphere):
                                    contacts = _grown(contacts)
                                put_contact(contacts, count, k, j, q, (x, y, z))
                                count += 1
                        j = pile.next_in_cell[j]
    for a in range(count):
        for b in range(a):
            if contacts.fixed_sphere[a] == contacts.fixed_sphere[b]:
                state.status = COLLAPSED
                return
    mode, first, second = select_mode(contacts, count, (centre[0], centre[1], centre[2]), rules.eps_t)
    for i in range(3):
        set_contact(state, i, NONE, NONE)
    adopt_mode(state, mode, first, second, contacts, count)


@helper
def _record(event, state, point, direction, angle, drop, body, shift_x, shift_y):
    """Write one trace row (a TRACE_EVENT record): the state, the motion, the `Body`'s pose and
    the shift of its wrap."""
    rotation = body.rotation
    centre = body.centre
    event.state = state
    for i in range(3):
        event.axis_point[i] = point[i]
        event.axis_direction[i] = direction[i]
        event.centre[i] = centre[i]
        for j in range(3):
            event.rotation[i, j] = rotation[i, j]
    event.angle = angle
    event.drop = drop
    event.wrap[0] = shift_x
    event.wrap[1] = shift_y


@njit(cache=True, nogil=True)
def descend(body, pile, rules, rng, descent):
    """Let the `Body` descend until it is stable, from a fall; its pose is updated in place.

    Parameters
    ----------
    body : Body
        The cluster: offsets, radii, rotation and centre of mass (x, y kept in the cell).
    pile : PileArrays
        The fixed spheres and their grid.
    rules : Rules
        Step, tolerances and limits.
    rng : (625,) uint32
        Random stream (degeneracy nudges draw from it).
    descent : Descent
        Single sphere or not, the final state, the trace, the stop flag and the scratch (the batch
        kernel makes the scratch once for all its particles).

    Returns
    -------
    The number of events.
    """
    radii, rotation, centre = body.radii, body.rotation, body.centre
    single, states, trace, stop_flag, scratch = descent
    state = states[0]
    world = scratch.world
    contacts = scratch.contacts
    grid = pile.grid
    reset_state(state)
    world_positions(body, world)
    window_x, window_y, window_z = centre[0], centre[1], centre[2]
    unwrap_x = 0.0
    unwrap_y = 0.0
    events = 0
    while state.status == MOVING:
        if events % STOP_CHECK == 0 and stop_flag[0] != 0:
            state.status = STOPPED
            break
        events += 1
        previous_x, previous_y, previous_z = centre[0], centre[1], centre[2]
        cm = (centre[0], centre[1], centre[2])
        point = (0.0, 0.0, 0.0)
        direction = (0.0, 0.0, 0.0)
        angle = 0.0
        drop = 0.0
        if state.contacts == 0:
            drop = fall(world, radii, pile, state, rules.eps_z)
            centre[2] -= drop
        else:
            if state.contacts == 1:
                point, direction, angle = roll_on_one(world, radii, cm, pile, state, rules, rng, contacts)
            else:
                point, direction, angle = roll_on_two(world, radii, cm, pile, state, rules, rng, contacts)
            turn_pose(direction, angle, point, rotation, centre)
        world_positions(body, world)
        if not single and state.status == MOVING:
            moved = math.sqrt(
                (centre[0] - previous_x) ** 2 + (centre[1] - previous_y) ** 2 + (centre[2] - previous_z) ** 2
            )
            if moved < rules.eps_collapse:
                redetect(world, radii, centre, pile, state, rules, contacts)
        if events % rules.slow_events == 0 and state.status == MOVING:
            if events > rules.slow_events:  # the first window always passes, as in the reference
                progress = math.sqrt(
                    (centre[0] + unwrap_x - window_x) ** 2 + (centre[1] + unwrap_y - window_y) ** 2
                    + (centre[2] - window_z) ** 2
                )
                if progress < rules.slow_distance:
                    state.status = STALLED
            window_x, window_y, window_z = centre[0] + unwrap_x, centre[1] + unwrap_y, centre[2]
        if events >= rules.max_events and state.status == MOVING:
            state.status = EVENT_LIMIT
        shift_x = cell_shift(centre[0], grid.period_x)
        shift_y = cell_shift(centre[1], grid.period_y)
        if shift_x != 0.0 or shift_y != 0.0:
            centre[0] += shift_x
            centre[1] += shift_y
            unwrap_x -= shift_x
            unwrap_y -= shift_y
            world_positions(body, world)
        if events <= len(trace):
            _record(trace[events - 1], state, point, direction, angle, drop, body, shift_x, shift_y)
    return events


def settle(body, pile, rules, rng, single, states, trace, stop_flag):
    """Let one cluster descend until it is stable, from a fall: `descend` with a `Descent` of the
    other arguments and a scratch of its own. Returns the number of events.

    A Python function: `descend` is the kernel (compiled once, for this path and the batch's).
    """
    return descend(body, pile, rules, rng, Descent(single, states, trace, stop_flag, make_scratch(len(body.radii))))
