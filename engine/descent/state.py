"""The descent state shared by the kernels, the rules they follow, and the codes of statuses and
events.

The moving cluster is a `Body` (sphere offsets and radii, and its pose). Its bookkeeping is one
record of the structured dtype `STATE` (numba reads and writes its fields by name, at no cost):
its status, its contacts (``contact_sphere[i]``, a sphere of the cluster, touching
``fixed_sphere[i]``, a sphere of the pile or `GROUND`), the contact it must not re-detect (tabu),
and the event that ended the last motion. A trace row (`TRACE_EVENT`) holds that record after the
event (``state``), the motion and the pose.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..jit import helper

# Codes are numpy int64 scalars, not Python ints: numba compiles a function once per distinct
# literal int argument, but once for all int64 values.
NONE = np.int64(-1)  # no sphere
GROUND = np.int64(-2)  # the floor, as a fixed sphere

# -- statuses --
MOVING = np.int64(0)
ON_GROUND = np.int64(1)  # touched the sticky floor
LOCKED = np.int64(2)  # three or more contacts, no feasible motion
HANGING_ONE = np.int64(3)  # centre of mass reached the bottom of a one-contact rotation
HANGING_TWO = np.int64(4)  # centre of mass reached the bottom of a two-contact rotation
COLLAPSED = np.int64(5)  # one fixed sphere touches two cluster spheres: motion undefined
STALLED = np.int64(6)  # slow-progress guard
STOPPED = np.int64(7)  # a stop was requested (the particle is left unsettled)
EVENT_LIMIT = np.int64(8)  # `Rules.max_events` events without settling: frozen where it is
STATUS_NAMES = (
    "moving",
    "on the floor",
    "locked on contacts",
    "hanging on one contact",
    "hanging on two contacts",
    "collapsed (duplicate contact)",
    "stalled (slow progress)",
    "stopped on request",
    "event limit reached",
)

# -- events (what ended the motion segment) --
FALL_ON_SPHERE = np.int64(0)
FALL_ON_GROUND = np.int64(1)
ONE_DPHI = np.int64(10)
ONE_COLLISION = np.int64(11)
ONE_HORIZONTAL = np.int64(12)
ONE_BOTTOM = np.int64(13)
ONE_GROUND = np.int64(14)
TWO_COLLISION = np.int64(20)
TWO_DISCONNECT = np.int64(21)
TWO_DPHI = np.int64(22)
TWO_HORIZONTAL = np.int64(23)
TWO_BOTTOM = np.int64(24)
TWO_GROUND = np.int64(25)
EVENT_NAMES = {
    FALL_ON_SPHERE: "fall → collision",
    FALL_ON_GROUND: "fall → floor",
    ONE_DPHI: "rolling on 1 contact → Δφ step",
    ONE_COLLISION: "rolling on 1 contact → collision",
    ONE_HORIZONTAL: "rolling on 1 contact → contact sphere horizontal",
    ONE_BOTTOM: "rolling on 1 contact → hanging",
    ONE_GROUND: "rolling on 1 contact → floor",
    TWO_COLLISION: "rolling on 2 contacts → collision",
    TWO_DISCONNECT: "rolling on 2 contacts → contact released",
    TWO_DPHI: "rolling on 2 contacts → Δφ step",
    TWO_HORIZONTAL: "rolling on 2 contacts → contact sphere horizontal",
    TWO_BOTTOM: "rolling on 2 contacts → hanging",
    TWO_GROUND: "rolling on 2 contacts → floor",
}

#: One cluster's descent state. A record dtype: numpy reads and writes its fields as attributes
#: too, as numba does (the same numba type as the plain structured dtype), so that the kernels also
#: run as Python under ``NUMBA_DISABLE_JIT``.
STATE = np.dtype((np.record, [
    ("status", np.int64),
    ("contacts", np.int64),  # closed contacts the motion uses: 0 fall, 1, 2; up to 3 when stable
    ("contact_sphere", np.int64, 3),  # cluster sphere of contact i
    ("fixed_sphere", np.int64, 3),  # pile sphere (or GROUND) of contact i
    ("tabu_sphere", np.int64),  # a contact released by the last event: not a collision ...
    ("tabu_fixed", np.int64),
    ("tabu_rolling", np.int64),  # ... also while rolling on one contact (1), or only in a fall (0)
    ("event", np.int64),  # what ended the last motion (an event code)
    ("event_sphere", np.int64),  # the cluster sphere and the fixed sphere of that event
    ("event_fixed", np.int64),
    ("draws", np.int64),  # draws from the random stream during this descent (degeneracy nudges)
]))
#: One event of a trace (a record dtype too): the `STATE` after it (``state``), its motion (a fall
#: by ``drop``, or a rotation by ``angle`` about the axis through ``axis_point`` along
#: ``axis_direction``), the pose after it (with the periodic ``wrap`` of the centre of mass applied).
TRACE_EVENT = np.dtype((np.record, [
    ("state", STATE),
    ("axis_point", np.float64, 3),
    ("axis_direction", np.float64, 3),
    ("angle", np.float64),
    ("drop", np.float64),
    ("rotation", np.float64, (3, 3)),
    ("centre", np.float64, 3),
    ("wrap", np.float64, 2),
]))


class Body(NamedTuple):
    """The moving cluster: body-frame sphere ``offsets`` (K, 3) from its centre of mass, sphere
    ``radii`` (K,), and its pose, ``rotation`` (3, 3) (columns: the body axes in the world) and
    ``centre`` (3,), the centre of mass; a descent updates the pose in place."""

    offsets: np.ndarray
    radii: np.ndarray
    rotation: np.ndarray
    centre: np.ndarray


class Rules(NamedTuple):
    """The step, the tolerances (`sdbd.config.Tolerances`, spec §7.5) and the limits of a
    descent, as the kernels read them."""

    dphi: float
    eps: float
    eps_z: float
    eps_t: float
    eps_collapse: float
    eps_contact: float
    on_top: float
    in_plane: float
    slow_distance: float
    slow_events: int
    max_events: int


def make_rules(tolerances, dphi: float) -> Rules:
    t = tolerances
    return Rules(
        float(dphi), t.eps, t.eps_z, t.eps_t, t.eps_collapse, t.eps_contact, t.on_top,
        t.in_plane, t.slow_distance, int(t.slow_events), int(t.max_events),
    )


#: Slots of the contact arrays (``contact_sphere``, ``fixed_sphere``, a `ContactList`).
FIRST, SECOND, THIRD = np.int64(0), np.int64(1), np.int64(2)
#: Sizes of the contact sets of a collision while rolling on one and on two contacts.
TWO_CONTACTS, THREE_CONTACTS = np.int64(2), np.int64(3)


@helper
def reset_state(state):
    """A cluster about to fall: no contacts, no tabu, moving."""
    state.status = MOVING
    state.contacts = 0
    for i in range(3):
        state.contact_sphere[i] = NONE
        state.fixed_sphere[i] = NONE
    state.tabu_sphere = NONE
    state.tabu_fixed = NONE
    state.tabu_rolling = 0
    state.event = NONE
    state.event_sphere = NONE
    state.event_fixed = NONE
    state.draws = 0


@helper
def set_event(state, event, sphere, fixed):
    state.event = event
    state.event_sphere = sphere
    state.event_fixed = fixed


@helper
def set_contact(state, i, sphere, fixed):
    state.contact_sphere[i] = sphere
    state.fixed_sphere[i] = fixed


@helper
def clear_tabu(state):
    state.tabu_sphere = NONE
    state.tabu_fixed = NONE
    state.tabu_rolling = 0
