"""The floor: flat and sticky (the original's rule), or rough, covered with fixed spheres.

"If the ground is covered with fixed spheres then the cluster can roll on the ground" (the
model's description): ``Floor.rough()`` lays one layer of spheres of ``radius`` on the ground
(centres at z = radius), no two centres closer than ``spacing`` (default a diameter: touching
allowed), at random positions until no more fit: random sequential adsorption, continued to
jamming by putting a sphere in every hole still wide enough (at the centre of its widest empty
circle, a circumcentre of three neighbours) after the random attempts. The positions come
from the run's seed through a stream of their own (numpy's PCG64 seeded with the seed and
`FLOOR_STREAM`), so the particles' draws, and a flat run, are unchanged.

A particle sphere of radius R still reaches the sticky ground through a hole of the layer only
where no floor centre is within ``2 sqrt(R r)`` horizontally; in a jammed layer of touching
spheres every hole is narrower than the spacing, so for R >= r no particle touches the ground.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import MAX_LENGTH, MIN_RADIUS
from .errors import ConfigError
from .jit import njit
from .options_text import options_text, parse_options

KINDS = {"flat": (), "rough": ("radius", "spacing")}
FLOOR_STREAM = 0x666C6F6F72  # "floor": the key that separates the floor's stream from the run's
ATTEMPTS = 30
"""Random attempts per sphere the densest layer could hold, before the holes are filled."""


@dataclass(frozen=True)
class Floor:
    """``kind`` ``"flat"`` (the original's sticky ground) or ``"rough"`` (a random close layer of
    spheres of ``radius``, default the particles' largest sphere radius, centres at least
    ``spacing`` apart, default ``2 radius``)."""

    kind: str = "flat"
    radius: float | None = None
    spacing: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError("floor", self.kind, "flat or rough")
        if self.kind == "flat" and (self.radius is not None or self.spacing is not None):
            raise ConfigError("floor flat", "radius" if self.radius is not None else "spacing", "keys: no keys")
        if self.radius is not None and not (_is_number(self.radius) and MIN_RADIUS <= self.radius <= MAX_LENGTH):
            raise ConfigError("floor radius", self.radius, f"a radius in [{MIN_RADIUS:g}, {MAX_LENGTH:g}]")
        if self.spacing is not None and not (_is_number(self.spacing) and 0 < self.spacing <= MAX_LENGTH):
            raise ConfigError("floor spacing", self.spacing, f"a length in (0, {MAX_LENGTH:g}]")
        for key in ("radius", "spacing"):
            if getattr(self, key) is not None:
                object.__setattr__(self, key, float(getattr(self, key)))

    @classmethod
    def rough(cls, radius: float | None = None, spacing: float | None = None) -> "Floor":
        return cls("rough", radius, spacing)

    @classmethod
    def parse(cls, text: str) -> "Floor":
        """``flat`` or ``rough[:radius=r,spacing=s]``."""
        kind, values = parse_options(text, "floor", KINDS)
        return cls(kind, **values)

    def text(self) -> str:
        return options_text(self.kind, {"radius": self.radius, "spacing": self.spacing})

    def resolved(self, particle_radius: float) -> tuple[float, float]:
        """``(radius, spacing)`` with the defaults filled in, checked: a spacing below a
        diameter would make the floor's spheres overlap."""
        radius = particle_radius if self.radius is None else self.radius
        spacing = 2 * radius if self.spacing is None else self.spacing
        if spacing < 2 * radius:
            raise ConfigError("floor spacing", spacing, f"at least the floor spheres' diameter {2 * radius:g}")
        return radius, spacing

    @staticmethod
    def most_spheres(area: float, spacing: float) -> int:
        """An upper bound of the spheres a layer of ``spacing`` holds on ``area`` (the
        hexagonal layer's count, plus a row's worth): for the memory check before building."""
        return int(area / (math.sqrt(3) / 2 * spacing**2) * 1.05) + 16

    def spheres(self, radius: float, spacing: float, box: tuple[float, float], region: np.ndarray,
                seed: int) -> tuple[np.ndarray, np.ndarray]:
        """The layer ``(centres (M, 3), radii (M,))`` on the cell ``box``, from ``seed``: centres
        in ``region`` (`sdbd.container.NO_REGION`, the whole cell, or `Container.region`)."""
        lx, ly = box
        stream = np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), FLOOR_STREAM])))
        room = Floor.most_spheres(lx * ly, spacing)
        candidates = stream.random((ATTEMPTS * room, 2)) * (lx, ly)
        cells_x, cells_y = max(1, int(lx // spacing)), max(1, int(ly // spacing))
        accepted = _adsorb(np.ascontiguousarray(candidates), np.asarray(region, dtype=np.float64), float(spacing),
                           float(lx), float(ly), cells_x, cells_y, room)
        centres = np.column_stack([accepted, np.full(len(accepted), radius)])
        return centres, np.full(len(accepted), radius)


@njit(cache=True)
def _in_region(x, y, region):
    """Whether (x, y) lies in ``region`` (`sdbd.container.Container.region`)."""
    if region[0] == 0.0:
        return True
    dx, dy = abs(x - region[1]), abs(y - region[2])
    if region[0] == 1.0:
        return dx * dx + dy * dy <= region[3] * region[3]
    qx, qy = max(dx - region[3], 0.0), max(dy - region[4], 0.0)
    return qx * qx + qy * qy <= region[5] * region[5]


@njit(cache=True)
def _free(x, y, kept, head, nxt, spacing, lx, ly, cells_x, cells_y):
    """Whether (x, y) is at least ``spacing`` from every kept centre (minimum image)."""
    ix = min(int(x / (lx / cells_x)), cells_x - 1)
    iy = min(int(y / (ly / cells_y)), cells_y - 1)
    limit = spacing * spacing
    for ox in range(-1, 2):
        cx = (ix + ox) % cells_x
        for oy in range(-1, 2):
            cy = (iy + oy) % cells_y
            j = head[cx, cy]
            while j >= 0:
                dx = x - kept[j, 0]
                dy = y - kept[j, 1]
                dx -= lx * np.rint(dx / lx)
                dy -= ly * np.rint(dy / ly)
                if dx * dx + dy * dy < limit:
                    return False
                j = nxt[j]
    return True


@njit(cache=True)
def _keep(x, y, kept, head, nxt, count, lx, ly, cells_x, cells_y):
    ix = min(int(x / (lx / cells_x)), cells_x - 1)
    iy = min(int(y / (ly / cells_y)), cells_y - 1)
    kept[count, 0] = x
    kept[count, 1] = y
    nxt[count] = head[ix, iy]
    head[ix, iy] = count


@njit(cache=True)
def _adsorb(candidates, region, spacing, lx, ly, cells_x, cells_y, room):
    """Random sequential adsorption in ``region``: the candidates (N, 2), in order, that are at least
    ``spacing`` from every one accepted before (minimum image in the periodic cell; a cell list
    of cells at least ``spacing`` wide); then, until none is left, every circumcentre of three
    accepted centres within two spacings of each other that is free (the widest empty circle of a
    hole is centred on one: when none is free, no further centre fits anywhere)."""
    head = np.full((cells_x, cells_y), -1, dtype=np.int64)
    nxt = np.empty(room, dtype=np.int64)
    kept = np.empty((room, 2))
    count = 0
    for n in range(len(candidates)):
        x, y = candidates[n, 0], candidates[n, 1]
        if count < room and _in_region(x, y, region) and _free(x, y, kept, head, nxt, spacing, lx, ly, cells_x, cells_y):
            _keep(x, y, kept, head, nxt, count, lx, ly, cells_x, cells_y)
            count += 1
    reach = 2.05 * spacing
    near = np.empty((64, 2))
    added = True
    while added and count < room:
        added = False
        for i in range(count):
            xi, yi = kept[i, 0], kept[i, 1]
            # the neighbours within `reach`, as offsets from i (minimum image), from 5 x 5 cells
            ix = min(int(xi / (lx / cells_x)), cells_x - 1)
            iy = min(int(yi / (ly / cells_y)), cells_y - 1)
            found = 0
            for ox in range(-2, 3):
                for oy in range(-2, 3):
                    j = head[(ix + ox) % cells_x, (iy + oy) % cells_y]
                    while j >= 0:
                        dx = kept[j, 0] - xi
                        dy = kept[j, 1] - yi
                        dx -= lx * np.rint(dx / lx)
                        dy -= ly * np.rint(dy / ly)
                        if j != i and dx * dx + dy * dy < reach * reach and found < 64:
                            duplicate = False
                            for m in range(found):
                                if near[m, 0] == dx and near[m, 1] == dy:
                                    duplicate = True
                            if not duplicate:
                                near[found, 0] = dx
                                near[found, 1] = dy
                                found += 1
                        j = nxt[j]
            for a in range(found):
                for b in range(a):
                    ax, ay, bx, by = near[a, 0], near[a, 1], near[b, 0], near[b, 1]
                    d = 2.0 * (ax * by - ay * bx)
                    if abs(d) < 1e-12 * spacing * spacing:
                        continue
                    aa, bb = ax * ax + ay * ay, bx * bx + by * by
                    cx = (by * aa - ay * bb) / d
                    cy = (ax * bb - bx * aa) / d
                    if cx * cx + cy * cy < spacing * spacing or cx * cx + cy * cy > reach * reach:
                        continue
                    x = xi + cx - lx * np.floor((xi + cx) / lx)
                    y = yi + cy - ly * np.floor((yi + cy) / ly)
                    if x >= lx:
                        x -= lx
                    if y >= ly:
                        y -= ly
                    if count < room and _in_region(x, y, region) and _free(x, y, kept, head, nxt, spacing, lx, ly, cells_x, cells_y):
                        _keep(x, y, kept, head, nxt, count, lx, ly, cells_x, cells_y)
                        count += 1
                        added = True
    return kept[:count].copy()


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) and math.isfinite(value)
