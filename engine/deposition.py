"""The deposition: particles drawn from the source, settled one at a time, added to the pile.

`Deposition` is the engine's public face for scripts and the app::

    from sdbd.shape_library import spiky

    run = Deposition(Config(shape=spiky(3), count=1000, dphi=0.01, seed=1))
    for particle in run:              # or run.step(), run.run(k)
        print(particle.index, particle.events, particle.status_name)
    packing = run.packing()           # spheres so far, as a Packing

All particles are drawn before the first is deposited (the reference does so; degeneracy nudges
and redrops then draw from the same stream); they are kept as one stream state per block and
redrawn when needed (`sdbd.source.DrawnParticles`). What a run keeps per particle is its spheres
in the pile and its outcome in arrays (`Deposition.outcomes`). A run can be stopped after any particle and
continued; `trace_next` re-simulates the next particle with every event recorded, without
changing the run. What a run gives back (`Settled`, `SettledParticles`, `ParticleOutcomes`) and
`RunStopped` are in `sdbd.results`.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterator

import numpy as np

from .config import Config
from .descent.batch import GROW, REDROP, STOP, Dropping, Outcomes, Particles, settle_many
from .descent.settle import settle, start_height, wrapped_positions
from .descent.speculative import Speculation, make_speculation, numba_threads, settle_speculatively, usable_threads
from .descent.state import COLLAPSED, STALLED, STATE, STOPPED, TRACE_EVENT, Body, make_rules
from .errors import ConfigError
from .packing import Packing
from .pile import Pile
from .random_stream import RandomStream
from .results import ParticleOutcomes, RunStopped, Settled, SettledParticles
from .shapes import Shape
from .source import DrawnParticles, Particle, ParticleSource
from .trace import Trace
from . import surroundings

#: Height above the pile's top at which the lowest sphere of a new particle starts falling.
DROP_CLEARANCE = 10.0
#: Particles per thread in a round of the speculative kernel (`sdbd.descent.speculative`).
WINDOW_PER_THREAD = 8


class ContainerOverflow(RuntimeError):
    """The pile came so near the top of its container's walls that a particle could leave it:
    the run stops with the particles settled so far (give the container a larger ``height``)."""


#: Redrops of one particle after which it is left where its last descent stopped (a particle that
#: collapses or stalls wherever it lands must not loop forever).
REDROP_LIMIT = 1000


def _is_single_sphere(shape: Shape) -> bool:
    """Whether particles of ``shape`` are single spheres (no collapse detection, spec §6.1)."""
    return len(shape.radii) == 1 and shape.name == "sphere"


class Deposition:
    """A deposition run: the pile, the random stream and the particles still to come.

    Memory per particle: its spheres in the pile (`sdbd.pile`), its outcome (`outcomes`), and a
    share of one saved stream state per block of particles (`sdbd.source.DrawnParticles`).
    """

    def __init__(self, config: Config) -> None:
        self.config = config
        self.rules = make_rules(config.tolerances, config.dphi)
        self.stop_flag = np.zeros(1, np.int64)  # non-zero: the kernels return within ~1000 events
        self.pile = Pile(config.cell.box, config.rmax)
        self.fixed_counts: dict[str, int] = {}  # spheres of the walls, the floor, the boundary file
        if config.surroundings is not None:
            centres, radii, self.fixed_counts = surroundings.build(config.surroundings, config.cell.box, config.seed, config.boundary)
            self.pile.add(centres, radii, particle=-1)
        elif config.boundary is not None and len(config.boundary[1]):
            self.pile.add(config.boundary[0], config.boundary[1], particle=-1)
            self.fixed_counts = {"boundary": self.pile.count}
        self._first_sphere = self.pile.count
        # a container's walls must stay above every particle: the highest particle sphere top
        walls = None if config.surroundings is None else config.surroundings.walls
        self._wall_top = None if walls is None else walls.top
        self._particle_top = 0.0
        self.stream = RandomStream(config.seed, config.rng)
        self.source = self._source(self.stream)
        self.particles = DrawnParticles(self.source, config.count)
        self.species = self.particles.species
        # where each particle's spheres start in the pile: K each for one shape, counted for a
        # mixture (whose particles differ in sphere count)
        self._spheres = len(config.shape.radii)
        self._sphere_starts = None
        if not self.particles.uniform:
            self._sphere_starts = self._first_sphere + np.concatenate(
                ([0], np.cumsum(self.particles.sphere_counts, dtype=np.int64)))
        # the whole pile at once (Config checked it fits): pages are taken only as spheres are added
        self.pile.reserve(self._first_sphere + int(self.particles.sphere_counts.sum(dtype=np.int64)))
        shapes = [config.shape] if config.mixture is None else [s.shape for s in config.mixture]
        self._species_single = np.array([_is_single_sphere(s) for s in shapes], dtype=np.bool_)
        self._events = np.full(config.count, -1, dtype=np.int64)
        self._status = np.full(config.count, -1, dtype=np.int8)
        self._contacts = np.full(config.count, -1, dtype=np.int8)
        self._redrops = np.full(config.count, -1, dtype=np.int32)
        self._batch_out = None  # the batch kernel's outputs for one block, made on first use
        self.speculation = None  # the speculative kernel's scratch and counts, made on first use
        # stream state before particle i = that of the last mark at or before i (it changes only
        # when a descent draws: degenerate nudges, redrops)
        self._stream_marks: list[tuple[int, np.ndarray]] = [(0, self.stream.get_state())]
        self.settled = 0
        self.total_events = 0
        self.redrops = 0

    @property
    def done(self) -> bool:
        return self.settled >= self.config.count

    def request_stop(self) -> None:
        """Make the running kernel call return within ~1000 events (safe from any thread or a
        signal handler: one array write): `run` returns the particles settled so far, the one in
        flight is not placed, so the run can be written out and continued identically. Nothing
        more settles until ``stop_flag[0]`` is 0 again."""
        self.stop_flag[0] = 1

    @property
    def stop_requested(self) -> bool:
        return bool(self.stop_flag[0])

    def __iter__(self) -> Iterator[Settled]:
        while not self.done:
            yield self.step()

    def outcomes(self) -> ParticleOutcomes:
        """Events, status, contacts and redrops of every particle settled so far, as arrays."""
        views = []
        for array in (self._events, self._status, self._contacts, self._redrops):
            view = array[: self.settled]
            view.setflags(write=False)
            views.append(view)
        return ParticleOutcomes(*views)

    def run(self, count: int | None = None) -> SettledParticles:
        """Settle the next ``count`` particles (all remaining by default), many per kernel call;
        the same result as as many `step` calls. After `request_stop` it returns early with the
        particles settled so far. The result holds the final pose of each of its particles (96
        bytes each): run a very long deposition in chunks."""
        stop = self.config.count if count is None else min(self.config.count, self.settled + count)
        start = self.settled
        centres_of_mass = np.empty((stop - start, 3))
        rotations = np.empty((stop - start, 3, 3))
        while self.settled < stop and not self.stop_requested:
            self._mark_stream()
            call_stop = min(stop, self.settled + self._safe_particles())
            block = self.particles.block_of(self.settled)
            if self._batch_out is None:
                size = min(self.particles.block_size, self.config.count)
                self._batch_out = (
                    np.empty(size, np.int64), np.empty(size, np.int64), np.empty(size, np.int64),
                    np.empty((size, 3)), np.empty((size, 3, 3)),
                )
            out_events, out_status, out_contacts, out_centre, out_rotation = self._batch_out
            first, base = self.settled, self.pile.count
            arguments = (
                Particles(block.offsets, block.radii, block.sphere_starts, block.rotations, block.centres,
                          self._species_single[block.species], block.start),
                first - block.start, min(call_stop, block.stop) - block.start,
                Dropping(bool(self.config.redrop), float(self.config.extent), float(DROP_CLEARANCE)),
                self.pile.kernel_arrays(), self.rules, self.stream.state, self.stop_flag, Outcomes(*self._batch_out),
            )
            threads = usable_threads(self.config.thread_count)
            if threads == 1:
                local, reason = settle_many(*arguments)
            else:
                with numba_threads(threads):
                    local, reason = settle_speculatively(*arguments, self._speculation(threads))
            upto = block.start + local
            mine = slice(first - block.start, local)
            self._events[first:upto] = out_events[mine]
            self._status[first:upto] = out_status[mine]
            self._contacts[first:upto] = out_contacts[mine]
            self._redrops[first:upto] = 0
            centres_of_mass[first - start : upto - start] = out_centre[mine]
            rotations[first - start : upto - start] = out_rotation[mine]
            self.total_events += int(out_events[mine].sum())
            self.settled = upto
            self._note_top(base)
            if reason == GROW:
                self.pile.reserve_height(self.pile.top + DROP_CLEARANCE + 3 * (self.config.extent + self.config.rmax))
            elif reason == REDROP:
                if not self._step_kept(start, centres_of_mass, rotations):
                    break
            elif reason == STOP:
                break
        done = self.settled - start
        return SettledParticles(self, start, centres_of_mass[:done], rotations[:done])

    def _speculation(self, threads: int) -> Speculation:
        """The speculative kernel's scratch for ``threads`` threads, made once: a window of
        `WINDOW_PER_THREAD` particles a thread, room in the read logs for the columns a descent
        may touch (its particle's footprint and a few more rolling)."""
        if self.speculation is None or len(self.speculation.workers.states) != threads:
            grid = self.pile.grid
            span = 2.0 * (self.config.extent + self.config.rmax)
            footprint = (span / grid.cell_x + 3.0) * (span / grid.cell_y + 3.0)
            columns = grid.cells_x * grid.cells_y
            self.speculation = make_speculation(
                threads, WINDOW_PER_THREAD * threads, int(self.particles.sphere_counts.max()), columns,
                int(min(columns, 4.0 * footprint + 64)),
            )
        return self.speculation

    def _step_kept(self, start: int, centres_of_mass: np.ndarray, rotations: np.ndarray) -> bool:
        """`step`, with the particle's final pose kept in the arrays of the `run` call that began
        at particle ``start``; False when `request_stop` stopped it."""
        try:
            settled = self.step()
        except RunStopped:
            return False
        centres_of_mass[settled.index - start] = settled.centre_of_mass
        rotations[settled.index - start] = settled.rotation
        return True

    def _safe_particles(self) -> int:
        """How many particles may settle before the walls' top is looked at again: each raises
        the top of the pile by at most twice the extent, and a particle starts falling at most
        `DROP_CLEARANCE` plus three extents above it. `ContainerOverflow` when none may."""
        if self._wall_top is None:
            return self.config.count
        extent = self.config.extent
        room = self._wall_top - (self._particle_top + DROP_CLEARANCE + 3 * extent)
        if room <= 0:
            raise ContainerOverflow(
                f"container: after {self.settled} particles the pile reaches z = {self._particle_top:.6g}, too near "
                f"the top of its walls ({self._wall_top:.6g}) for the next particle to stay inside; give the "
                f"container a larger height (height=...)"
            )
        return max(1, int(room // (2 * extent)))

    def _note_top(self, first: int) -> None:
        """Take the particle spheres from ``first`` on into the pile's particle top."""
        if self._wall_top is not None and self.pile.count > first:
            tops = self.pile.centres[first:, 2] + self.pile.radii[first:]
            self._particle_top = max(self._particle_top, float(tops.max()))

    def _mark_stream(self) -> None:
        if not np.array_equal(self._stream_marks[-1][1], self.stream.state):
            self._stream_marks.append((self.settled, self.stream.get_state()))

    def spheres_of(self, index: int) -> slice:
        """Where the spheres of particle ``index`` are in the pile (boundary first, then each
        particle's in order: K each for one shape, counted for a mixture)."""
        if self._sphere_starts is None:
            first = self._first_sphere + index * self._spheres
            return slice(first, first + self._spheres)
        return slice(int(self._sphere_starts[index]), int(self._sphere_starts[index + 1]))

    def step(self) -> Settled:
        """Settle the next particle and add it to the pile (`RunStopped` after `request_stop`;
        `ContainerOverflow` when the pile is too near the top of its container's walls)."""
        self._safe_particles()
        self._mark_stream()
        settled = self.simulate_next()
        self.place_next(settled.centres)
        self._events[settled.index] = settled.events
        self._status[settled.index] = settled.status
        self._contacts[settled.index] = settled.contacts
        self._redrops[settled.index] = settled.redrops
        self.total_events += settled.events
        self.redrops += settled.redrops
        return settled

    def simulate_next(self) -> Settled:
        """Settle the next particle on the pile without adding it (the stream moves on);
        `RunStopped`, with the stream as before, after `request_stop`."""
        if self.done:
            raise IndexError(f"all {self.config.count} particles are deposited")
        before = self.stream.get_state()
        settled, _ = self._settle(self.particles[self.settled], self.settled, 0, self.stop_flag)
        if settled is None:
            self.stream.set_state(before)
            raise RunStopped(f"stopped before particle {self.settled} settled")
        return settled

    def place_next(self, centres: np.ndarray, radii: np.ndarray | None = None) -> None:
        """Add the next particle with its spheres at ``centres`` (K, 3) (and ``radii``, default
        its own), e.g. where another program put it, instead of where this engine would."""
        if self.done:
            raise IndexError(f"all {self.config.count} particles are deposited")
        own = self.particles[self.settled].radii
        radii = own if radii is None else np.asarray(radii, dtype=np.float64).reshape(-1)
        centres = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
        if len(centres) != len(own) or len(radii) != len(own):
            raise ConfigError(
                "spheres", f"{len(centres)} centres, {len(radii)} radii", f"{len(own)} of each (the particle's)"
            )
        first = self.pile.count
        self.pile.add(centres, radii, particle=self.settled)
        self.settled += 1
        self._note_top(first)

    def restore(self, packing: Packing, stream_state: np.ndarray, events: int, redrops: int) -> None:
        """Continue a run from its saved pile and stream (a checkpoint): the particles of
        ``packing`` are taken as settled, in order."""
        first = self._first_sphere  # the boundary's spheres come first, as in this pile
        deposited = slice(first, None)
        counts = self.particles.sphere_counts[: packing.n_particles]
        if self.settled or not (
            packing.n_particles <= self.config.count
            and np.all(packing.particle[:first] == -1)
            and np.array_equal(packing.particle[deposited], np.repeat(np.arange(packing.n_particles), counts))
        ):
            raise ConfigError("checkpoint", "its particles", "the particles of this configuration")
        # all at once (views, no copies): the same arrays and grid as placing them one by one
        self.pile.add(packing.centres[deposited], packing.radii[deposited], packing.particle[deposited])
        self._note_top(first)
        self.settled = packing.n_particles
        self.stream.set_state(stream_state)
        if not np.array_equal(self._stream_marks[-1][1], self.stream.state):
            self._stream_marks.append((self.settled, self.stream.get_state()))
        self.total_events = events
        self.redrops = redrops

    def trace_next(self, max_events: int = 200_000) -> Trace:
        """Re-simulate the next particle with every event recorded; the run does not change."""
        if self.done:
            raise IndexError(f"all {self.config.count} particles are deposited")
        saved = self.stream.get_state()
        try:
            settled, trace = self._settle(self.particles[self.settled], self.settled, max_events, np.zeros(1, np.int64))
        finally:
            self.stream.set_state(saved)
        return trace

    def trace_particle(self, index: int, max_events: int = 200_000) -> Trace:
        """Re-simulate particle ``index`` (< particles settled) on the pile as it was when it
        fell, with every event recorded: the same result as its original descent."""
        if not 0 <= index < self.settled:
            raise ConfigError("particle", index, f"an index of a settled particle, 0..{self.settled - 1}")
        earlier = self.pile.particle < index
        replay = Deposition.__new__(Deposition)
        replay.__dict__.update(self.__dict__)
        replay.pile = Pile(self.config.cell.box, self.config.rmax)
        replay.pile.add(self.pile.centres[earlier], self.pile.radii[earlier], self.pile.particle[earlier])
        replay.stream = self.stream.copy()
        mark = bisect.bisect_right([i for i, _ in self._stream_marks], index) - 1
        replay.stream.set_state(self._stream_marks[mark][1])
        replay.source = replay._source(replay.stream)
        _, trace = replay._settle(self.particles[index], index, max_events, np.zeros(1, np.int64))
        return trace

    def packing(self) -> Packing:
        return self.pile.packing()

    # -- internals --
    def _source(self, stream: RandomStream) -> ParticleSource:
        config = self.config
        return ParticleSource(config.shape, config.cell.box, stream, config.drop_position, config.mixture, config.drop_region)

    def _settle(self, particle: Particle, index: int, trace_rows: int, stop_flag: np.ndarray):
        """Settle ``particle`` (redropped as needed) without adding it: ``(Settled, Trace or
        None)``, or ``(None, None)`` when ``stop_flag`` was raised."""
        redrops = 0
        events = 0
        states = np.zeros(1, dtype=STATE)
        while True:
            rotation = particle.rotation.copy()
            centre = particle.centre.copy()
            body = Body(particle.offsets, particle.radii, rotation, centre)
            centre[2] = start_height(body, self.pile.top, DROP_CLEARANCE)
            start_rotation, start_centre = rotation.copy(), centre.copy()
            trace_events = np.zeros(trace_rows, dtype=TRACE_EVENT)
            single = bool(self._species_single[self.species[index]])
            count = settle(
                body, self.pile.kernel_arrays(), self.rules, self.stream.state, single, states,
                trace_events, stop_flag,
            )
            events += count
            status = int(states[0]["status"])
            if status == STOPPED:
                return None, None
            if not (status in (COLLAPSED, STALLED) and self.config.redrop) or redrops == REDROP_LIMIT:
                break
            redrops += 1
            particle = self.source.redrop(self.particles[index])
        world = np.empty((len(particle.radii), 3))
        wrapped_positions(body, self.pile.grid, world)
        settled = Settled(
            index=index,
            centres=world,
            radii=particle.radii.copy(),
            centre_of_mass=centre,
            rotation=rotation,
            events=events,
            status=status,
            contacts=int(states[0]["contacts"]),
            redrops=redrops,
            species=particle.species,
        )
        trace = None
        if trace_rows:
            trace = Trace(particle, start_rotation, start_centre, trace_events[: min(count, trace_rows)], count, settled)
        return settled, trace
