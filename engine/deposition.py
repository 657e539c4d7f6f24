"""The deposition: particles drawn from the source, settled one at a time, added to the pile.

`Deposition` is the engine's public face for scripts and the app::

    run = Deposition(Config(shape=Shape.spiky(3), count=1000, dphi=0.01, seed=1))
    for particle in run:              # or run.step(), run.run(k)
        print(particle.index, particle.events, particle.status_name)
    packing = run.packing()           # spheres so far, as a Packing

All particles are drawn before the first is deposited (the reference does so; degeneracy nudges
and redrops then draw from the same stream); they are kept as one stream state per block and
redrawn when needed (`sdbd.source.DrawnParticles`). What a run keeps per particle is its spheres
in the pile and its outcome in arrays (`Deposition.outcomes`). A run can be stopped after any particle and
continued; `trace_next` re-simulates the next particle with every event recorded, without
changing the run.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from .config import DPHI_MIN, MAX_LENGTH, MIN_RADIUS, TOLERANCES, Cell, Tolerances, check_memory
from .descent.batch import GROW, REDROP, STOP, Dropping, Outcomes, Particles, settle_many
from .descent.settle import settle, start_height, wrapped_positions
from .descent.state import COLLAPSED, STALLED, STATE, STATUS_NAMES, STOPPED, TRACE_EVENT, make_rules
from .errors import ConfigError
from .mixture import SizeDistribution, Species, check_species
from .packing import Packing
from .pile import Pile
from .random_stream import RandomStream
from .shapes import Shape
from .source import DrawnParticles, Particle, ParticleSource
from .trace import Trace

#: Height above the pile's top at which the lowest sphere of a new particle starts falling.
DROP_CLEARANCE = 10.0
#: Redrops of one particle after which it is left where its last descent stopped (a particle that
#: collapses or stalls wherever it lands must not loop forever).
REDROP_LIMIT = 1000


@dataclass(frozen=True)
class Config:
    """A deposition, validated; names as on the original's command line.

    Parameters
    ----------
    shape : Shape
        The particle template (``Shape.sphere()``, ``Shape.spiky(n)``, ``Shape.cube(n)``, custom).
    count : int
        Number of particles to deposit (all are drawn up front).
    dphi : float
        The Δφ step in radians, in [`sdbd.config.DPHI_MIN`, π/2) (the lower bound keeps the
        events of a roll within the slow-progress window).
    seed : int
        Seed of the random stream.
    redrop : bool
        Redrop a collapsed particle (True) or freeze it where it stopped.
    cell : Cell
        The periodic cell (default: the original's 3000 x 3000).
    rng : str
        ``"reference"`` (the original's stream) or ``"numpy"``.
    boundary : (M, 3) and (M,) arrays, optional
        Fixed spheres placed before deposition (a rough floor, walls).
    drop_position : callable, optional
        ``(stream, (Lx, Ly)) -> (x, y)`` replacing the uniform drop position.
    size : SizeDistribution, optional
        Scale factor of each particle of ``shape`` (polydispersity).
    species : tuple of Species, optional
        A mixture (shapes, number fractions, size distributions); replaces ``shape`` and ``size``.
        The draw order of species and sizes is in `sdbd.mixture`.
    """

    shape: Shape = field(default_factory=lambda: Shape.spiky(3))
    count: int = 1000
    dphi: float = 0.01
    seed: int = 1
    redrop: bool = True
    cell: Cell = field(default_factory=Cell)
    rng: str = "reference"
    boundary: tuple[np.ndarray, np.ndarray] | None = None
    drop_position: Callable | None = None
    tolerances: Tolerances = TOLERANCES
    size: SizeDistribution | None = None
    species: tuple[Species, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.shape, Shape):
            raise ConfigError("shape", self.shape, "a Shape (sphere, spiky, cube or custom)")
        if self.size is not None and not isinstance(self.size, SizeDistribution):
            raise ConfigError("size", self.size, "a SizeDistribution")
        object.__setattr__(self, "species", tuple(self.species))
        if self.species:
            if self.size is not None:
                raise ConfigError("size", self.size.describe(), "a size per species (size=...) in a mixture")
            check_species(self.species)
        if not _is_int(self.count) or self.count < 1:
            raise ConfigError("count", self.count, "a whole number >= 1 is allowed")
        if not (_is_real(self.dphi) and DPHI_MIN <= self.dphi < math.pi / 2):
            raise ConfigError(
                "dphi", self.dphi,
                f"a number in [{DPHI_MIN:.3g}, pi/2) radians is allowed (below pi/1e6 a roll "
                "outlasts the slow-progress window of 1e6 events)",
            )
        if not _is_int(self.seed) or not 0 <= self.seed < 2**32:
            raise ConfigError("seed", self.seed, "a whole number in [0, 2**32) is allowed")
        if self.redrop not in (0, 1):
            raise ConfigError("redrop", self.redrop, "0 (freeze) or 1 (redrop) is allowed")
        if self.rng not in ("reference", "numpy"):
            raise ConfigError("rng", self.rng, "'reference' or 'numpy' is allowed")
        if self.boundary is not None:
            _check_boundary(self.boundary, self.rmax)
        fixed = 0 if self.boundary is None else np.asarray(self.boundary[1]).size
        shapes = [self.shape] if self.mixture is None else [s.shape for s in self.mixture]
        check_memory(self.count, max(len(s.radii) for s in shapes), self.cell.box, self.rmax, fixed)
        needed = 2.0 * (2.0 * self.extent + 3.0 * self.rmax)
        side = min(self.cell.lx, self.cell.ly)
        if side <= needed:
            raise ConfigError(
                "cell",
                f"{self.cell.lx:g} x {self.cell.ly:g}",
                f"a cell wider than {needed:g} for this particle (periodic images need twice "
                f"(2 x extent {self.extent:g} + 3 x search margin {self.rmax:g}))",
            )

    @property
    def mixture(self) -> tuple[Species, ...] | None:
        """The species drawn per particle, or None for one shape at its own size (the original's
        draws only)."""
        if self.species:
            return self.species
        if self.size is not None:
            return (Species(self.shape, 1.0, self.size),)
        return None

    @property
    def extent(self) -> float:
        """Largest distance of a sphere surface from its particle's centre of mass, over all
        species and sizes."""
        if self.mixture is None:
            return self.shape.extent
        return max(s.shape.extent * s.largest_factor for s in self.mixture)

    @property
    def rmax(self) -> float:
        """Search margin: the largest radius of any fixed sphere (derived from the data)."""
        radius = self.shape.max_radius
        if self.mixture is not None:
            radius = max(s.shape.max_radius * s.largest_factor for s in self.mixture)
        if self.boundary is not None and len(self.boundary[1]):
            radius = max(radius, float(np.max(self.boundary[1])))
        return radius


def _is_single_sphere(shape: Shape) -> bool:
    """Whether particles of ``shape`` are single spheres (no collapse detection, spec §6.1)."""
    return len(shape.radii) == 1 and shape.name == "sphere"


def _is_int(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _is_real(value) -> bool:
    return isinstance(value, (int, float, np.floating)) and not isinstance(value, bool) and math.isfinite(value)


def _check_boundary(boundary, rmax) -> None:
    centres = np.asarray(boundary[0], dtype=np.float64).reshape(-1, 3)
    radii = np.asarray(boundary[1], dtype=np.float64).reshape(-1)
    if len(centres) != len(radii):
        raise ConfigError("boundary", f"{len(centres)} centres, {len(radii)} radii", "equal counts")
    if not (np.all(np.isfinite(centres)) and np.all(np.isfinite(radii)) and np.all(radii > 0)):
        raise ConfigError("boundary", "non-finite or non-positive values", "finite centres, radii > 0")
    if np.any(radii < MIN_RADIUS) or np.any(radii > MAX_LENGTH) or np.any(np.abs(centres) > MAX_LENGTH):
        raise ConfigError("boundary", "a sphere out of range",
                          f"radii in [{MIN_RADIUS:g}, {MAX_LENGTH:g}], coordinates up to {MAX_LENGTH:g}")
    if np.any(centres[:, 2] < radii - TOLERANCES.overlap):
        raise ConfigError("boundary", "a sphere below the floor", "every sphere with z >= R")
    # overlap audit of the boundary itself, with the analysis' bounded pair search (no periodic
    # images here: the box is made wide enough that none can be nearer)
    span = np.ptp(centres[:, :2], axis=0) + 4.0 * float(radii.max()) + 1.0
    packing = Packing(centres - centres.min(axis=0) * [1, 1, 0], radii, np.full(len(radii), -1),
                      (float(2 * span[0]), float(2 * span[1])))
    from .analysis import _near_pairs  # only for a boundary: the analysis module takes a while to import

    near = _near_pairs(packing, -TOLERANCES.overlap)
    if near.close:
        where = f"spheres {near.i[0]} and {near.j[0]}" if len(near.i) else f"{near.close} pairs of spheres"
        raise ConfigError("boundary", f"{where} overlap", "non-overlapping fixed spheres")


@dataclass(frozen=True)
class Settled:
    """One settled particle: where it ended and how it got there."""

    index: int
    centres: np.ndarray  # (K, 3), x and y wrapped into the cell sphere by sphere
    radii: np.ndarray  # (K,)
    centre_of_mass: np.ndarray  # (3,), in the cell
    rotation: np.ndarray  # (3, 3) final orientation (columns: body axes in the world)
    events: int  # settle-loop iterations, all drops of this particle included
    status: int  # see sdbd.descent.state
    contacts: int
    redrops: int
    species: int = 0  # index into the configuration's species (0 without a mixture)

    @property
    def status_name(self) -> str:
        return STATUS_NAMES[self.status]


@dataclass(frozen=True)
class ParticleOutcomes:
    """How each settled particle ended, one entry per particle (read-only views of the run's own
    arrays). Particles this engine did not settle itself (restored from a checkpoint, or put
    with `Deposition.place_next`) have -1 everywhere.

    Attributes
    ----------
    events : (P,) int64, settle-loop iterations, all drops included.
    status : (P,) int8, the final status (`sdbd.descent.state.STATUS_NAMES`).
    contacts : (P,) int8, contacts at the end.
    redrops : (P,) int32, redrops after collapses.
    """

    events: np.ndarray
    status: np.ndarray
    contacts: np.ndarray
    redrops: np.ndarray


class SettledParticles(Sequence):
    """The particles one `Deposition.run` call settled, as `Settled` objects made when asked
    for: their spheres come from the pile, their outcomes from the run's arrays, and only their
    final poses are kept here (a run of millions of particles makes no millions of objects)."""

    def __init__(self, run: "Deposition", start: int, centres_of_mass: np.ndarray, rotations: np.ndarray) -> None:
        self._run = run
        self._start = start
        self._centres_of_mass = centres_of_mass
        self._rotations = rotations

    def __len__(self) -> int:
        return len(self._rotations)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        k = int(i) + len(self) if int(i) < 0 else int(i)
        if not 0 <= k < len(self):
            raise IndexError(f"settled particle {i} of {len(self)}")
        run, index = self._run, self._start + k
        spheres = run._spheres_of(index)
        return Settled(
            index=index,
            centres=run.pile.centres[spheres].copy(),
            radii=run.pile.radii[spheres].copy(),
            centre_of_mass=self._centres_of_mass[k].copy(),
            rotation=self._rotations[k].copy(),
            events=int(run._events[index]),
            status=int(run._status[index]),
            contacts=int(run._contacts[index]),
            redrops=int(run._redrops[index]),
            species=int(run.species[index]),
        )


class RunStopped(Exception):
    """`Deposition.request_stop` was called while a particle descended: it was not placed (the
    stream is as before it), so the run holds whole particles and can go on."""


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
        if config.boundary is not None and len(config.boundary[1]):
            self.pile.add(config.boundary[0], config.boundary[1], particle=-1)
        self._first_sphere = self.pile.count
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
            block = self.particles.block_of(self.settled)
            if self._batch_out is None:
                size = min(self.particles.block_size, self.config.count)
                self._batch_out = (
                    np.empty(size, np.int64), np.empty(size, np.int64), np.empty(size, np.int64),
                    np.empty((size, 3)), np.empty((size, 3, 3)),
                )
            out_events, out_status, out_contacts, out_centre, out_rotation = self._batch_out
            pile_size = np.array([self.pile.count, self.pile.top], dtype=np.float64)
            first, base = self.settled, self.pile.count
            pile = self.pile.kernel_arrays()
            local, reason = settle_many(
                Particles(block.offsets, block.radii, block.sphere_starts, block.rotations, block.centres,
                          self._species_single[block.species]),
                first - block.start, min(stop, block.stop) - block.start,
                Dropping(bool(self.config.redrop), float(self.config.extent), float(DROP_CLEARANCE)),
                pile, pile_size, self.rules, self.stream.state, self.stop_flag, Outcomes(*self._batch_out),
            )
            self.pile.count = int(pile_size[0])
            self.pile.top = float(pile_size[1])
            pile.particle[base : self.pile.count] += block.start  # the kernel numbers them within the block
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
            if reason == GROW:
                self.pile.reserve_height(self.pile.top + DROP_CLEARANCE + 3 * (self.config.extent + self.config.rmax))
            elif reason == REDROP:
                if not self._step_kept(start, centres_of_mass, rotations):
                    break
            elif reason == STOP:
                break
        done = self.settled - start
        return SettledParticles(self, start, centres_of_mass[:done], rotations[:done])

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

    def _mark_stream(self) -> None:
        if not np.array_equal(self._stream_marks[-1][1], self.stream.state):
            self._stream_marks.append((self.settled, self.stream.get_state()))

    def _spheres_of(self, index: int) -> slice:
        """Where the spheres of particle ``index`` are in the pile (boundary first, then each
        particle's in order: K each for one shape, counted for a mixture)."""
        if self._sphere_starts is None:
            first = self._first_sphere + index * self._spheres
            return slice(first, first + self._spheres)
        return slice(int(self._sphere_starts[index]), int(self._sphere_starts[index + 1]))

    def step(self) -> Settled:
        """Settle the next particle and add it to the pile (`RunStopped` after `request_stop`)."""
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
        self.pile.add(centres, radii, particle=self.settled)
        self.settled += 1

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
        return ParticleSource(config.shape, config.cell.box, stream, config.drop_position, config.mixture)

    def _settle(self, particle: Particle, index: int, trace_rows: int, stop_flag: np.ndarray):
        """Settle ``particle`` (redropped as needed) without adding it: ``(Settled, Trace or
        None)``, or ``(None, None)`` when ``stop_flag`` was raised."""
        redrops = 0
        events = 0
        states = np.zeros(1, dtype=STATE)
        while True:
            rotation = particle.rotation.copy()
            centre = particle.centre.copy()
            centre[2] = start_height(particle.offsets, particle.radii, rotation, centre, self.pile.top, DROP_CLEARANCE)
            start_rotation, start_centre = rotation.copy(), centre.copy()
            trace_events = np.zeros(trace_rows, dtype=TRACE_EVENT)
            single = bool(self._species_single[self.species[index]])
            count = settle(
                particle.offsets, particle.radii, rotation, centre, single, self.pile.kernel_arrays(),
                self.rules, self.stream.state, states, trace_events, stop_flag,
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
        wrapped_positions(particle.offsets, rotation, centre, self.pile.grid, world)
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
