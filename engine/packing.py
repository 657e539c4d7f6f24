"""The packing: fixed spheres in a periodic cell, as analysis, export and the app see it.

A `Packing` is a plain value object (arrays, no grid) shared by everything that reads a pile
after the fact: the engine's `Pile.packing()`, the reader of the original's positions files,
analysis, exports and the app. Sphere ``i`` belongs to particle ``particle[i]``; particles are
numbered in deposition order and their spheres are consecutive.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Packing:
    """Spheres of a deposited pile.

    Parameters
    ----------
    centres : (M, 3) float64 ndarray
        Sphere centres; x and y wrapped into ``[0, Lx) x [0, Ly)`` sphere by sphere.
    radii : (M,) float64 ndarray
        Sphere radii, all > 0.
    particle : (M,) int64 ndarray
        Index of the particle each sphere belongs to (0-based, non-decreasing). Fixed boundary
        spheres placed before deposition carry ``-1``.
    box : (float, float)
        Periods ``(Lx, Ly)`` of the cell in x and y.
    """

    centres: np.ndarray
    radii: np.ndarray
    particle: np.ndarray
    box: tuple[float, float]

    def __post_init__(self) -> None:
        centres = np.ascontiguousarray(self.centres, dtype=np.float64).reshape(-1, 3)
        radii = np.ascontiguousarray(self.radii, dtype=np.float64).reshape(-1)
        particle = np.ascontiguousarray(self.particle, dtype=np.int64).reshape(-1)
        if not (len(centres) == len(radii) == len(particle)):
            raise ValueError(
                f"Packing: centres ({len(centres)}), radii ({len(radii)}) and particle "
                f"({len(particle)}) must have the same length"
            )
        lx, ly = (float(v) for v in self.box)
        if not (lx > 0 and ly > 0):
            raise ValueError(f"Packing: box must be two positive periods, got {self.box!r}")
        for name, value in (("centres", centres), ("radii", radii), ("particle", particle)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "box", (lx, ly))

    @classmethod
    def uniform(cls, centres, radii, box, per_particle: int = 1) -> "Packing":
        """Group consecutive spheres into particles of ``per_particle`` spheres each."""
        radii = np.asarray(radii, dtype=np.float64).reshape(-1)
        if per_particle < 1 or len(radii) % per_particle:
            raise ValueError(
                f"per-particle: {per_particle} does not divide the {len(radii)} spheres"
            )
        particle = np.arange(len(radii), dtype=np.int64) // per_particle
        return cls(centres, radii, particle, box)

    @property
    def n_spheres(self) -> int:
        return len(self.radii)

    @property
    def n_particles(self) -> int:
        """Number of deposited particles (boundary spheres excluded)."""
        deposited = self.particle[self.particle >= 0]
        return 0 if len(deposited) == 0 else int(deposited.max()) + 1

    def filling_height(self, fixed: bool = True) -> float:
        """Twice the R^3-weighted mean height of all sphere centres, as the original's cms file;
        of the deposited particles' spheres alone when not ``fixed`` (a container's walls)."""
        centres, radii = self.centres, self.radii
        if not fixed:
            deposited = self.particle >= 0
            centres, radii = centres[deposited], radii[deposited]
        if len(radii) == 0:
            return 0.0
        w = radii**3
        return float(2.0 * np.dot(w, centres[:, 2]) / w.sum())
