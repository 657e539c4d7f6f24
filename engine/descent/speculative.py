"""One pile on several threads, with the serial run's result to the last bit: optimistic rounds.

The serial kernel (`sdbd.descent.batch.settle_many`) settles particle i on the pile of the
particles before it, then the next. Here the next W particles (the window) descend at once, in
rounds. In a round's parallel phase the T threads take the window's particles that have no result
yet, one after the other as each thread gets free, and let each descend on the pile as it is
(nothing writes the pile in this phase, so the threads share it without locks), with a copy of
the random stream; each descent notes what it read of the pile (`sdbd.descent.reads`: per grid
column, the layers whose cell lists it walked and whether it read the column's top). Then, in
order from the window's first particle, each result is checked and committed (its spheres added
to the pile by the serial kernel's own code):

* if the pile's top is no longer the one the particle was dropped from (a predecessor reached
  higher), its start height is not the serial one: every result of the window is dropped and the
  round ends (the next round descends them again from the new top);
* if a sphere committed since its descent lies in a cell it walked, or a column top it read has
  risen, its result is dropped and the round ends (it descends again in the next round, on the
  pile as it then is) -- unless it is the round's first, which descends again at once, serially;
* if it drew from the stream (degeneracy nudges draw from the one stream, in order) or its read
  log overflowed, it descends again at once, serially, on the pile as it now is;
* otherwise its result is committed as it is (a collapse or stall to be redropped, and a
  requested stop, return to the caller exactly as the serial kernel does).

Why the result is exact. A descent is a deterministic function of the particle, its start height
(from the pile's top), the stream (read only when it draws) and the answers of its queries of the
pile; an answer is made of the cell lists the query walks, the column tops it reads and the
spheres found, which never change once added. In the serial run particle j descends on the pile
of all particles before it; its speculative descent saw the pile as it was when that descent
began, with ``count`` spheres. A cell list changes only by a new sphere at its head, so "no sphere
added since lies in a cell j walked" is ``head[cell] < count`` for each such cell; a column top
only rises, and a column whose top j read is checked up to its current top. When these hold, the
top is the one j was dropped from and j drew nothing, every query of j's descent returns what it
returns in the serial run, event after event, so its final pose is the serial one bit for bit. A
particle descended again serially has all its predecessors committed: that is the serial descent
itself. Particles are committed in order, so the pile, the outcomes and the stream are those of
the serial run whatever the threads, the window or the timing (which thread takes which particle
changes nothing but the order the work is done in).

The counts of a run (`Tally`) do not depend on the machine's load: ``benchmarks/parallel.py``
predicts the speed-up on more cores from them.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import NamedTuple

import numba
import numpy as np
from numba import prange, types
from numba.extending import intrinsic
from numba.typed import List

from ..jit import helper, njit
from ..pile import PileArrays
from ..neighbours import layer_of
from .batch import DONE, DREW, GROW, REDROP, STOP, body_of, place, record, settle_many
from .modes import ContactList
from .reads import Reads, start_descent
from .settle import Descent, Scratch, descend, start_height
from .state import COLLAPSED, STALLED, STATE, STOPPED, TRACE_EVENT


class Workers(NamedTuple):
    """Scratch of the parallel phase, one row per thread: the `Scratch` of a descent (sphere
    centres, contact list), its `STATE`, its pose, its copy of the random stream and its `Reads`
    log (``descent``, ``stamp``, ``low``, ``high``, ``top``, ``columns``, ``touched``)."""

    world: np.ndarray  # (T, K, 3)
    contact_sphere: np.ndarray  # (T, L) int64
    fixed_sphere: np.ndarray  # (T, L) int64
    fixed: np.ndarray  # (T, L, 3)
    moving: np.ndarray  # (T, L, 3)
    states: np.ndarray  # (T,) STATE
    rotation: np.ndarray  # (T, 3, 3)
    centre: np.ndarray  # (T, 3)
    stream: np.ndarray  # (T, 625) uint32
    descent: np.ndarray  # (T,) int64
    stamp: np.ndarray  # (T, C) int64
    low: np.ndarray  # (T, C) int64
    high: np.ndarray  # (T, C) int64
    top: np.ndarray  # (T, C) bool
    columns: np.ndarray  # (T, R) int64
    touched: np.ndarray  # (T,) int64


class Slots(NamedTuple):
    """The window's results: particle j's is in row ``j % W`` while ``particle[j % W] == j``
    (-1: none). Each holds the pile's sphere count and top when the descent began
    (``pile_count``, ``dropped_from``), its events, final status, contacts, stream draws, pose,
    and what it read (``read_count`` columns, each with its lowest and highest layer and
    whether its top was read; at most R kept). ``todo`` and ``claimed`` hand out the rows to
    descend in a parallel phase."""

    particle: np.ndarray  # (W,) int64
    pile_count: np.ndarray  # (W,) int64
    dropped_from: np.ndarray  # (W,)
    events: np.ndarray  # (W,) int64
    status: np.ndarray  # (W,) int64
    contacts: np.ndarray  # (W,) int64
    draws: np.ndarray  # (W,) int64
    centre: np.ndarray  # (W, 3)
    rotation: np.ndarray  # (W, 3, 3)
    read_count: np.ndarray  # (W,) int64
    read_column: np.ndarray  # (W, R) int64
    read_low: np.ndarray  # (W, R) int64
    read_high: np.ndarray  # (W, R) int64
    read_top: np.ndarray  # (W, R) bool
    todo: np.ndarray  # (W,) int64, particles to descend in this phase
    claimed: np.ndarray  # (1,) int64, entries of todo taken by the threads


class Tally(NamedTuple):
    """What a speculative run did, counted (each a (1,) int64, added to call after call; none
    depends on the timing): ``rounds``; descents in the parallel phases (``speculated``), their
    events (``speculated_events``) and the phases' length in events on T threads taking the
    descents in order, each to the first free thread (``critical_events``); results ``committed``;
    read ``conflicts`` (dropped, descended again in a later round) and ``serial`` descents (a
    conflict at a round's start, a stream draw, an overflowed read log) with their events
    (``serial_events``); rounds ended by a new pile top (``top_changes``) and the results they
    dropped (``discarded``)."""

    rounds: np.ndarray
    speculated: np.ndarray
    speculated_events: np.ndarray
    critical_events: np.ndarray
    committed: np.ndarray
    conflicts: np.ndarray
    serial: np.ndarray
    serial_events: np.ndarray
    top_changes: np.ndarray
    discarded: np.ndarray


class Speculation(NamedTuple):
    """What the speculative kernel needs besides the serial kernel's arguments: the threads'
    `Workers`, the window's `Slots` and the `Tally`."""

    workers: Workers
    slots: Slots
    tally: Tally


def usable_threads(threads: int) -> int:
    """``threads``, at most the threads of numba's pool (``NUMBA_NUM_THREADS``, the machine's
    cores by default): more rows of scratch would only take memory."""
    return max(1, min(threads, numba.config.NUMBA_NUM_THREADS))


@contextmanager
def numba_threads(threads: int):
    """numba's parallel kernels run on ``threads`` threads (`usable_threads`) in this thread while
    the block lasts (numba's setting is the calling thread's own; it is restored after)."""
    previous = numba.get_num_threads()
    numba.set_num_threads(usable_threads(threads))
    try:
        yield
    finally:
        numba.set_num_threads(previous)


def make_speculation(threads: int, window: int, spheres: int, columns: int, room: int) -> Speculation:
    """Scratch for ``threads`` threads and a window of ``window`` particles of up to ``spheres``
    spheres, on a grid of ``columns`` columns, keeping up to ``room`` columns of reads a descent."""
    contacts = 12 * spheres + 16  # as `sdbd.descent.settle.make_scratch`
    workers = Workers(
        np.empty((threads, spheres, 3)), np.empty((threads, contacts), np.int64), np.empty((threads, contacts), np.int64),
        np.empty((threads, contacts, 3)), np.empty((threads, contacts, 3)), np.zeros(threads, dtype=STATE),
        np.empty((threads, 3, 3)), np.empty((threads, 3)), np.empty((threads, 625), np.uint32),
        np.zeros(threads, np.int64), np.full((threads, columns), -1, np.int64), np.zeros((threads, columns), np.int64),
        np.zeros((threads, columns), np.int64), np.zeros((threads, columns), np.bool_),
        np.zeros((threads, room), np.int64), np.zeros(threads, np.int64),
    )
    slots = Slots(
        np.full(window, -1, np.int64), np.zeros(window, np.int64), np.zeros(window), np.zeros(window, np.int64),
        np.zeros(window, np.int64), np.zeros(window, np.int64), np.zeros(window, np.int64), np.zeros((window, 3)),
        np.zeros((window, 3, 3)), np.zeros(window, np.int64), np.zeros((window, room), np.int64),
        np.zeros((window, room), np.int64), np.zeros((window, room), np.int64), np.zeros((window, room), np.bool_),
        np.zeros(window, np.int64), np.zeros(1, np.int64),
    )
    return Speculation(workers, slots, Tally(*(np.zeros(1, np.int64) for _ in Tally._fields)))


@intrinsic
def _atomic_take(typingctx, counter):
    """``counter[0] += 1`` in one atomic step, returning the value before (threads taking work)."""

    def codegen(context, builder, signature, arguments):
        data = context.make_array(signature.args[0])(context, builder, arguments[0]).data
        return builder.atomic_rmw("add", data, context.get_constant(types.int64, 1), "seq_cst")

    return types.int64(counter), codegen


def _python_take(counter):
    """`_atomic_take` as Python, for the kernels run with the JIT disabled (``prange`` is then
    ``range``: one thread, nothing to make atomic)."""
    value = counter[0]
    counter[0] += 1
    return value


_take = _python_take if numba.config.DISABLE_JIT else _atomic_take


@helper
def _worker_reads(workers, t):
    """Thread ``t``'s `Reads` log (views of its rows)."""
    return Reads(
        True, workers.descent[t : t + 1], workers.stamp[t], workers.low[t], workers.high[t], workers.top[t],
        workers.columns[t], workers.touched[t : t + 1],
    )


@helper
def _speculate(particles, t, dropping, pile, pile_top, rules, rng, stop_flag, speculation):
    """Thread ``t``'s part of a parallel phase: it takes the particles of ``slots.todo`` one after
    the other and lets each descend on the pile as it is (read only), dropped from ``pile_top``,
    with the thread's copy of the stream and its read log; the results go to the `Slots`."""
    workers, slots, _ = speculation
    clearance = dropping.clearance
    reads = _worker_reads(workers, t)
    view = PileArrays(pile.centres, pile.radii, pile.particle, pile.next_in_cell, pile.head, pile.column_top,
                      pile.grid, pile.size, pile.top, reads)
    stream = workers.stream[t]
    for w in range(len(rng)):
        stream[w] = rng[w]  # the stream is only read when a descent draws, and then not kept
    states = workers.states[t : t + 1]
    state = states[0]
    rotation = workers.rotation[t]
    c = workers.centre[t]
    contacts = ContactList(workers.contact_sphere[t], workers.fixed_sphere[t], workers.fixed[t], workers.moving[t])
    no_trace = np.zeros(0, dtype=TRACE_EVENT)
    window = len(slots.particle)
    room = slots.read_column.shape[1]
    while True:
        k = _take(slots.claimed)
        if k >= window or slots.todo[k] < 0:
            return
        i = slots.todo[k]
        s = i % window
        for a in range(3):
            c[a] = particles.centres[i, a]
            for b in range(3):
                rotation[a, b] = particles.rotations[i, a, b]
        body = body_of(particles, i, rotation, c)
        spheres = len(body.radii)
        descent = Descent(particles.single[i], states, no_trace, stop_flag, Scratch(workers.world[t, :spheres], contacts))
        c[2] = start_height(body, pile_top, clearance)
        start_descent(reads)
        slots.events[s] = descend(body, view, rules, stream, descent)
        slots.status[s] = state.status
        slots.contacts[s] = state.contacts
        slots.draws[s] = state.draws
        for a in range(3):
            slots.centre[s, a] = c[a]
            for b in range(3):
                slots.rotation[s, a, b] = rotation[a, b]
        touched = reads.touched[0]
        slots.read_count[s] = touched
        for r in range(min(touched, room)):
            column = reads.columns[r]
            slots.read_column[s, r] = column
            slots.read_low[s, r] = reads.low[column]
            slots.read_high[s, r] = reads.high[column]
            slots.read_top[s, r] = reads.top[column]


@helper
def _unchanged(slots, s, pile):
    """Whether what row ``s``'s descent read of the pile is as it was then: no sphere added since
    to a cell it walked, no column top it read risen."""
    cells_y = pile.grid.cells_y
    layers = pile.head.shape[2]
    before = slots.pile_count[s]
    for r in range(slots.read_count[s]):
        column = slots.read_column[s, r]
        wx = column // cells_y
        wy = column - wx * cells_y
        upper = slots.read_high[s, r]
        if slots.read_top[s, r]:
            upper = max(upper, pile.column_top[wx, wy])
        for iz in range(max(slots.read_low[s, r], 0), min(upper, layers - 1) + 1):
            if pile.head[wx, wy, iz] >= before:
                return False
    return True


@helper
def _phase_length(slots, todo, threads, loads):
    """Events of the parallel phase on ``threads`` threads taking the ``todo`` descents in order,
    each to the first free thread (the count `Tally.critical_events` adds up)."""
    for t in range(threads):
        loads[t] = 0
    for k in range(todo):
        first = 0
        for t in range(1, threads):
            if loads[t] < loads[first]:
                first = t
        loads[first] += slots.events[slots.todo[k] % len(slots.particle)]
    return loads.max()


@njit(cache=True, parallel=True)
def _parallel_phase(particles, dropping, pile, pile_top, rules, rng, stop_flag, speculation):
    """The parallel phase of a round: `_speculate` on each thread of the `Speculation`."""
    # numba's parallel loops take arrays and numbers only: the threads find the rest in a list
    shared = List()
    shared.append((particles, dropping, pile, rules, rng, stop_flag, speculation))
    for t in prange(len(speculation.workers.states)):
        inputs = shared[0]
        _speculate(inputs[0], t, inputs[1], inputs[2], pile_top, inputs[3], inputs[4], inputs[5], inputs[6])


@njit(cache=True, nogil=True)
def settle_speculatively(particles, first, last, dropping, pile, rules, rng, stop_flag, out, speculation):
    """`sdbd.descent.batch.settle_many` (the same arguments, results and returns) in rounds of
    speculative descents on the threads of the `Speculation` (see the module docstring)."""
    workers, slots, tally = speculation
    redrop, reach, clearance = dropping
    grid = pile.grid
    threads = len(workers.states)
    window = len(slots.particle)
    room = slots.read_column.shape[1]
    largest = 1
    for i in range(first, last):
        largest = max(largest, particles.sphere_starts[i + 1] - particles.sphere_starts[i])
    positions = np.empty((largest, 3))
    loads = np.zeros(threads, np.int64)
    for s in range(window):
        slots.particle[s] = -1  # results of an earlier call are of other particles
    i = first
    while i < last:
        if layer_of(pile.top[0] + clearance + 2.0 * reach + grid.rmax, grid) >= pile.head.shape[2]:
            return i, GROW
        end = min(i + window, last)
        todo = 0
        for j in range(i, end):
            s = j % window
            if slots.particle[s] != j:
                slots.particle[s] = j
                slots.pile_count[s] = pile.size[0]
                slots.dropped_from[s] = pile.top[0]
                slots.todo[todo] = j
                todo += 1
        for k in range(todo, window):
            slots.todo[k] = -1
        slots.claimed[0] = 0
        _parallel_phase(particles, dropping, pile, pile.top[0], rules, rng, stop_flag, speculation)
        tally.rounds[0] += 1
        tally.speculated[0] += todo
        for k in range(todo):
            tally.speculated_events[0] += slots.events[slots.todo[k] % window]
        tally.critical_events[0] += _phase_length(slots, todo, threads, loads)
        j = i
        while j < end:
            s = j % window
            if slots.status[s] == STOPPED:
                return j, STOP
            if slots.dropped_from[s] != pile.top[0]:  # a predecessor rose above it: new start heights
                tally.top_changes[0] += 1
                for k in range(j, end):
                    slots.particle[k % window] = -1
                tally.discarded[0] += end - j
                break
            if slots.draws[s] == 0 and slots.read_count[s] <= room and _unchanged(slots, s, pile):
                if redrop and (slots.status[s] == COLLAPSED or slots.status[s] == STALLED):
                    return j, REDROP
                body = body_of(particles, j, slots.rotation[s], slots.centre[s])
                place(particles, j, body, pile, positions[: len(body.radii)])
                record(out, j, slots.events[s], slots.status[s], slots.contacts[s], slots.centre[s], slots.rotation[s])
                tally.committed[0] += 1
            elif j > i and slots.draws[s] == 0 and slots.read_count[s] <= room:
                tally.conflicts[0] += 1  # descends again next round, on the pile as it then is
                slots.particle[s] = -1
                break
            else:  # descend again now, with every predecessor committed: the serial descent
                tally.serial[0] += 1
                after, reason = settle_many(particles, j, j + 1, dropping, pile, rules, rng, stop_flag, out)
                if reason == DONE or reason == DREW:
                    tally.serial_events[0] += out.events[j]
                slots.particle[s] = -1
                if reason != DONE:
                    return after, reason
            j += 1
        i = j
    return last, DONE
