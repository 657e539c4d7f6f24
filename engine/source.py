"""Drop positions, random orientations and the particle source (spec §9.2, §9.3, §7.4).

The reference generates all N particles before depositing any, from one stream, per particle in
the order: shape perturbations, drop position x then y, orientation. `ParticleSource` makes the
same draws in the same order, so with `RandomStream(seed)` it yields the reference's particles;
redrops (after a collapse) draw from the same stream later, during the deposition. Mixtures and
size distributions (`engine.mixture`) draw the species and the size factor first, and only when
they are used.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit

from .errors import ConfigError
from .mixture import Species, SpeciesDraw
from .random_stream import RandomStream, symmetric
from .shapes import Shape, generate

DropPosition = Callable[[RandomStream, tuple[float, float]], tuple[float, float]]
"""``(stream, (Lx, Ly)) -> (x, y)``: a user source replacing the uniform drop-position draw."""


@njit(cache=True, nogil=True)
def _draw_vector(state: np.ndarray) -> np.ndarray:
    """Symmetric draws (x, y, z in draw order) until 0.5 <= |a| <= 1."""
    a = np.empty(3)
    while True:
        a[0] = symmetric(state)
        a[1] = symmetric(state)
        a[2] = symmetric(state)
        norm = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
        if 0.5 <= norm <= 1.0:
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
    e1 = _draw_vector(state)
    e1 /= math.sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2])
    while True:
        b = _draw_vector(state)
        along = b[0] * e1[0] + b[1] * e1[1] + b[2] * e1[2]
        if abs(along) >= 0.1:
            break
    e2 = b - along * e1
    e2 /= math.sqrt(e2[0] * e2[0] + e2[1] * e2[1] + e2[2] * e2[2])
    rotation = np.empty((3, 3))
    rotation[:, 0] = e1
    rotation[:, 1] = e2
    rotation[0, 2] = e1[1] * e2[2] - e1[2] * e2[1]
    rotation[1, 2] = e1[2] * e2[0] - e1[0] * e2[2]
    rotation[2, 2] = e1[0] * e2[1] - e1[1] * e2[0]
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


class ParticleSource:
    """Makes particles of one shape in a periodic cell ``box = (Lx, Ly)`` from ``stream``.

    ``drop_position``, if given, replaces the uniform draw of (ddx, ddy) = (Lx/2 + Lx/2 s,
    Ly/2 + Ly/2 s) ("changing the source of particles") both at the first drop and at redrops; its
    result must be two finite numbers and is taken modulo the periods. With ``species`` (a mixture,
    or one shape with a size distribution) each particle's species and scale factor are drawn
    first (`engine.mixture`), and ``shape`` is not used.
    """

    def __init__(
        self,
        shape: Shape,
        box: tuple[float, float],
        stream: RandomStream,
        drop_position: DropPosition | None = None,
        species: tuple[Species, ...] | None = None,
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
        return Particle(
            offsets=centres - cm,
            radii=radii,
            rotation=rotation,
            centre=np.array([ddx + cm[0], ddy + cm[1], 0.0]),
            species=species,
        )

    def draw_all(self, count: int) -> list[Particle]:
        """The next ``count`` particles (the reference draws all N before depositing any)."""
        return [self.draw() for _ in range(count)]

    def redrop(self, particle: Particle) -> Particle:
        """``particle`` (pass it as drawn) placed anew after a collapse (spec §7.4).

        Same offsets and radii; its centre of mass (not the reference point) goes to a newly drawn
        (ddx, ddy); then a new rotation about the cm, applied on top of the generation
        orientation: rotation = R_new @ particle.rotation.
        """
        ddx, ddy = self._drop_xy()
        rotation = random_rotation(self.stream.state) @ particle.rotation
        return Particle(
            offsets=particle.offsets,
            radii=particle.radii,
            rotation=rotation,
            centre=np.array([ddx, ddy, 0.0]),
            species=particle.species,
        )
