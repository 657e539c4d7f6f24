"""Where particles are dropped: the `Source` of a run and the `DropRegion` it makes in a cell.

The original draws a drop position uniform over the cell, x then y (spec §9.2), and puts the
particle's reference point there. Every source keeps those two draws, in that order, and maps
the point they give, ``(u, v) = (ddx / Lx, ddy / Ly)`` in [0, 1)^2, onto its region, where the
particle's centre of mass is put: so the stream, and every particle's shape and orientation, are
the same whatever the source, and ``uniform`` in an open cell is the original's run exactly.

* ``uniform``: the whole cell (the original's rule: the reference point), or, in a container,
  its opening less the particle's extent, so that the whole particle starts inside;
* ``point:x=X,y=Y``: every centre of mass over (X, Y) (the second draw unused);
* ``disc:x=X,y=Y,radius=R``: uniform over the disc (radius R sqrt(u), angle 2 pi v);
* ``rect:x0=..,y0=..,x1=..,y1=..``: uniform over the rectangle;
* ``line:x0=..,y0=..,x1=..,y1=..``: uniform along the segment (u; v unused).

Coordinates are the cell's ([0, Lx] x [0, Ly]). A point source drops each particle exactly over
the one before: a sphere that lands on a sphere's apex has no rolling direction, and the model
nudges the fixed sphere by a random 6e-9 (spec §7.1), which decides where it rolls (README,
"Containers, rough floors and sources"; a small disc avoids it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import MAX_LENGTH
from .errors import ConfigError
from .options_text import options_text, parse_options

KINDS = {
    "uniform": (),
    "point": ("x", "y"),
    "disc": ("x", "y", "radius"),
    "rect": ("x0", "y0", "x1", "y1"),
    "line": ("x0", "y0", "x1", "y1"),
}


@dataclass(frozen=True)
class Source:
    """A drop source: ``kind`` and its parameters (see the module docstring)."""

    kind: str = "uniform"
    x: float | None = None
    y: float | None = None
    radius: float | None = None
    x0: float | None = None
    y0: float | None = None
    x1: float | None = None
    y1: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError("source", self.kind, "one of " + ", ".join(KINDS))
        keys = KINDS[self.kind]
        for key in ("x", "y", "radius", "x0", "y0", "x1", "y1"):
            value = getattr(self, key)
            if key in keys and value is None:
                raise ConfigError(f"source {self.kind}", f"no {key}", f"{self.kind}:" + ",".join(f"{k}=..." for k in keys))
            if key not in keys and value is not None:
                raise ConfigError(f"source {self.kind}", key, "keys: " + (", ".join(keys) or "no keys"))
            if value is not None:
                if not (isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
                        and math.isfinite(value) and abs(value) <= MAX_LENGTH):
                    raise ConfigError(f"source {key}", value, f"a number in [-{MAX_LENGTH:g}, {MAX_LENGTH:g}]")
                object.__setattr__(self, key, float(value))
        if self.kind == "disc" and not self.radius > 0:
            raise ConfigError("source radius", self.radius, "a radius > 0 (a point source is point:x=..,y=..)")
        if self.kind in ("rect", "line") and (self.x0, self.y0) == (self.x1, self.y1):
            raise ConfigError(f"source {self.kind}", self.text(), "two different corners or ends")

    @classmethod
    def parse(cls, text: str) -> "Source":
        """``uniform``, ``point:x=X,y=Y``, ``disc:x=X,y=Y,radius=R``, ``rect:x0=..,y0=..,x1=..,y1=..``
        or ``line:x0=..,y0=..,x1=..,y1=..``."""
        kind, values = parse_options(text, "source", KINDS)
        return cls(kind, **values)

    def text(self) -> str:
        return options_text(self.kind, {key: getattr(self, key) for key in KINDS[self.kind]})

    def outline(self) -> np.ndarray:
        """Points whose convex hull is the region (a disc by 64 points on its circle)."""
        if self.kind == "point":
            return np.array([[self.x, self.y]])
        if self.kind == "disc":
            angle = np.linspace(0, 2 * np.pi, 64, endpoint=False)
            return np.column_stack([self.x + self.radius * np.cos(angle), self.y + self.radius * np.sin(angle)])
        if self.kind == "rect":
            return np.array([[self.x0, self.y0], [self.x1, self.y0], [self.x1, self.y1], [self.x0, self.y1]])
        return np.array([[self.x0, self.y0], [self.x1, self.y1]])


class DropRegion:
    """A source made concrete in a cell (and a container): `place` maps the original's uniform
    drop points onto the region of centres of mass.

    Parameters
    ----------
    source : the `Source` (``uniform`` only with a container: the open cell's uniform drop is the
        original's and needs no region).
    box : the cell's periods.
    container, wall_radius : the container (or None) and its walls' sphere radius.
    extent : the particles' largest extent: in a container every centre of mass must be at
        least this far inside the inner surface.
    """

    def __init__(self, source: Source, box: tuple[float, float], container=None, wall_radius: float = 0.0,
                 extent: float = 0.0) -> None:
        self.source = source
        self.box = (float(box[0]), float(box[1]))
        self.container = container
        self.wall_radius = float(wall_radius)
        self.extent = float(extent)
        lx, ly = self.box
        centre = (lx / 2, ly / 2)
        self.centre = centre
        if source.kind == "uniform":
            if container is None:
                raise ValueError("a uniform source in an open cell is the original's drop, no region")
            a, b = container.half_widths()
            margin = max(self.extent, self.wall_radius) if container.kind == "box" else self.extent
            if min(a, b) <= margin:
                raise ConfigError(
                    "container", container.text(),
                    f"an opening wider than the particle: its inner half width must exceed the particle's extent {self.extent:g}",
                )
            self._half = (a - margin, b - margin)
            return
        outline = source.outline()
        if container is None:
            outside = (outline[:, 0] < 0) | (outline[:, 0] > lx) | (outline[:, 1] < 0) | (outline[:, 1] > ly)
            if outside.any():
                raise ConfigError("source", source.text(), f"a region inside the cell [0, {lx:g}] x [0, {ly:g}]")
        elif not container.inside(outline, centre, self.extent, self.wall_radius).all():
            raise ConfigError(
                "source", source.text(),
                f"a region inside the container {container.text()} (centred at {centre[0]:g}, {centre[1]:g}) by at "
                f"least the particle's extent {self.extent:g}, so that the whole particle starts inside",
            )

    def place(self, ddx, ddy) -> tuple[np.ndarray, np.ndarray]:
        """The centres of mass (x, y) for the original's drop points (ddx, ddy) (arrays or numbers)."""
        lx, ly = self.box
        u = np.asarray(ddx, dtype=np.float64) / lx
        v = np.asarray(ddy, dtype=np.float64) / ly
        s = self.source
        if s.kind == "uniform":
            if self.container.kind == "cylinder":
                r, angle = self._half[0] * np.sqrt(u), 2 * np.pi * v
                return self.centre[0] + r * np.cos(angle), self.centre[1] + r * np.sin(angle)
            return (self.centre[0] + self._half[0] * (2 * u - 1), self.centre[1] + self._half[1] * (2 * v - 1))
        if s.kind == "point":
            return np.full_like(u, s.x), np.full_like(v, s.y)
        if s.kind == "disc":
            r, angle = s.radius * np.sqrt(u), 2 * np.pi * v
            return s.x + r * np.cos(angle), s.y + r * np.sin(angle)
        if s.kind == "rect":
            return s.x0 + (s.x1 - s.x0) * u, s.y0 + (s.y1 - s.y0) * v
        return s.x0 + (s.x1 - s.x0) * u, s.y0 + (s.y1 - s.y0) * u


def region_of(source: Source | None, box, container=None, wall_radius: float = 0.0, extent: float = 0.0) -> DropRegion | None:
    """The `DropRegion` of a run, None for the original's uniform drop over an open cell."""
    source = source or Source()
    if source.kind == "uniform" and container is None:
        return None
    return DropRegion(source, box, container, wall_radius, extent)
