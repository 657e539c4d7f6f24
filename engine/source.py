"""Drop positions, random orientations and the particle source (spec §9.2, §9.3, §7.4).

The reference generates all N particles before depositing any, from one stream, per particle in
the order: shape perturbations, drop position x then y, orientation. `ParticleSource` makes the
same draws in the same order, so with `RandomStream(seed)` it yields the reference's particles;
redrops (after a collapse) draw from the same stream later, during the deposition. Mixtures and
size distributions (`sdbd.mixture`) draw the species and the size factor first, and only when
they are used.

`DrawnParticles` makes all N draws up front too, but keeps only the stream state at the start of
each block of particles and redraws a block when it is needed (the same draws give the same
particles): a few bytes per particle instead of a rotation, a centre and K offsets. The draws of
a block are compiled (`_draw_block`), one shape or a mixture with size distributions alike; a
block stacks its particles' spheres with per-particle starts, since a mixture's particles differ
in sphere count and size.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .drop_region import DropRegion
from .errors import ConfigError
from .geometry import cross, dot, norm, scale, sub, unit
from .jit import helper, njit
from .mixture import Species, SpeciesDraw, draw_species, species_table
from .random_stream import STATE_SIZE, RandomStream, symmetric, uniform
from .shapes import Shape, generate

#: Spheres per block of particles drawn, stored and redrawn together (`DrawnParticles`).
BLOCK_SPHERES = 16384

DropPosition = Callable[[RandomStream, tuple[float, float]], tuple[float, float]]
"""``(stream, (Lx, Ly)) -> (x, y)``: a user source replacing the uniform drop-position draw."""


@helper
def _draw_vector(state: np.ndarray) -> tuple[float, float, float]:
    """Symmetric draws (x, y, z in draw order) until 0.5 <= |a| <= 1."""
    while True:
        a = (symmetric(state), symmetric(state), symmetric(state))  # x, y, z in draw order
        if 0.5 <= norm(a) <= 1.0:
            return a


@njit(cache=True, nogil=True)
def random_rotation(state: np.ndarray) -> np.ndarray:
    """A uniformly distributed rotation drawn from the stream ``state`` (625,), spec §9.3.

    Returns
    -------
    (3, 3) float64 whose columns are e1, e2, e3, so that a body offset r maps to ``R @ r``
    (= r_x e1 + r_y e2 + r_z e3). e1 = unit(a); e2 = unit(b - (b.e1) e1) with b redrawn until
    also |b.e1| >= 0.1; e3 = e1 x e2.
    """
    e1 = unit(_draw_vector(state))
    while True:
        b = _draw_vector(state)
        along = dot(b, e1)
        if abs(along) >= 0.1:
            break
    e2 = unit(sub(b, scale(along, e1)))
    e3 = cross(e1, e2)
    rotation = np.empty((3, 3))
    for i in range(3):  # element by element: numba's array-slice assignment costs seconds to compile
        rotation[i, 0] = e1[i]
        rotation[i, 1] = e2[i]
        rotation[i, 2] = e3[i]
    return rotation


@dataclass(frozen=True, eq=False)
class Particle:
    """One generated particle, a rigid body placed horizontally but not yet at its drop height.

    Attributes
    ----------
    offsets : (K, 3) float64, sphere centres minus the centre of mass, in the generation frame
        (jittered; not rotated).
    radii : (K,) float64.
    rotation : (3, 3) float64, columns e1, e2, e3 (see `random_rotation`).
    centre : (3,) float64, the centre of mass with z = 0 (x, y may lie slightly outside the cell;
        the engine wraps after the first event, as the reference does).
    species : index of the particle's species in a mixture (0 without one).
    World sphere centres: ``centre + (0, 0, z_cm) + offsets @ rotation.T`` (`world`).
    """

    offsets: np.ndarray
    radii: np.ndarray
    rotation: np.ndarray
    centre: np.ndarray
    species: int = 0

    def world(self, z: float) -> np.ndarray:
        """(K, 3) sphere centres with the centre of mass at height ``z``."""
        cm = self.centre + np.array([0.0, 0.0, z])
        return cm + self.offsets @ self.rotation.T


@dataclass(frozen=True, eq=False)
class ParticleBlock:
    """Particles ``start .. start + B - 1`` as drawn, their spheres stacked (the batch kernel's
    input): particle ``start + i`` has the spheres ``sphere_starts[i] .. sphere_starts[i + 1] - 1``
    (K each for one shape; a mixture's or a size distribution's particles differ).

    Attributes
    ----------
    start : index of the first particle.
    offsets : (S, 3) float64, as `Particle.offsets`, particle after particle.
    radii : (S,) float64.
    sphere_starts : (B + 1,) int64.
    rotations : (B, 3, 3) float64.
    centres : (B, 3) float64, as `Particle.centre`.
    species : (B,) int32, as `Particle.species`.
    """

    start: int
    offsets: np.ndarray
    radii: np.ndarray
    sphere_starts: np.ndarray
    rotations: np.ndarray
    centres: np.ndarray
    species: np.ndarray

    @property
    def stop(self) -> int:
        return self.start + len(self.rotations)

    def particle(self, index: int) -> Particle:
        """Particle ``index`` (``start <= index < stop``), viewing the block's arrays."""
        i = index - self.start
        spheres = slice(int(self.sphere_starts[i]), int(self.sphere_starts[i + 1]))
        return Particle(
            self.offsets[spheres], self.radii[spheres], self.rotations[i], self.centres[i], int(self.species[i])
        )


class Templates(NamedTuple):
    """The species' ideal clusters as the compiled draw reads them: species ``s`` has the spheres
    ``starts[s] .. starts[s + 1] - 1`` of ``centres`` (T, 3) and ``radii`` (T,), jittered when
    ``jitter[s]``, by ``jitter_size[s]``."""

    centres: np.ndarray
    radii: np.ndarray
    starts: np.ndarray
    jitter: np.ndarray
    jitter_size: np.ndarray


class Draws(NamedTuple):
    """What the stream gives a block of B particles (`_draw_block`), before their centres of
    mass are known: each particle's species and size factor, its spheres jittered in the template
    frame and not yet scaled (rows ``sphere_starts[i] .. sphere_starts[i + 1] - 1`` of ``centres``
    and ``radii``, which have room for B times the largest template), its drop position (ddx, ddy)
    and its rotation."""

    species: np.ndarray  # (B,) int32
    factor: np.ndarray  # (B,)
    sphere_starts: np.ndarray  # (B + 1,) int64
    centres: np.ndarray  # (room, 3)
    radii: np.ndarray  # (room,)
    drops: np.ndarray  # (B, 2)
    rotations: np.ndarray  # (B, 3, 3)


@njit(cache=True, nogil=True)
def _draw_block(table, templates, lx, ly, state, draws):
    """Draw ``len(draws.rotations)`` particles from ``state`` into the `Draws` ``draws``, in the
    documented order: the species and size factor (`sdbd.mixture.draw_species` on the
    `SpeciesTable` ``table``); when the species' template (`Templates`) is jittered, per sphere
    the shifts z, y, x and the radius (as `sdbd.shapes._jittered`); the drop position (ddx, ddy);
    the rotation."""
    sphere = 0
    for i in range(len(draws.rotations)):
        species, factor = draw_species(table, state)
        draws.species[i] = species
        draws.factor[i] = factor
        draws.sphere_starts[i] = sphere
        jitter = templates.jitter[species]
        eps = templates.jitter_size[species]
        for t in range(templates.starts[species], templates.starts[species + 1]):
            if jitter:
                dz = eps * symmetric(state)
                dy = eps * symmetric(state)
                dx = eps * symmetric(state)
                draws.centres[sphere, 0] = templates.centres[t, 0] + dx
                draws.centres[sphere, 1] = templates.centres[t, 1] + dy
                draws.centres[sphere, 2] = templates.centres[t, 2] + dz
                draws.radii[sphere] = templates.radii[t] - eps * uniform(state)
            else:
                for x in range(3):
                    draws.centres[sphere, x] = templates.centres[t, x]
                draws.radii[sphere] = templates.radii[t]
            sphere += 1
        draws.drops[i, 0] = lx / 2 + lx / 2 * symmetric(state)
        draws.drops[i, 1] = ly / 2 + ly / 2 * symmetric(state)
        rotation = random_rotation(state)
        for a in range(3):  # element by element: numba's array-slice assignment costs seconds to compile
            for b in range(3):
                draws.rotations[i, a, b] = rotation[a, b]
    draws.sphere_starts[len(draws.rotations)] = sphere


class ParticleSource:
    """Makes particles of one shape in a periodic cell ``box = (Lx, Ly)`` from ``stream``.

    ``drop_position``, if given, replaces the uniform draw of (ddx, ddy) = (Lx/2 + Lx/2 s,
    Ly/2 + Ly/2 s) ("changing the source of particles") both at the first drop and at redrops; its
    result must be two finite numbers and is taken modulo the periods. A ``region``
    (`sdbd.drop_region.DropRegion`: a named source, a container's opening) maps the same two draws
    onto itself and puts the centre of mass there. With ``species`` (a mixture,
    or one shape with a size distribution) each particle's species and scale factor are drawn
    first (`sdbd.mixture`), and ``shape`` is not used.
    """

    def __init__(
        self,
        shape: Shape,
        box: tuple[float, float],
        stream: RandomStream,
        drop_position: DropPosition | None = None,
        species: tuple[Species, ...] | None = None,
        region: DropRegion | None = None,
    ) -> None:
        try:
            lx, ly = (float(side) for side in box)
            valid = math.isfinite(lx) and math.isfinite(ly) and lx > 0 and ly > 0
        except (TypeError, ValueError):
            valid = False
        if not valid:
            raise ConfigError("box", box, "two finite periods Lx, Ly > 0")
        if drop_position is not None and not callable(drop_position):
            allowed = "a callable (stream, (Lx, Ly)) -> (x, y)"
            raise ConfigError("drop_position", drop_position, allowed)
        self.shape = shape
        self.box = (lx, ly)
        self.stream = stream
        self.drop_position = drop_position
        self.species = None if species is None else SpeciesDraw(tuple(species))
        # what a block draw reads: one shape is a mixture of one species without a size (the
        # same draws); a centre of mass that no draw moves is computed once per species
        kinds = (Species(shape, 1.0),) if species is None else tuple(species)
        self._shapes = [kind.shape for kind in kinds]
        self._table = species_table(kinds)
        self._templates = Templates(
            np.concatenate([s.centres for s in self._shapes]).astype(np.float64),
            np.concatenate([s.radii for s in self._shapes]).astype(np.float64),
            np.cumsum([0] + [len(s.radii) for s in self._shapes]).astype(np.int64),
            np.array([s.jitter for s in self._shapes], dtype=np.bool_),
            np.array([s.jitter_size for s in self._shapes], dtype=np.float64),
        )
        self._fixed_cm = [
            s.centre_of_mass_of(np.array(s.centres), np.array(s.radii)) if not s.jitter or s.centre_of_mass is not None
            else None
            for s in self._shapes
        ]
        #: spheres of the largest particle
        self.largest = max(len(s.radii) for s in self._shapes)
        self.region = region

    def _drop_xy(self) -> tuple[float, float]:
        """The next drop position (ddx, ddy): x drawn first, then y."""
        lx, ly = self.box
        if self.drop_position is None:
            ddx = lx / 2 + lx / 2 * self.stream.symmetric()
            ddy = ly / 2 + ly / 2 * self.stream.symmetric()
            return ddx, ddy
        result = self.drop_position(self.stream, self.box)
        try:
            x, y = (float(value) for value in result)
            valid = math.isfinite(x) and math.isfinite(y)
        except (TypeError, ValueError):
            valid = False
        if not valid:
            raise ConfigError("drop_position", result, "a pair of finite numbers (x, y)")
        x, y = x % lx, y % ly
        return (0.0 if x == lx else x), (0.0 if y == ly else y)

    def draw(self) -> Particle:
        """The next particle: perturbations, drop position, rotation, in the reference's order.

        The shape's reference point (template origin) goes to (ddx, ddy); the rotation is about
        the centre of mass, so the centre is (ddx, ddy) + the jittered shape's cm (x, y). A size
        factor scales the jittered shape about its reference point.
        """
        species, factor, shape = 0, 1.0, self.shape
        if self.species is not None:
            species, factor = self.species.draw(self.stream)
            shape = self.species.species[species].shape
        centres, radii = generate(shape, self.stream.state)
        cm = shape.centre_of_mass_of(centres, radii)
        if factor != 1.0:
            centres, radii, cm = centres * factor, radii * factor, cm * factor
        ddx, ddy = self._drop_xy()
        rotation = random_rotation(self.stream.state)
        centre = np.array([ddx + cm[0], ddy + cm[1], 0.0])
        if self.region is not None:
            centre[:2] = [float(value) for value in self.region.place(ddx, ddy)]
        return Particle(
            offsets=centres - cm,
            radii=radii,
            rotation=rotation,
            centre=centre,
            species=species,
        )

    def draw_all(self, count: int) -> list[Particle]:
        """The next ``count`` particles (the reference draws all N before depositing any)."""
        return [self.draw() for _ in range(count)]

    def draw_block(self, start: int, count: int) -> ParticleBlock:
        """The next ``count`` particles, numbered from ``start``, stacked: the same particles as
        ``count`` `draw` calls (the same draws, the same arithmetic), in one kernel call."""
        if self.drop_position is not None:  # a Python callable draws: one particle at a time
            drawn = self.draw_all(count)
            return ParticleBlock(
                start,
                np.concatenate([p.offsets for p in drawn]).reshape(-1, 3),
                np.concatenate([p.radii for p in drawn]),
                np.cumsum([0] + [len(p.radii) for p in drawn]).astype(np.int64),
                np.array([p.rotation for p in drawn]).reshape(-1, 3, 3),
                np.array([p.centre for p in drawn]).reshape(-1, 3),
                np.array([p.species for p in drawn], dtype=np.int32),
            )
        return self.finish(start, self.draws(self.stream.state, count))

    def draws(self, state: np.ndarray, count: int) -> Draws:
        """The stream's part of the next ``count`` particles drawn from ``state`` (625,), which
        moves on (`_draw_block`); `finish` makes them a block."""
        draws = Draws(
            np.empty(count, np.int32), np.empty(count), np.empty(count + 1, np.int64),
            np.empty((count * self.largest, 3)), np.empty(count * self.largest),
            np.empty((count, 2)), np.empty((count, 3, 3)),
        )
        _draw_block(self._table, self._templates, self.box[0], self.box[1], state, draws)
        return draws

    def finish(self, start: int, draws: Draws) -> ParticleBlock:
        """The `ParticleBlock` of ``draws``, numbered from ``start``: centres of mass as `draw`
        computes them (numpy's summation order, particle by particle where the jitter moves it),
        then the size factor and the offsets, element by element as `draw` does."""
        count = len(draws.rotations)
        starts = draws.sphere_starts
        total = int(starts[count])
        cm = np.empty((count, 3))
        for s, fixed in enumerate(self._fixed_cm):
            mine = draws.species == s
            if fixed is not None:
                cm[mine] = fixed
                continue
            shape = self._shapes[s]
            for i in np.flatnonzero(mine):
                spheres = slice(starts[i], starts[i + 1])
                cm[i] = shape.centre_of_mass_of(draws.centres[spheres].copy(), draws.radii[spheres].copy())
        owner = np.repeat(np.arange(count), np.diff(starts))
        cm *= draws.factor[:, None]
        factor = draws.factor[owner]
        offsets = draws.centres[:total] * factor[:, None] - cm[owner]
        centres = np.zeros((count, 3))
        centres[:, 0] = draws.drops[:, 0] + cm[:, 0]
        centres[:, 1] = draws.drops[:, 1] + cm[:, 1]
        if self.region is not None:
            centres[:, 0], centres[:, 1] = self.region.place(draws.drops[:, 0], draws.drops[:, 1])
        return ParticleBlock(start, offsets, draws.radii[:total] * factor, starts, draws.rotations, centres, draws.species)

    def redrop(self, particle: Particle) -> Particle:
        """``particle`` (pass it as drawn) placed anew after a collapse (spec §7.4).

        Same offsets and radii; its centre of mass (not the reference point) goes to a newly drawn
        (ddx, ddy); then a new rotation about the cm, applied on top of the generation
        orientation: rotation = R_new @ particle.rotation.
        """
        ddx, ddy = self._drop_xy()
        rotation = random_rotation(self.stream.state) @ particle.rotation
        if self.region is not None:
            ddx, ddy = (float(value) for value in self.region.place(ddx, ddy))
        return Particle(
            offsets=particle.offsets,
            radii=particle.radii,
            rotation=rotation,
            centre=np.array([ddx, ddy, 0.0]),
            species=particle.species,
        )


class DrawnParticles(Sequence):
    """The first ``count`` particles of ``source``, drawn up front (the source's stream ends after
    the last draw, as the reference's does), kept compactly.

    Only the stream state at the start of each block of particles is stored; a block is redrawn
    from it when asked for (the same draws: the same particles, bit for bit), and the last block
    asked for is kept. A user ``drop_position`` may keep state of its own, so then every block
    is kept as drawn instead. A block holds ``block_size`` particles, as many of the largest
    particle as fit in `BLOCK_SPHERES` spheres.

    Attributes
    ----------
    uniform : whether every particle has the shape's spheres (no species or sizes are drawn).
    species : (count,) int32, each particle's species (zeros without a mixture).
    sphere_counts : (count,) int32, spheres per particle.
    """

    def __init__(self, source: ParticleSource, count: int) -> None:
        self._source = source
        self._count = int(count)
        self.uniform = source.species is None
        self.block_size = max(1, BLOCK_SPHERES // source.largest)
        blocks = -(-self._count // self.block_size)
        self._keep_all = source.drop_position is not None
        self._kept: dict[int, ParticleBlock] = {}
        self._states = np.empty((blocks, STATE_SIZE), dtype=np.uint32)
        if self.uniform:  # the same for every particle: no memory per particle
            self.species = np.broadcast_to(np.int32(0), (self._count,))
            self.sphere_counts = np.broadcast_to(np.int32(source.largest), (self._count,))
        else:
            self.species = np.empty(self._count, dtype=np.int32)
            self.sphere_counts = np.empty(self._count, dtype=np.int32)
        for b in range(blocks):
            self._states[b] = source.stream.state
            first, length = b * self.block_size, self._block_length(b)
            if self._keep_all or b == 0:
                block = source.draw_block(first, length)
                self._kept[b] = block
                species, starts = block.species, block.sphere_starts
            else:  # only the stream's part: the block is finished when it is redrawn
                draws = source.draws(source.stream.state, length)
                species, starts = draws.species, draws.sphere_starts
            if not self.uniform:
                self.species[first : first + length] = species
                self.sphere_counts[first : first + length] = np.diff(starts)

    def _block_length(self, b: int) -> int:
        return min(self.block_size, self._count - b * self.block_size)

    def __len__(self) -> int:
        return self._count

    def block_of(self, index: int) -> ParticleBlock:
        """The block holding particle ``index``, redrawn from its saved stream state if needed."""
        if not 0 <= index < self._count:
            raise IndexError(f"particle {index} of {self._count}")
        b = index // self.block_size
        block = self._kept.get(b)
        if block is None:
            state = self._states[b].copy()
            block = self._source.finish(b * self.block_size, self._source.draws(state, self._block_length(b)))
            self._kept = {b: block}
        return block

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(self._count))]
        index = int(index)
        if index < 0:
            index += self._count
        return self.block_of(index).particle(index)
