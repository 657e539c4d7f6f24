"""The fixed spheres a run starts with: a container's walls, a rough floor, a boundary file.

They go into the pile before the first particle, in that order (particle number -1), so they
come first in the positions file and in a pile file, which records how many there are
(``fixed``). `plan` computes their numbers and sizes from the `Config` alone (arithmetic, checked
before anything is built); `build` makes them.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .config import BYTES_PER_SPHERE, memory_limit, size_text
from .container import NO_REGION, Container, WallLayer
from .drop_region import DropRegion, region_of
from .errors import ConfigError
from .floor import ATTEMPTS, Floor

HOLE_MARGIN = 1.05
"""A particle sphere must be this many times wider than the widest passage through a wall."""


class Surroundings(NamedTuple):
    """What a run's fixed spheres will be: the wall layout (or None), the floor's radius and
    spacing (or None), the most floor spheres and the number of spheres of the boundary file."""

    container: Container | None
    walls: WallLayer | None
    floor: Floor | None
    floor_radius: float | None
    floor_spacing: float | None
    floor_most: int
    boundary: int

    @property
    def most(self) -> int:
        """An upper bound of the fixed spheres (the floor's count is known once it is laid)."""
        return (0 if self.walls is None else self.walls.count) + self.floor_most + self.boundary

    @property
    def largest_radius(self) -> float:
        return max(0.0 if self.walls is None else self.walls.radius, self.floor_radius or 0.0)


def plan(container: Container | None, floor: Floor | None, box: tuple[float, float], count: int,
         particle_radii: tuple[float, float], extent: float, boundary: int, heap: bool = False) -> Surroundings:
    """The fixed spheres of a run, counted and checked (nothing is built): ``particle_radii`` is
    (smallest, largest) sphere radius of the particles, ``extent`` their largest extent, ``heap``
    whether a source other than ``uniform`` drops them (the walls' computed height)."""
    smallest, largest = particle_radii
    floor_layer = 0.0 if floor is None else 2 * floor.resolved(largest)[0]
    walls = None
    if container is not None:
        radius = largest if container.wall_radius is None else container.wall_radius
        container.check_cell(box, radius)
        height = container.wall_height(count, 4 / 3 * math.pi * extent**3, extent, heap, floor_layer)
        a, b = container.half_widths()
        if min(a, b) <= extent:
            raise ConfigError(
                "container", container.text(),
                f"an opening wider than the particle: inner half width above the particle's extent {extent:g}",
            )
        # rings of the layer before its spheres: a wall of 10^12 spheres is refused here
        per_ring = 2 * math.pi * (max(a, b) + 2 * radius) / (2 * radius) + 8
        rings = height / radius + 2
        if per_ring * rings * BYTES_PER_SPHERE > memory_limit():
            raise ConfigError(
                "container", container.text(),
                f"walls that fit in memory: about {per_ring * rings:.3g} spheres of radius {radius:g} "
                f"up to height {height:.6g} would need {size_text(per_ring * rings * BYTES_PER_SPHERE)}",
            )
        walls = container.layer(radius, height)
        if smallest <= HOLE_MARGIN * walls.hole:
            raise ConfigError(
                "container wall_radius", radius,
                f"wall spheres whose gaps hold the particles back: the widest passage through this wall is "
                f"{walls.hole:.4g} wide (radius), the smallest particle sphere radius {smallest:g} must exceed "
                f"{HOLE_MARGIN:g} times it (a wall radius up to about {radius * smallest / (HOLE_MARGIN * walls.hole):.4g})",
            )
    floor_radius = floor_spacing = None
    floor_most = 0
    if floor is not None:
        floor_radius, floor_spacing = floor.resolved(largest)
        if floor_spacing > min(box) / 2:
            raise ConfigError("floor spacing", floor_spacing, f"at most half the cell's side, {min(box) / 2:g}")
        floor_most = Floor.most_spheres(box[0] * box[1], floor_spacing)
        candidates = floor_most * ATTEMPTS
        if candidates * 64 > memory_limit():
            raise ConfigError(
                "floor", floor.text(),
                f"a floor that can be laid in memory: spacing {floor_spacing:g} on a {box[0]:g} x {box[1]:g} cell "
                f"tries {candidates:.3g} positions ({size_text(candidates * 64)})",
            )
    return Surroundings(container, walls, floor, floor_radius, floor_spacing, floor_most, boundary)


def drop_region(surroundings: Surroundings, source, box, extent: float) -> DropRegion | None:
    """The region the particles' centres of mass are dropped over (None: the original's)."""
    wall_radius = 0.0 if surroundings.walls is None else surroundings.walls.radius
    return region_of(source, box, surroundings.container, wall_radius, extent)


def build(surroundings: Surroundings, box: tuple[float, float], seed: int,
          boundary: tuple[np.ndarray, np.ndarray] | None) -> tuple[np.ndarray, np.ndarray, dict[str, int]]:
    """The fixed spheres ``(centres, radii, counts)``: walls, floor, boundary file, in this order;
    ``counts`` holds each part's number of spheres."""
    parts, counts = [], {}
    if surroundings.walls is not None:
        parts.append(surroundings.container.walls(surroundings.walls, box))
        counts["walls"] = surroundings.walls.count
    if surroundings.floor is not None:
        radius, spacing = surroundings.floor_radius, surroundings.floor_spacing
        container = surroundings.container
        region = NO_REGION
        if container is not None:
            region = container.region((box[0] / 2, box[1] / 2), radius, surroundings.walls.radius)
        parts.append(surroundings.floor.spheres(radius, spacing, box, region, seed))
        counts["floor"] = len(parts[-1][1])
    if boundary is not None and len(boundary[1]):
        parts.append((np.asarray(boundary[0], dtype=np.float64).reshape(-1, 3), np.asarray(boundary[1], dtype=np.float64).reshape(-1)))
        counts["boundary"] = len(parts[-1][1])
    if not parts:
        return np.zeros((0, 3)), np.zeros(0), counts
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]), counts
