"""Many particles in one kernel call: settle each and add it to the pile, without returning to
Python in between (the per-call overhead would otherwise dominate for single spheres).

The kernel stops early, and says why, whenever Python has to act: a particle collapsed and must
be redropped (Python redoes it on the one-particle path), the grid must grow upwards, a particle
drew from the random stream (Python records the stream state for replays), or a stop was
requested.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..jit import helper, njit
from ..neighbours import layer_of
from ..pile import append_spheres
from .settle import Descent, Scratch, descend, make_scratch, start_height, wrapped_positions
from .state import COLLAPSED, STALLED, STATE, STOPPED, TRACE_EVENT, Body

DONE, REDROP, GROW, DREW, STOP = range(5)


class Particles(NamedTuple):
    """The drawn particles, their spheres stacked: body offsets (S, 3) and radii (S,), particle
    i's in rows ``sphere_starts[i] .. sphere_starts[i + 1] - 1`` (particles of a mixture or a size
    distribution differ); rotations (N, 3, 3), drop centres (N, 3) (x, y of the centre of mass; z
    is set at the drop); ``single`` (N,) bool, single spheres (no contact re-detection); and
    ``start``, the run's index of particle 0 of them (the pile records each sphere's particle by
    that index)."""

    offsets: np.ndarray
    radii: np.ndarray
    sphere_starts: np.ndarray
    rotations: np.ndarray
    centres: np.ndarray
    single: np.ndarray
    start: int


class Dropping(NamedTuple):
    """How the batch drops its particles: ``redrop`` (stop with REDROP at a collapsed or stalled
    particle, else freeze it where it stopped); ``reach``, a bound of the distance of any sphere
    surface from the cm; ``clearance``, the drop height of the lowest sphere above the pile's
    top."""

    redrop: bool
    reach: float
    clearance: float


class Outcomes(NamedTuple):
    """What the batch kernel records per particle (N rows each): events, final status, contacts,
    centre of mass (N, 3) and rotation (N, 3, 3)."""

    events: np.ndarray
    status: np.ndarray
    contacts: np.ndarray
    centre: np.ndarray
    rotation: np.ndarray


@helper
def body_of(particles, i, rotation, centre):
    """Particle ``i``'s `Body`: its offsets and radii (rows of the stacked spheres), posed by
    ``rotation`` and ``centre`` (scratch the descent updates)."""
    first_sphere = particles.sphere_starts[i]
    last_sphere = particles.sphere_starts[i + 1]
    return Body(particles.offsets[first_sphere:last_sphere], particles.radii[first_sphere:last_sphere], rotation, centre)


@helper
def place(particles, i, body, pile, world):
    """Add particle ``i`` at the final pose of its `Body` to the pile, x and y wrapped (``world``
    is scratch of its size)."""
    wrapped_positions(body, pile.grid, world)
    append_spheres(pile, world, body.radii, particles.start + i)


@helper
def record(out, i, events, status, contacts, centre, rotation):
    """Row ``i`` of the `Outcomes`."""
    out.events[i] = events
    out.status[i] = status
    out.contacts[i] = contacts
    for a in range(3):
        out.centre[i, a] = centre[a]
        for b in range(3):
            out.rotation[i, a, b] = rotation[a, b]


@njit(cache=True, nogil=True)
def settle_many(particles, first, last, dropping, pile, rules, rng, stop_flag, out):
    """Settle particles ``first .. last-1`` onto the pile in order and add them to it.

    Parameters
    ----------
    particles : Particles
        All drawn particles (read only).
    first, last : int
        The range to settle.
    dropping : Dropping
        Redrop or freeze, the particles' reach and drop clearance.
    pile : PileArrays
        The pile, with room for all the particles' spheres; each settled particle is added to it
        (`sdbd.pile.append_spheres`: its arrays, grid, size and top).
    rules : Rules
        Step, tolerances and limits.
    rng : (625,) uint32
        Random stream.
    stop_flag : (1,) int64
        When non-zero (looked at every `sdbd.descent.settle.STOP_CHECK` events), the kernel
        returns STOP leaving the current particle unsettled and the stream as before it.
    out : Outcomes
        Receives rows ``first .. next-1``.

    Returns
    -------
    ``(next particle, reason)`` with reason DONE, REDROP (particle ``next`` collapsed; the stream
    is restored to before it), GROW (the grid is too low for particle ``next``), DREW (the
    particle before ``next`` drew from the stream) or STOP.
    """
    redrop, reach, clearance = dropping
    grid = pile.grid
    sphere_starts = particles.sphere_starts
    largest = 1
    for i in range(first, last):
        largest = max(largest, sphere_starts[i + 1] - sphere_starts[i])
    before = rng.copy()  # the stream before particle i: no earlier particle of this call drew
    positions = np.empty((largest, 3))
    no_trace = np.zeros(0, dtype=TRACE_EVENT)
    states = np.zeros(1, dtype=STATE)
    state = states[0]
    room = make_scratch(largest)
    rotation = np.empty((3, 3))
    c = np.empty(3)
    for i in range(first, last):
        top = pile.top[0]
        if layer_of(top + clearance + 2.0 * reach + grid.rmax, grid) >= pile.head.shape[2]:
            return i, GROW
        for a in range(3):  # element by element: array-slice assignment costs seconds to compile
            c[a] = particles.centres[i, a]
            for b in range(3):
                rotation[a, b] = particles.rotations[i, a, b]
        body = body_of(particles, i, rotation, c)
        spheres = len(body.radii)
        descent = Descent(particles.single[i], states, no_trace, stop_flag, Scratch(room.world[:spheres], room.contacts))
        c[2] = start_height(body, top, clearance)
        events = descend(body, pile, rules, rng, descent)
        if state.status == STOPPED or (redrop and (state.status == COLLAPSED or state.status == STALLED)):
            for s in range(len(rng)):
                rng[s] = before[s]
            return i, STOP if state.status == STOPPED else REDROP
        place(particles, i, body, pile, positions[:spheres])
        record(out, i, events, state.status, state.contacts, c, rotation)
        if state.draws > 0:
            return i + 1, DREW
    return last, DONE
