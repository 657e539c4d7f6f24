"""Containers: a cylinder or a box whose rough walls are fixed spheres, centred in the cell.

The model's fixed spheres "can be of use to simulate e.g. walls of a container" (spec §1.2): a
`Container` names the opening particles fill (``cylinder:diameter=D`` or ``box:lx=A,ly=B``); its
wall is a dense layer of spheres of radius ``wall_radius`` whose surfaces touch the container's
surface from outside. The layer is made of horizontal rings (every other ring shifted by half a
step, as in a hexagonal layer) stacked from the floor up to a height computed, before anything is
built, from the number and volume of the particles (`wall_height`); the run stops with an error
rather than let a particle come near the top (`sdbd.deposition.ContainerOverflow`). The walls are
built once, before the first particle, so they come first in the pile and in every file.

A box's corners are rounded (the wall's sphere centres turn round a quarter circle of radius
``2 wall_radius``, the inner surface round one of ``wall_radius``), so that the layer stays as
dense round a corner as along a side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .config import MAX_LENGTH, MIN_RADIUS
from .errors import ConfigError
from .options_text import options_text, parse_options

NO_REGION = np.zeros(6)
"""`Container.region` of an open cell: everywhere."""
KINDS = {"cylinder": ("diameter", "wall_radius", "height"), "box": ("lx", "ly", "wall_radius", "height")}

WALL_GAP = 1e-9
"""Relative clearance between neighbouring wall spheres (they would touch exactly without it;
rounding must not make them overlap in the pile's audit)."""
WALL_PHI = 0.35
"""Packing fraction of the particles' bounding spheres assumed by the computed wall height: the
lowest of sdbd's piles in these terms is that of single spheres (0.58, and about 0.5 in a narrow
cylinder); clusters interlock, their bounding spheres overlap (spiky n = 3: 1.6)."""
WALL_MARGIN = 6.0
"""Particle extents added above the computed fill height: a particle starts falling at most
3 extents and a clearance above the pile's top, and the walls must reach above it."""
HEAP_SLOPE = 2.0
"""Slope of a heap's flank assumed by the computed wall height (63 degrees): 1500 spheres from a
disc of radius 5 on a rough floor made a heap of 55.6 degrees (`sdbd analyze`'s
angle_of_repose_deg, seed 1)."""
WALL_JITTER = 0.02
"""Each wall sphere is raised by up to this many radii (the same for every run: numpy's PCG64
seeded with `WALL_STREAM`). Two neighbours of one ring at exactly one height make a slot in
which a particle sphere touching both at their height rolls to the horizontal on one, falls onto
the other without moving, and so on for ever (each event at angle 0, the tabu releasing only the
last contact); the particles' own jitter removes such ties from a pile (spec §9.1)."""
WALL_STREAM = 0x77616C6C  # "wall"
CORNER = 2.0
"""Radius of a box wall's corner path, in wall radii."""


class WallLayer(NamedTuple):
    """The wall's layout, computed before anything is built: ``per_ring`` spheres in each of
    ``rings`` horizontal rings ``ring_spacing`` apart (from z = ``radius``), every other ring
    shifted by half a step; ``top`` is the highest sphere top; ``hole`` the radius of the widest
    passage through the layer (a particle sphere must be larger to stay inside)."""

    radius: float
    per_ring: int
    rings: int
    ring_spacing: float
    top: float
    hole: float

    @property
    def count(self) -> int:
        return self.per_ring * self.rings


@dataclass(frozen=True)
class Container:
    """A container centred in the periodic cell: ``kind`` ``"cylinder"`` (inner ``diameter``) or
    ``"box"`` (inner sides ``lx``, ``ly``), with walls of spheres of ``wall_radius`` (None: the
    particles' largest sphere radius) up to ``height`` (None: computed from the particles,
    `wall_height`)."""

    kind: str
    diameter: float | None = None
    lx: float | None = None
    ly: float | None = None
    wall_radius: float | None = None
    height: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError("container", self.kind, "cylinder or box")
        needed = ("diameter",) if self.kind == "cylinder" else ("lx", "ly")
        for key in ("diameter", "lx", "ly"):
            value = getattr(self, key)
            if key in needed and value is None:
                raise ConfigError(f"container {self.kind}", f"no {key}", f"{self.kind}:" + ",".join(f"{k}=..." for k in needed))
            if key not in needed and value is not None:
                raise ConfigError(f"container {self.kind}", key, "keys: " + ", ".join(KINDS[self.kind]))
        for key in needed + ("height",):
            value = getattr(self, key)
            if value is not None and not (_is_number(value) and 0 < value <= MAX_LENGTH):
                raise ConfigError(f"container {key}", value, f"a length in (0, {MAX_LENGTH:g}]")
        if self.wall_radius is not None and not (_is_number(self.wall_radius) and MIN_RADIUS <= self.wall_radius <= MAX_LENGTH):
            raise ConfigError("container wall_radius", self.wall_radius, f"a radius in [{MIN_RADIUS:g}, {MAX_LENGTH:g}]")
        for key in needed + ("wall_radius", "height"):
            value = getattr(self, key)
            if value is not None:
                object.__setattr__(self, key, float(value))

    @classmethod
    def cylinder(cls, diameter: float, wall_radius: float | None = None, height: float | None = None) -> "Container":
        return cls("cylinder", diameter=diameter, wall_radius=wall_radius, height=height)

    @classmethod
    def box(cls, lx: float, ly: float, wall_radius: float | None = None, height: float | None = None) -> "Container":
        return cls("box", lx=lx, ly=ly, wall_radius=wall_radius, height=height)

    @classmethod
    def parse(cls, text: str) -> "Container":
        """``cylinder:diameter=D[,wall_radius=r][,height=H]`` or ``box:lx=A,ly=B[,...]``."""
        kind, values = parse_options(text, "container", KINDS)
        return cls(kind, **values)

    def text(self) -> str:
        """The canonical ``name:key=value`` text (`parse` gives this container back)."""
        keys = KINDS[self.kind]
        return options_text(self.kind, {key: getattr(self, key) for key in keys})

    # ---- geometry: the cell's centre is the container's axis ----

    def half_widths(self) -> tuple[float, float]:
        """Half the inner widths along x and y (the radius twice for a cylinder)."""
        if self.kind == "cylinder":
            return self.diameter / 2, self.diameter / 2
        return self.lx / 2, self.ly / 2

    def area(self) -> float:
        """Inner floor area."""
        if self.kind == "cylinder":
            return math.pi * self.diameter**2 / 4
        return self.lx * self.ly

    def inside(self, points: np.ndarray, centre: tuple[float, float], margin: float, wall_radius: float) -> np.ndarray:
        """Whether each (x, y) of ``points`` (N, 2) is at least ``margin`` inside the inner
        surface (a box's corners rounded with ``wall_radius``): the points of `region`."""
        kind, cx, cy, p1, p2, p3 = self.region(centre, margin, wall_radius)
        d = np.abs(np.asarray(points, dtype=np.float64).reshape(-1, 2) - (cx, cy))
        if kind == 1.0:
            return np.hypot(d[:, 0], d[:, 1]) <= p1
        return np.hypot(np.maximum(d[:, 0] - p1, 0.0), np.maximum(d[:, 1] - p2, 0.0)) <= p3

    def region(self, centre: tuple[float, float], margin: float, wall_radius: float) -> np.ndarray:
        """The points at least ``margin`` inside the inner surface, as numbers a kernel reads:
        ``[kind, cx, cy, p1, p2, p3]``, kind 1 the disc of radius p1 about (cx, cy), kind 2 the
        points within p3 of the rectangle of half widths p1, p2 (a box's corners are rounded with
        ``wall_radius``: the rectangle inset by max(margin, wall_radius), grown by the rest)."""
        if self.kind == "cylinder":
            return np.array([1.0, centre[0], centre[1], self.diameter / 2 - margin, 0.0, 0.0])
        a, b = self.half_widths()
        inset = max(margin, wall_radius)
        return np.array([2.0, centre[0], centre[1], a - inset, b - inset, inset - margin])

    def check_cell(self, box: tuple[float, float], wall_radius: float) -> None:
        """The cell must be larger than the container with its walls."""
        a, b = self.half_widths()
        width, depth = 2 * a + 4 * wall_radius, 2 * b + 4 * wall_radius
        if not (width < box[0] and depth < box[1]):
            raise ConfigError(
                "container", self.text(),
                f"a container smaller than the cell: with its walls (radius {wall_radius:g}) it spans "
                f"{width:g} x {depth:g}, the cell is {box[0]:g} x {box[1]:g}",
            )

    def wall_height(self, count: int, bounding_volume: float, extent: float, heap: bool = False, floor: float = 0.0) -> float:
        """The height the walls reach when ``height`` is not given: the fill height of ``count``
        particles whose bounding spheres (volume ``bounding_volume``) pack at `WALL_PHI`, on a
        floor layer ``floor`` high, plus `WALL_MARGIN` extents. From a point, disc, rect or line
        source (``heap``) the pile is a heap: at most three times the fill (a cone over the whole
        floor), plus the rise of a flank at `HEAP_SLOPE` from the wall to the axis."""
        if self.height is not None:
            return self.height
        fill = count * bounding_volume / (self.area() * WALL_PHI)
        if heap:
            a, b = self.half_widths()
            fill = 3 * fill + HEAP_SLOPE * math.hypot(a, b)
        return fill + floor + WALL_MARGIN * extent

    def layer(self, wall_radius: float, height: float) -> WallLayer:
        """The wall's layout (arithmetic only: nothing is built)."""
        r = wall_radius
        perimeter, chord_step = self._path(r)
        per_ring = int(perimeter // chord_step)
        if per_ring < 3:
            raise ConfigError("container", self.text(), f"a container wider than its wall spheres (radius {r:g})")
        ring_a = self._ring(r, per_ring, 0.0)
        ring_b = self._ring(r, per_ring, 0.5)
        # closest horizontal distance between the two kinds of ring: B_i lies between A_i and A_i+1
        near = min(
            float(np.min(np.hypot(*(ring_a - np.roll(ring_b, shift, axis=0)).T))) for shift in (-1, 0, 1)
        )
        diameter = 2 * r * (1 + WALL_GAP)
        # the rings are WALL_JITTER r further apart than touching: each sphere is raised by up to that
        spacing = math.sqrt(max(diameter**2 - near**2, 0.0)) * (1 + WALL_GAP) + WALL_GAP * r + WALL_JITTER * r
        rings = max(1, math.ceil((height - 2 * r) / spacing) + 1)
        hole = _widest_hole(ring_a, ring_b, spacing + WALL_JITTER * r) - r
        return WallLayer(r, per_ring, rings, spacing, r + (rings - 1) * spacing + WALL_JITTER * r + r, hole)

    def walls(self, layer: WallLayer, box: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
        """The wall spheres ``(centres (M, 3), radii (M,))`` of ``layer``, ring after ring from the
        floor up, centred in the cell ``box``."""
        rings = (self._ring(layer.radius, layer.per_ring, 0.0), self._ring(layer.radius, layer.per_ring, 0.5))
        centres = np.empty((layer.count, 3))
        for k in range(layer.rings):
            rows = slice(k * layer.per_ring, (k + 1) * layer.per_ring)
            centres[rows, :2] = rings[k % 2]
            centres[rows, 2] = layer.radius + k * layer.ring_spacing
        raise_by = np.random.Generator(np.random.PCG64(WALL_STREAM)).random(layer.count)
        centres[:, 2] += WALL_JITTER * layer.radius * raise_by
        centres[:, 0] += box[0] / 2
        centres[:, 1] += box[1] / 2
        return centres, np.full(layer.count, layer.radius)

    def _path(self, r: float) -> tuple[float, float]:
        """The wall centres' closed path: its length and the arc length between neighbours that
        keeps every chord at least a sphere diameter."""
        if self.kind == "cylinder":
            radius = self.diameter / 2 + r
            return 2 * math.pi * radius, 2 * radius * math.asin(r * (1 + WALL_GAP) / radius)
        a, b = self.half_widths()
        rho = CORNER * r
        straight = 4 * max(a + r - rho, 0.0) + 4 * max(b + r - rho, 0.0)
        return straight + 2 * math.pi * rho, 2 * rho * math.asin(r * (1 + WALL_GAP) / rho)

    def _ring(self, r: float, count: int, shift: float) -> np.ndarray:
        """(count, 2) sphere centres evenly spaced along the path, relative to the axis, the
        first ``shift`` of a step from the path's start."""
        perimeter, _ = self._path(r)
        s = (np.arange(count) + shift) * (perimeter / count)
        if self.kind == "cylinder":
            radius = self.diameter / 2 + r
            angle = s / radius
            return np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
        return _rounded_rectangle(s, *self.half_widths(), r)


def _rounded_rectangle(s: np.ndarray, a: float, b: float, r: float) -> np.ndarray:
    """Points at arc lengths ``s`` along the path of the wall centres of a box of half widths
    ``a``, ``b``: straight at ``r`` outside each side, round the corners on quarter circles of
    radius ``CORNER r``; starting at the bottom of the right side, anticlockwise."""
    rho = CORNER * r
    hx, hy = max(a + r - rho, 0.0), max(b + r - rho, 0.0)  # half lengths of the straight parts
    quarter = math.pi * rho / 2
    # pieces in order: (length, kind, data); a line from p moving along u, an arc about c from angle t0
    pieces = [
        (2 * hy, "line", ((hx + rho, -hy), (0.0, 1.0))), (quarter, "arc", ((hx, hy), 0.0)),
        (2 * hx, "line", ((hx, hy + rho), (-1.0, 0.0))), (quarter, "arc", ((-hx, hy), math.pi / 2)),
        (2 * hy, "line", ((-hx - rho, hy), (0.0, -1.0))), (quarter, "arc", ((-hx, -hy), math.pi)),
        (2 * hx, "line", ((-hx, -hy - rho), (1.0, 0.0))), (quarter, "arc", ((hx, -hy), 3 * math.pi / 2)),
    ]
    out = np.empty((len(s), 2))
    start = 0.0
    for number, (length, kind, data) in enumerate(pieces):
        last = number == len(pieces) - 1
        mine = (s >= start) & ((s < start + length) | last)
        t = s[mine] - start
        if kind == "line":
            (px, py), (ux, uy) = data
            out[mine, 0], out[mine, 1] = px + ux * t, py + uy * t
        else:
            (cx, cy), t0 = data
            angle = t0 + t / rho
            out[mine, 0], out[mine, 1] = cx + rho * np.cos(angle), cy + rho * np.sin(angle)
        start += length
    return out


def _widest_hole(ring_a: np.ndarray, ring_b: np.ndarray, spacing: float) -> float:
    """Largest circumradius of the triangles of neighbouring centres in two adjacent rings
    (A_i, A_i+1, B_i and B_i, B_i+1, A_i+1): a sphere passes between three wall spheres of
    radius r only if its radius is below that less r."""
    a = np.column_stack([ring_a, np.zeros(len(ring_a))])
    b = np.column_stack([ring_b, np.full(len(ring_b), spacing)])
    worst = 0.0
    for p, q, t in ((a, np.roll(a, -1, axis=0), b), (b, np.roll(b, -1, axis=0), np.roll(a, -1, axis=0))):
        ab, ac = q - p, t - p
        cross = np.cross(ab, ac)
        twice_area = np.linalg.norm(cross, axis=1)
        sides = np.linalg.norm(ab, axis=1) * np.linalg.norm(ac, axis=1) * np.linalg.norm(t - q, axis=1)
        worst = max(worst, float(np.max(sides / (2 * twice_area))))
    return worst


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) and math.isfinite(value)
