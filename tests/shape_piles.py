"""Piles of library shapes, converted meshes, polydisperse spheres and mixtures, with the checks
that do not trust the engine: a brute-force overlap audit and a stability test per particle.
Shared by tests/test_shape_piles.py (small piles) and benchmarks/shape_piles.py (500 particles)."""

from __future__ import annotations

import math

import numpy as np

from sdbd.config import TOLERANCES, Cell, Config
from sdbd.deposition import Deposition
from sdbd.descent.state import COLLAPSED, ON_GROUND, STALLED
from sdbd.mixture import SizeDistribution, Species
from sdbd.shape_library import cube, sphere, spiky
from sdbd.shapes import Shape

from . import naive
from .test_invariants import contacts_of, is_stable

LIBRARY_SHAPES = ("rod", "disc", "prolate", "oblate", "tetrapod", "helix", "dimer", "trimer", "trimer:angle=90")


def brute_force_overlaps(packing) -> list[tuple[int, int, float]]:
    """Every pair of spheres of different bodies (minimum image) closer than the sum of their
    radii by more than the audit tolerance, and spheres below the floor: a plain O(M^2) loop."""
    c, r, p = packing.centres, packing.radii, packing.particle
    bad = []
    for i in range(len(r) - 1):
        gap = np.linalg.norm(naive.minimum_image(c[i + 1 :] - c[i], packing.box), axis=1) - (r[i + 1 :] + r[i])
        other = (p[i + 1 :] != p[i]) | (p[i] < 0)
        for j in np.flatnonzero((gap < -TOLERANCES.overlap) & other):
            bad.append((i, i + 1 + int(j), float(-gap[j])))
    for i in np.flatnonzero(c[:, 2] - r < -TOLERANCES.overlap):
        bad.append((int(i), -1, float(r[i] - c[i, 2])))
    return bad


def unstable_particles(run, settled) -> list[tuple[int, str]]:
    """Particles that are neither on the floor, nor hanging, nor without a feasible motion by the
    naive mode selection of tests/naive.py (particles frozen by a guard are listed too)."""
    bad = []
    for s in settled:
        if s.status in (COLLAPSED, STALLED):
            bad.append((s.index, s.status_name))
            continue
        fixed, moving, floor = contacts_of(s.index, s.centre_of_mass, run)
        if not is_stable(fixed, moving, floor, s.centre_of_mass):
            bad.append((s.index, s.status_name))
    return bad


def cell_for(extent: float, rmax: float, count: int, per_area: float = 16.0) -> Cell:
    """A square cell just wide enough for the periodic images (`Config`: 2 (2 extent + 3 rmax)),
    or holding ``per_area`` particles per (2 extent)^2 of floor, so that most particles rest on
    others rather than on the floor."""
    side = max(1.05 * 2.0 * (2.0 * extent + 3.0 * rmax), 2.0 * extent * math.sqrt(count / per_area))
    return Cell.square(side)


def configurations(count: int, mesh_shape: Shape | None = None) -> dict[str, Config]:
    """The piles to check, ``count`` particles each."""
    configs = {}
    shapes = {name: Shape.from_name(name) for name in LIBRARY_SHAPES}
    if mesh_shape is not None:
        shapes["mesh"] = mesh_shape
    for name, shape in shapes.items():
        configs[name] = Config(shape=shape, count=count, cell=cell_for(shape.extent, shape.max_radius, count), seed=1)
    lognormal = SizeDistribution("lognormal", 1.0, 0.25)
    largest = 30 * lognormal.upper
    configs["lognormal spheres"] = Config(
        shape=sphere(), size=lognormal, count=count, cell=cell_for(largest, largest, count), seed=1
    )
    mixture = (Species(spiky(3), 0.5), Species(cube(3), 0.5))
    configs["spiky-cube 50/50"] = Config(
        species=mixture, count=count, cell=cell_for(spiky(3).extent, 30.0, count), seed=1
    )
    return configs


def check(config: Config) -> dict:
    """Deposit and check one pile; the figures of the check."""
    run = Deposition(config)
    settled = run.run()
    packing = run.packing()
    result = {
        "particles": run.settled,
        "spheres": packing.n_spheres,
        "overlaps": brute_force_overlaps(packing),
        "unstable": unstable_particles(run, settled),
        "redrops": run.redrops,
        "on_floor": sum(s.status == ON_GROUND for s in settled),
        "layers": packing.filling_height() / (2.0 * config.extent),
    }
    if config.species:
        counts = np.bincount(run.species, minlength=len(config.species))
        expected = np.array([s.fraction for s in config.species]) * run.settled
        sigma = np.sqrt(expected * (1 - np.array([s.fraction for s in config.species])))
        result["species_counts"] = counts.tolist()
        result["binomial_z"] = ((counts - expected) / sigma).tolist()
    return result
