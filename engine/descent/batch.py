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
from ..pile import insert_spheres
from .settle import Scratch, descend, make_scratch, start_height, wrapped_positions
from .state import COLLAPSED, STALLED, STATE, STOPPED, TRACE_EVENT

DONE, REDROP, GROW, DREW, STOP = range(5)


class Particles(NamedTuple):
    """The drawn particles, their spheres stacked: body offsets (S, 3) and radii (S,), particle
    i's in rows ``sphere_starts[i] .. sphere_starts[i + 1] - 1`` (particles of a mixture or a size
    distribution differ); rotations (N, 3, 3), drop centres (N, 3) (x, y of the centre of mass; z
    is set at the drop); ``single`` (N,) bool, single spheres (no contact re-detection)."""

    offsets: np.ndarray
    radii: np.ndarray
    sphere_starts: np.ndarray
    rotations: np.ndarray
    centres: np.ndarray
    single: np.ndarray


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
def place(i, offsets, radii, rotation, centre, pile, count, top, world):
    """Add particle ``i`` at its final pose (``offsets``, ``radii`` in the body frame, ``rotation``,
    ``centre``) to the pile as spheres ``count ..``, x and y wrapped (``world`` is scratch of its
    size); returns the pile's new top."""
    grid = pile.grid
    wrapped_positions(offsets, rotation, centre, grid, world)
    for k in range(len(radii)):
        for x in range(3):
            pile.centres[count + k, x] = world[k, x]
        pile.radii[count + k] = radii[k]
        pile.particle[count + k] = i
        top = max(top, world[k, 2] + radii[k])
    insert_spheres(pile, count, count + len(radii))
    return top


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
def settle_many(particles, first, last, dropping, pile, pile_size, rules, rng, stop_flag, out):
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
        The pile, with room for all the particles' spheres.
    pile_size : (2,) float64
        ``[spheres in the pile, pile top (highest z + R)]``, updated on return.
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
    count = int(pile_size[0])
    top = pile_size[1]
    before = rng.copy()  # the stream before particle i: no earlier particle of this call drew
    positions = np.empty((largest, 3))
    no_trace = np.zeros(0, dtype=TRACE_EVENT)
    states = np.zeros(1, dtype=STATE)
    state = states[0]
    room = make_scratch(largest)
    rotation = np.empty((3, 3))
    c = np.empty(3)
    for i in range(first, last):
        highest = top + clearance + 2.0 * reach + grid.rmax
        if int((highest - grid.z_low) / grid.cell_z) >= pile.head.shape[2]:
            pile_size[0] = count
            pile_size[1] = top
            return i, GROW
        for a in range(3):  # element by element: array-slice assignment costs seconds to compile
            c[a] = particles.centres[i, a]
            for b in range(3):
                rotation[a, b] = particles.rotations[i, a, b]
        first_sphere = sphere_starts[i]
        spheres = sphere_starts[i + 1] - first_sphere
        offsets = particles.offsets[first_sphere : first_sphere + spheres]
        radii = particles.radii[first_sphere : first_sphere + spheres]
        world = positions[:spheres]
        scratch = Scratch(room.world[:spheres], room.contacts)
        c[2] = start_height(offsets, radii, rotation, c, top, clearance)
        events = descend(
            offsets, radii, rotation, c, particles.single[i], pile, rules, rng, states, no_trace, stop_flag, scratch
        )
        if state.status == STOPPED or (redrop and (state.status == COLLAPSED or state.status == STALLED)):
            for s in range(len(rng)):
                rng[s] = before[s]
            pile_size[0] = count
            pile_size[1] = top
            return i, STOP if state.status == STOPPED else REDROP
        top = place(i, offsets, radii, rotation, c, pile, count, top, world)
        count += spheres
        record(out, i, events, state.status, state.contacts, c, rotation)
        if state.draws > 0:
            pile_size[0] = count
            pile_size[1] = top
            return i + 1, DREW
    pile_size[0] = count
    pile_size[1] = top
    return last, DONE
