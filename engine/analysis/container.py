"""Figures of a pile in a container or poured from a point: the radial packing profile φ(r) from
the wall inwards, the core and mean φ, and a heap's height profile h(r) with its angle of repose.

Only the deposited particles' spheres count (the walls and a rough floor are left out). φ(r) is
the sphere volume in coaxial shells, each `RADIAL_BIN` of a particle diameter wide, counted from
the wall inwards, over a height slab (the bulk slab: away from the floor and the surface), divided
by the shell's volume; each sphere's volume is spread over `POINTS` fixed points filling it evenly
(a Fibonacci lattice in the ball), so a sphere cut by a shell's boundary is shared between the two.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..packing import Packing

RADIAL_BIN = 0.1
"""Width of a shell of φ(r), in particle diameters (the near-wall oscillations have a period of
about one diameter)."""
CORE_DISTANCE = 4.0
"""Distance from the wall, in particle diameters, beyond which the core φ is taken (the
oscillations die out within about 5 diameters in packed beds)."""
POINTS = 400
"""Points per sphere that carry its volume in φ(r)."""
HEAP_BIN = 0.5
"""Width of a ring of h(r), in particle diameters."""


class RadialProfile(NamedTuple):
    """φ in shells at distance ``distance`` (shell middles) from the inner wall, over the slab
    [lower, upper]; ``core_phi`` beyond `CORE_DISTANCE` diameters (nan for a container narrower
    than that), ``mean_phi`` over the whole container, same slab."""

    distance: np.ndarray
    phi: np.ndarray
    core_phi: float
    mean_phi: float
    lower: float
    upper: float
    diameter: float


class HeightProfile(NamedTuple):
    """The highest sphere top ``height`` in rings at ``radius`` (ring middles) about ``centre``,
    and the angle of repose fitted to the flank (degrees; nan when the heap has no flank)."""

    radius: np.ndarray
    height: np.ndarray
    centre: tuple[float, float]
    angle_of_repose_deg: float


def _ball_points(count: int) -> np.ndarray:
    """``count`` points filling the unit ball evenly (radius ~ cube root of the rank, directions on
    a Fibonacci sphere)."""
    k = np.arange(count) + 0.5
    radius = np.cbrt(k / count)
    z = 1 - 2 * ((k * 0.6180339887498949) % 1.0)
    angle = math.pi * (3 - math.sqrt(5)) * np.arange(count)
    s = np.sqrt(1 - z * z)
    return radius[:, None] * np.column_stack([s * np.cos(angle), s * np.sin(angle), z])


def deposited(packing: Packing) -> Packing:
    """The packing without its fixed spheres (particle -1: walls, floor, boundary)."""
    keep = packing.particle >= 0
    if keep.all():
        return packing
    return Packing(packing.centres[keep], packing.radii[keep], packing.particle[keep], packing.box)


def radial_profile(packing: Packing, kind: str, half_widths: tuple[float, float], lower: float, upper: float,
                   diameter: float) -> RadialProfile:
    """φ(r) of the deposited spheres of ``packing`` in a container centred in the cell: ``kind``
    ``"cylinder"`` (``half_widths`` twice its radius) or ``"box"`` (distance from the nearest
    side), over the slab [lower, upper]; shells `RADIAL_BIN` ``diameter`` wide."""
    spheres = deposited(packing)
    centre = np.array(packing.box) / 2
    a, b = half_widths
    points = _ball_points(POINTS)
    width = RADIAL_BIN * diameter
    reach = a if kind == "cylinder" else min(a, b)
    shells = max(1, int(math.ceil(reach / width)))
    volume = np.zeros(shells)
    inside_volume = 0.0
    for start in range(0, spheres.n_spheres, 4096):
        c = spheres.centres[start : start + 4096]
        r = spheres.radii[start : start + 4096]
        cloud = c[:, None, :] + r[:, None, None] * points[None, :, :]  # (S, P, 3)
        share = np.repeat(4 / 3 * math.pi * r**3 / POINTS, POINTS)
        cloud = cloud.reshape(-1, 3)
        d = cloud[:, :2] - centre
        if kind == "cylinder":
            distance = a - np.hypot(d[:, 0], d[:, 1])
        else:
            distance = np.minimum(a - np.abs(d[:, 0]), b - np.abs(d[:, 1]))
        mine = (cloud[:, 2] >= lower) & (cloud[:, 2] < upper) & (distance >= 0)
        inside_volume += float(share[mine].sum())
        index = np.minimum((distance[mine] / width).astype(np.int64), shells - 1)
        volume += np.bincount(index, weights=share[mine], minlength=shells)
    edges = np.arange(shells + 1) * width
    edges[-1] = reach
    thickness = upper - lower
    if kind == "cylinder":
        outer, inner = a - edges[:-1], np.maximum(a - edges[1:], 0.0)
        shell_volume = math.pi * (outer**2 - inner**2) * thickness
        total = math.pi * a * a * thickness
    else:
        ox, oy = 2 * (a - edges[:-1]), 2 * (b - edges[:-1])
        ix, iy = np.maximum(2 * (a - edges[1:]), 0.0), np.maximum(2 * (b - edges[1:]), 0.0)
        shell_volume = (ox * oy - ix * iy) * thickness
        total = 4 * a * b * thickness
    phi = volume / shell_volume
    middle = 0.5 * (edges[1:] + edges[:-1])
    core = middle >= CORE_DISTANCE * diameter
    core_phi = float(volume[core].sum() / shell_volume[core].sum()) if core.any() else math.nan
    return RadialProfile(middle, phi, core_phi, inside_volume / total, lower, upper, diameter)


def height_profile(packing: Packing, centre: tuple[float, float], diameter: float) -> HeightProfile:
    """h(r): the highest top of a deposited sphere in rings `HEAP_BIN` ``diameter`` wide about
    ``centre`` (minimum image), and the angle of repose: the slope of a straight line fitted to
    the flank, where h lies between 20 % and 80 % of the way from the foot to the peak."""
    spheres = deposited(packing)
    if spheres.n_spheres == 0:
        return HeightProfile(np.zeros(0), np.zeros(0), centre, math.nan)
    d = spheres.centres[:, :2] - np.asarray(centre)
    for axis in (0, 1):
        d[:, axis] -= packing.box[axis] * np.rint(d[:, axis] / packing.box[axis])
    rho = np.hypot(d[:, 0], d[:, 1])
    top = spheres.centres[:, 2] + spheres.radii
    width = HEAP_BIN * diameter
    rings = int(rho.max() // width) + 1
    index = (rho // width).astype(np.int64)
    height = np.zeros(rings)
    np.maximum.at(height, index, top)
    radius = (np.arange(rings) + 0.5) * width
    peak, foot = float(height.max()), float(np.min(height[height > 0])) if (height > 0).any() else 0.0
    flank = (height > foot + 0.2 * (peak - foot)) & (height < foot + 0.8 * (peak - foot))
    angle = math.nan
    if flank.sum() >= 3:
        slope = np.polyfit(radius[flank], height[flank], 1)[0]
        angle = math.degrees(math.atan(-slope)) if slope < 0 else math.nan
    return HeightProfile(radius, height, (float(centre[0]), float(centre[1])), angle)
