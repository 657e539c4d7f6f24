"""The shape library: the original's three shapes and the test particles of the field, by name.

Every library shape is built from spheres of the original's size (diameter 60, template radius
29.994) unless its geometry needs other radii (ellipsoids), centred so that its centre of mass is
at the origin, and jittered per particle like the original's spiky and cube particles (spec §9.1)
with a jitter of 1e-4 of its smallest sphere diameter. Spheres of rods, discs, ellipsoids,
tetrapods and helices overlap (spacing at most one sphere radius, so the surface ripples by at most
4 units = 7 % of the diameter); their centre of mass is known by symmetry or sampled
(`sdbd.voxels`) and given to the `Shape` explicitly.

A shape spec names a shape and its parameters: ``rod``, ``rod:aspect=4``, ``spiky:n=5``,
``trimer:overlap=0.3,angle=120``. `LIBRARY` lists every name with its parameters and their meaning.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .config import MAX_CLUSTER_SPHERES
from .errors import ConfigError
from .shapes import R_P, SPACING, Shape, _check_n
from .voxels import union_properties

DIAMETER = SPACING
"""Diameter of the library's spheres (the original's 60)."""
RELATIVE_JITTER = 1e-4
"""Jitter size per unit of the smallest sphere diameter (the original's 0.006 / 60)."""
CM_CELLS = 320
"""Voxels along the longest edge when a library shape's centre of mass is sampled."""


@dataclass(frozen=True)
class Parameter:
    """A shape parameter: its default, what it means, and the range its builder accepts
    (``lower``, ``upper``: bounds, None when open-ended; the meaning says which end is open)."""

    name: str
    default: float
    meaning: str
    integer: bool = False
    lower: float | None = None
    upper: float | None = None


@dataclass(frozen=True)
class Entry:
    """One library shape: its parameters and what it is."""

    name: str
    parameters: tuple[Parameter, ...]
    description: str


LIBRARY: dict[str, Entry] = {
    entry.name: entry
    for entry in (
        Entry("sphere", (), "one sphere of radius 30, not jittered (the original's particle 0)"),
        Entry("spiky", (Parameter("n", 3, "spheres per half-axis + 1", True, 1),),
              "hexapod of 6n-5 touching spheres (the original's particle 1)"),
        Entry("cube", (Parameter("n", 3, "spheres per edge, >= 2", True, 2),),
              "hollow cube shell of n^3-(n-2)^3 touching spheres (the original's particle 2)"),
        Entry("rod", (Parameter("aspect", 3.0, "length / diameter, >= 1", lower=1),
                      Parameter("spheres", 0, "spheres along the axis (0: spacing <= radius)", True, 0)),
              "spherocylinder of diameter 60: overlapping spheres on a line"),
        Entry("disc", (Parameter("aspect", 3.0, "diameter / thickness, >= 1", lower=1),),
              "coin of thickness 60 with a rounded rim: overlapping spheres on rings in a plane"),
        Entry("prolate", (Parameter("aspect", 2.0, "long / short semi-axis, > 1", lower=1),
                          Parameter("spacing", 0.35, "neighbour distance / local sphere radius, in [0.05, 2)", lower=0.05, upper=2)),
              "prolate spheroid, semi-axes 30 aspect, 30, 30: inscribed spheres on its axis"),
        Entry("oblate", (Parameter("aspect", 2.0, "long / short semi-axis, > 1", lower=1),
                         Parameter("spacing", 0.5, "neighbour distance / local sphere radius, in [0.05, 2)", lower=0.05, upper=2)),
              "oblate spheroid, semi-axes 30 aspect, 30 aspect, 30: inscribed spheres in its plane"),
        Entry("tetrapod", (Parameter("arm", 2.0, "centre-to-tip-sphere length in diameters, > 0", lower=0),),
              "four arms of overlapping spheres along the tetrahedral directions"),
        Entry("helix", (Parameter("turns", 2.0, "number of turns, > 0", lower=0),
                        Parameter("radius", 60.0, "radius of the coil's centre line, > 0", lower=0),
                        Parameter("pitch", 90.0, "rise per turn, > 0 (> 60: coils apart)", lower=0)),
              "helical spring (spiral) of overlapping spheres along a helix about z"),
        Entry("dimer", (Parameter("overlap", 0.5, "1 - centre distance / diameter, in [0, 1)", lower=0, upper=1),),
              "two spheres, centre distance 60 (1 - overlap)"),
        Entry("trimer", (Parameter("overlap", 0.5, "1 - centre distance / diameter, in [0, 1)", lower=0, upper=1),
                         Parameter("angle", 180.0, "angle between the two bonds, degrees, in (0, 180]", lower=0, upper=180)),
              "three spheres, the outer two bonded to the middle one (180: a line)"),
    )
}
ALIASES = {"0": "sphere", "1": "spiky", "2": "cube", "spherocylinder": "rod", "coin": "disc",
           "spiral": "helix", "hexapod": "spiky"}


def library_help() -> str:
    """The library's shapes and their parameters in one line, for ``--help`` texts:
    ``sphere, spiky (n), cube (n), rod (aspect, spheres), ...``."""
    return ", ".join(
        name + (f" ({', '.join(p.name for p in entry.parameters)})" if entry.parameters else "")
        for name, entry in LIBRARY.items())


def _jittered_shape(name: str, centres, radii, centre_of_mass=None) -> Shape:
    """A jittered library shape, jitter 1e-4 of its smallest sphere diameter."""
    radii = np.asarray(radii, dtype=np.float64)
    jitter_size = RELATIVE_JITTER * 2.0 * float(radii.min())
    if centre_of_mass is None:
        centre_of_mass = union_properties(centres, radii, CM_CELLS).centre_of_mass
    return Shape(name, centres, radii, True, centre_of_mass, jitter_size)


def _real(name: str, value, lower: float, upper: float = math.inf, *, open_lower=False, open_upper=True):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ConfigError(name, value, "a finite number")
    low_ok = value > lower if open_lower else value >= lower
    high_ok = value < upper if open_upper else value <= upper
    if not (low_ok and high_ok):
        left, right = "(" if open_lower else "[", ")" if open_upper else "]"
        raise ConfigError(name, value, f"a number in {left}{lower:g}, {upper:g}{right}")
    return float(value)


def _count(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
        raise ConfigError(name, value, "a whole number >= 0 (0: automatic)")
    return int(value)


def _even_ring(radius: float, spacing: float) -> int:
    """Spheres on a ring: even (so the ring is centrosymmetric), neighbours <= spacing apart."""
    return 2 * max(1, math.ceil(math.pi * radius / spacing))


def _rings(rho_max: float, spacing: float) -> np.ndarray:
    """(M, 2) centres on concentric rings up to ``rho_max``, ring and neighbour spacing <= spacing;
    the set is symmetric under (x, y) -> (-x, -y)."""
    points = [np.zeros((1, 2))]
    rings = math.ceil(rho_max / spacing - 1e-12)
    for m in range(1, rings + 1):
        rho = rho_max * m / rings
        count = _even_ring(rho, spacing)
        angle = 2 * math.pi * (np.arange(count) + 0.5 * (m % 2)) / count
        points.append(rho * np.column_stack([np.cos(angle), np.sin(angle)]))
    return np.concatenate(points)


def rod(aspect: float = 3.0, spheres: int = 0) -> Shape:
    """Spherocylinder of diameter 60 and length ``aspect`` x 60 along x: ``spheres`` overlapping
    spheres equally spaced (0: the fewest with spacing <= one radius)."""
    aspect = _real("aspect", aspect, 1.0)
    spheres = _count("spheres", spheres)
    span = DIAMETER * (aspect - 1.0)  # first to last centre
    if spheres == 0:
        spheres = 1 + math.ceil(span / (DIAMETER / 2) - 1e-12)
    if spheres == 1 and span > 0:
        raise ConfigError("spheres", spheres, "at least 2 for aspect > 1")
    x = np.linspace(-span / 2, span / 2, spheres)
    centres = np.column_stack([x, np.zeros(spheres), np.zeros(spheres)])
    return _jittered_shape("rod", centres, np.full(spheres, R_P), np.zeros(3))


def disc(aspect: float = 3.0) -> Shape:
    """Coin of thickness 60 and diameter ``aspect`` x 60 in the xy plane: spheres of diameter 60 on
    rings (spacing <= one radius); the rim is the rounded edge of the outer ring."""
    aspect = _real("aspect", aspect, 1.0)
    plane = _rings(DIAMETER / 2 * (aspect - 1.0), DIAMETER / 2)
    centres = np.column_stack([plane, np.zeros(len(plane))])
    return _jittered_shape("disc", centres, np.full(len(plane), R_P), np.zeros(3))


def _inscribed_positions(a: float, b: float, spacing: float, start: float) -> np.ndarray:
    """Distances from the centre, on the long axis (prolate) or in the equatorial plane (oblate),
    of the centres of inscribed spheres of a spheroid with semi-axes a > b: x = L sin(theta),
    L^2 = a^2 - b^2, theta evenly spaced from ``start`` to arcsin(L / a), so that neighbours are
    about ``spacing`` x the local radius b cos(theta) apart (denser towards the thin edge)."""
    length = math.sqrt(a * a - b * b)
    theta_max = math.asin(length / a)
    steps = math.ceil((theta_max - start) / (spacing * b / length) - 1e-12)
    return length * np.sin(np.linspace(start, theta_max, steps + 1))


def _inscribed_radii(distance: np.ndarray, a: float, b: float) -> np.ndarray:
    """Radius of the largest sphere inside the spheroid centred at ``distance`` from its centre
    (on the long axis of a prolate, in the plane of an oblate): b sqrt(1 - d^2 / (a^2 - b^2)),
    down to the edge's radius of curvature b^2 / a."""
    return b * np.sqrt(np.maximum(1.0 - distance**2 / (a * a - b * b), (b / a) ** 2))


def prolate(aspect: float = 2.0, spacing: float = 0.35) -> Shape:
    """Prolate spheroid with semi-axes 30 aspect (x), 30, 30, as its inscribed spheres centred on
    the long axis, ``spacing`` x their radius apart. The union approaches the spheroid from
    inside: 1.1 % under its volume for aspect 2 (13 spheres), 1.2 % for aspect 3 (21 spheres)
    (measured by `sdbd.voxels`, 240 voxels per length)."""
    aspect = _real("aspect", aspect, 1.0, open_lower=True)
    spacing = _real("spacing", spacing, 0.05, 2.0)
    b = DIAMETER / 2
    half = _inscribed_positions(aspect * b, b, spacing, 0.0)
    x = np.concatenate([-half[:0:-1], half])
    centres = np.column_stack([x, np.zeros(len(x)), np.zeros(len(x))])
    return _jittered_shape("prolate", centres, _inscribed_radii(x, aspect * b, b), np.zeros(3))


def oblate(aspect: float = 2.0, spacing: float = 0.5) -> Shape:
    """Oblate spheroid with semi-axes 30 aspect, 30 aspect, 30 (z), as inscribed spheres centred in
    its equatorial plane on rings, neighbours ``spacing`` x their radius apart: 3.4 % under its
    volume for aspect 2 (81 spheres), 1.6 % with spacing 0.35 (157 spheres)."""
    aspect = _real("aspect", aspect, 1.0, open_lower=True)
    spacing = _real("spacing", spacing, 0.05, 2.0)
    c = DIAMETER / 2
    a = aspect * c
    points = [np.zeros((1, 2))]
    rings = _inscribed_positions(a, c, spacing, 0.0)[1:]
    for m, (rho, radius) in enumerate(zip(rings, _inscribed_radii(rings, a, c)), start=1):
        count = _even_ring(rho, spacing * radius)
        angle = 2 * math.pi * (np.arange(count) + 0.5 * (m % 2)) / count
        points.append(rho * np.column_stack([np.cos(angle), np.sin(angle)]))
    plane = np.concatenate(points)
    radii = _inscribed_radii(np.sqrt((plane**2).sum(axis=1)), a, c)
    centres = np.column_stack([plane, np.zeros(len(plane))])
    return _jittered_shape("oblate", centres, radii, np.zeros(3))


def tetrapod(arm: float = 2.0) -> Shape:
    """A centre sphere and four arms along the tetrahedral directions (1,1,1), (1,-1,-1),
    (-1,1,-1), (-1,-1,1), each of overlapping spheres up to a tip sphere ``arm`` x 60 from the
    centre (spacing <= one radius); centre of mass at the centre by symmetry."""
    arm = _real("arm", arm, 0.0, open_lower=True)
    length = arm * DIAMETER
    beads = math.ceil(length / (DIAMETER / 2) - 1e-12)
    steps = length * np.arange(1, beads + 1) / beads
    directions = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) / math.sqrt(3.0)
    centres = np.concatenate([np.zeros((1, 3))] + [np.outer(steps, d) for d in directions])
    return _jittered_shape("tetrapod", centres, np.full(len(centres), R_P), np.zeros(3))


def helix(turns: float = 2.0, radius: float = 60.0, pitch: float = 90.0) -> Shape:
    """Helical spring about z: spheres of diameter 60 along (radius cos t, radius sin t,
    pitch t / 2 pi) for t in [-pi turns, pi turns], spacing <= one sphere radius along the
    curve; the centre of mass (on the x axis by the helix's two-fold symmetry) is sampled."""
    turns = _real("turns", turns, 0.0, open_lower=True)
    radius = _real("radius", radius, 0.0, open_lower=True)
    pitch = _real("pitch", pitch, 0.0, open_lower=True)
    length = turns * math.hypot(2 * math.pi * radius, pitch)
    spheres = 1 + math.ceil(length / (DIAMETER / 2) - 1e-12)
    t = np.linspace(-math.pi * turns, math.pi * turns, spheres)
    centres = np.column_stack([radius * np.cos(t), radius * np.sin(t), pitch * t / (2 * math.pi)])
    return _jittered_shape("helix", centres, np.full(spheres, R_P))


def dimer(overlap: float = 0.5) -> Shape:
    """Two spheres of diameter 60 on the x axis, centre distance 60 (1 - overlap)."""
    overlap = _real("overlap", overlap, 0.0, 1.0)
    half = DIAMETER * (1.0 - overlap) / 2
    centres = np.array([[-half, 0.0, 0.0], [half, 0.0, 0.0]])
    return _jittered_shape("dimer", centres, np.full(2, R_P), np.zeros(3))


def trimer(overlap: float = 0.5, angle: float = 180.0) -> Shape:
    """Three spheres of diameter 60: a middle one and two bonded to it at centre distance
    60 (1 - overlap), the bonds ``angle`` degrees apart in the xy plane (180: a straight
    chain along x; the centre of mass of a bent one is sampled)."""
    overlap = _real("overlap", overlap, 0.0, 1.0)
    angle = _real("angle", angle, 0.0, 180.0, open_lower=True, open_upper=False)
    d = DIAMETER * (1.0 - overlap)
    half = math.radians(angle) / 2
    s, c = math.sin(half), (0.0 if angle == 180.0 else math.cos(half))
    centres = np.array([[-d * s, -d * c, 0.0], [0.0, 0.0, 0.0], [d * s, -d * c, 0.0]])
    cm = np.zeros(3) if angle == 180.0 else None
    return _jittered_shape("trimer", centres, np.full(3, R_P), cm)


_BUILDERS = {
    "sphere": lambda: Shape.sphere(),
    "spiky": lambda n: Shape.spiky(n),
    "cube": lambda n: Shape.cube(n),
    "rod": rod, "disc": disc, "prolate": prolate, "oblate": oblate, "tetrapod": tetrapod,
    "helix": helix, "dimer": dimer, "trimer": trimer,
}


def parse_spec(spec: str) -> tuple[str, dict[str, str]]:
    """``"NAME:key=value,key=value"`` -> (name, {key: value text}); names in lower case."""
    text = str(spec).strip()
    name, _, rest = text.partition(":")
    values: dict[str, str] = {}
    for item in filter(None, (part.strip() for part in rest.split(","))):
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise ConfigError("shape", spec, "NAME or NAME:key=value,key=value (e.g. rod:aspect=4)")
        values[key.strip().lower()] = value.strip()
    return name.strip().lower(), values


def _number(key: str, text, integer: bool):
    if not isinstance(text, str):
        return text
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(key, text, "a whole number" if integer else "a number") from None
    if integer:
        if not value.is_integer():
            raise ConfigError(key, text, "a whole number")
        return int(value)
    return value


def build(spec: str | int, n: int = 3, parameters: dict | None = None) -> Shape:
    """The shape of a spec (see the module docstring); ``n`` is the size parameter of spiky and
    cube unless the spec sets ``n``; ``parameters`` override the spec's."""
    is_code = isinstance(spec, numbers.Integral) and not isinstance(spec, bool)
    name, values = parse_spec(str(spec))
    values.update(parameters or {})
    if is_code or name.lstrip("-").isdigit():
        if name not in ("0", "1", "2") or values:
            raise ConfigError("particle", spec, "0 (sphere), 1 (spiky) or 2 (cube)")
    name = ALIASES.get(name, name)
    if name not in LIBRARY:
        raise ConfigError("shape", spec, "one of " + ", ".join(LIBRARY))
    entry = LIBRARY[name]
    known = {p.name: p for p in entry.parameters}
    unknown = sorted(set(values) - set(known))
    if unknown:
        allowed = ", ".join(known) if known else "no parameters"
        raise ConfigError(f"shape {name}", unknown[0], f"parameters: {allowed}")
    n = _check_n(_number("n", values.pop("n", n), True))
    arguments = {key: _number(key, value, known[key].integer) for key, value in values.items()}
    if name in ("spiky", "cube"):
        spheres = 6 * n - 5 if name == "spiky" else n**3 - max(n - 2, 0) ** 3
        if spheres > MAX_CLUSTER_SPHERES:
            raise ConfigError(
                "n", n, f"a size with at most {MAX_CLUSTER_SPHERES} spheres per particle ({name} n = {n} has {spheres})"
            )
        return _BUILDERS[name](n)
    return _cached(name, tuple(sorted(arguments.items())))


@lru_cache(maxsize=64)
def _cached(name: str, arguments: tuple) -> Shape:
    return _BUILDERS[name](**dict(arguments))
