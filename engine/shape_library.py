"""The shape library: the original's three shapes and the test particles of the field, by name.

Each named shape has its constructor here (``spiky(3)``, ``rod(aspect=4)``; the original's
``sphere()``, ``spiky(n)`` and ``cube(n)`` give the reference's own particles) and its spec
(``Shape.from_name("rod:aspect=4")``, `build`).

Every library shape is built from spheres of the original's size (diameter 60, template radius
29.994) unless its geometry needs other radii (ellipsoids), centred so that its centre of mass is
at the origin, and jittered per particle like the original's spiky and cube particles (spec §9.1)
with a jitter of 1e-4 of its smallest sphere diameter. Spheres of rods, discs, ellipsoids,
tetrapods and helices overlap (spacing at most one sphere radius, so the surface ripples by at most
4 units = 7 % of the diameter); their centre of mass is known by symmetry or sampled
(`sdbd.voxels`) and given to the `Shape` explicitly.

A shape spec names a shape and its parameters: ``rod``, ``rod:aspect=4``, ``spiky:n=5``,
``trimer:overlap=0.3,angle=120``. `LIBRARY` lists every name with its parameters as data (name,
default, meaning, the values allowed), from which the constructors check their arguments and the
command's help and the app's fields can be made.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .config import MAX_CLUSTER_SPHERES
from .errors import ConfigError
from .shapes import EPS_SHAPE, Shape
from .voxels import union_properties

SPACING = 60.0
"""Distance of neighbouring ideal centres (one diameter) in spiky and cube particles."""
SPHERE_RADIUS = 30.0
"""Radius of the single-sphere particle (no jitter)."""
R_P = SPHERE_RADIUS - EPS_SHAPE
"""Template radius of jittered spheres: a generated radius is ``R_P - EPS_SHAPE * u``."""
DIAMETER = SPACING
"""Diameter of the library's spheres (the original's 60)."""
RELATIVE_JITTER = 1e-4
"""Jitter size per unit of the smallest sphere diameter (the original's 0.006 / 60)."""
CM_CELLS = 320
"""Voxels along the longest edge when a library shape's centre of mass is sampled."""


@dataclass(frozen=True)
class Parameter:
    """A parameter of a library shape: its name, default and meaning, and the values allowed
    (whole numbers from ``low`` on, or numbers between ``low`` and ``high``, each end open or
    closed)."""

    name: str
    default: float
    meaning: str
    integer: bool = False
    low: float = -math.inf
    high: float = math.inf
    open_low: bool = False
    open_high: bool = True
    zero: str = ""  # what 0 means, for a whole number whose 0 is special

    @property
    def allowed(self) -> str:
        """The values allowed, as an error says them: ``a number in [1, inf)``."""
        if self.integer:
            return f"a whole number >= {self.low:g}" + (f" (0: {self.zero})" if self.zero else " is allowed")
        left, right = "(" if self.open_low else "[", ")" if self.open_high else "]"
        return f"a number in {left}{self.low:g}, {self.high:g}{right}"

    def check(self, value) -> float | int:
        """``value`` as an int or a float when it is allowed, else a `ConfigError` naming the
        parameter."""
        if self.integer:
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < self.low:
                raise ConfigError(self.name, value, self.allowed)
            return int(value)
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
            raise ConfigError(self.name, value, "a finite number")
        above = value > self.low if self.open_low else value >= self.low
        below = value < self.high if self.open_high else value <= self.high
        if not (above and below):
            raise ConfigError(self.name, value, self.allowed)
        return float(value)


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
        Entry("spiky", (Parameter("n", 3, "spheres per half-axis + 1", True, low=1),),
              "hexapod of 6n-5 touching spheres (the original's particle 1)"),
        Entry("cube", (Parameter("n", 3, "spheres per edge", True, low=2),),
              "hollow cube shell of n^3-(n-2)^3 touching spheres (the original's particle 2)"),
        Entry("rod", (Parameter("aspect", 3.0, "length / diameter", low=1.0),
                      Parameter("spheres", 0, "spheres along the axis (0: spacing <= radius)", True, low=0,
                                zero="automatic")),
              "spherocylinder of diameter 60: overlapping spheres on a line"),
        Entry("disc", (Parameter("aspect", 3.0, "diameter / thickness", low=1.0),),
              "coin of thickness 60 with a rounded rim: overlapping spheres on rings in a plane"),
        Entry("prolate", (Parameter("aspect", 2.0, "long / short semi-axis", low=1.0, open_low=True),
                          Parameter("spacing", 0.35, "neighbour distance / local sphere radius", low=0.05, high=2.0)),
              "prolate spheroid, semi-axes 30 aspect, 30, 30: inscribed spheres on its axis"),
        Entry("oblate", (Parameter("aspect", 2.0, "long / short semi-axis", low=1.0, open_low=True),
                         Parameter("spacing", 0.5, "neighbour distance / local sphere radius", low=0.05, high=2.0)),
              "oblate spheroid, semi-axes 30 aspect, 30 aspect, 30: inscribed spheres in its plane"),
        Entry("tetrapod", (Parameter("arm", 2.0, "centre-to-tip-sphere length in diameters", low=0.0, open_low=True),),
              "four arms of overlapping spheres along the tetrahedral directions"),
        Entry("helix", (Parameter("turns", 2.0, "number of turns", low=0.0, open_low=True),
                        Parameter("radius", 60.0, "radius of the coil's centre line", low=0.0, open_low=True),
                        Parameter("pitch", 90.0, "rise per turn (> 60: coils apart)", low=0.0, open_low=True)),
              "helical spring (spiral) of overlapping spheres along a helix about z"),
        Entry("dimer", (Parameter("overlap", 0.5, "1 - centre distance / diameter", low=0.0, high=1.0),),
              "two spheres, centre distance 60 (1 - overlap)"),
        Entry("trimer", (Parameter("overlap", 0.5, "1 - centre distance / diameter", low=0.0, high=1.0),
                         Parameter("angle", 180.0, "angle between the two bonds, degrees", low=0.0, high=180.0,
                                   open_low=True, open_high=False)),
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


def _checked(name: str, *values) -> tuple:
    """The arguments of the constructor of shape ``name``, each checked by its `Parameter`."""
    return tuple(parameter.check(value) for parameter, value in zip(LIBRARY[name].parameters, values))


def _check_n(n: object) -> int:
    """The size parameter ``n`` that `build` takes for every shape (spiky and cube use it)."""
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
        raise ConfigError("n", n, "a whole number >= 1 is allowed")
    return int(n)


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


def sphere() -> Shape:
    """Particle 0: one sphere of radius 30 exactly, never jittered."""
    return Shape("sphere", np.zeros((1, 3)), np.array([SPHERE_RADIUS]), jitter=False)


def spiky(n: int = 3) -> Shape:
    """Particle 1, the hexapod: a centre sphere and n-1 spheres on each half-axis (6n-5 in all).

    Order: the +x arm starting with the centre sphere (distances 0, 60, ..., 60(n-1)), then the
    -x, +y, -y, +z, -z arms (distances 60, ..., 60(n-1)), each outward.
    """
    (n,) = _checked("spiky", n)
    steps = SPACING * np.arange(1, n)
    centres = [np.zeros((1, 3))]
    for axis, sign in ((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0), (2, 1.0), (2, -1.0)):
        arm = np.zeros((n - 1, 3))
        arm[:, axis] = sign * steps
        centres.append(arm)
    centres_array = np.concatenate(centres)
    return Shape("spiky", centres_array, np.full(len(centres_array), R_P), jitter=True)


def cube(n: int = 3) -> Shape:
    """Particle 2: the hollow cube shell of n spheres per edge (n^3 - (n-2)^3 spheres), n >= 2.

    Lattice points 60*(i, j, k) with a corner at the origin, in the order: face z = 0 (i outer,
    j inner), face z = 60(n-1), face y = 0 (x index i outer, inner z rows j = 1..n-2), face
    y = 60(n-1), face x = 0 (inner y outer, inner z inner), face x = 60(n-1).
    """
    (n,) = _checked("cube", n)
    last, full, inner = n - 1, range(n), range(1, n - 1)
    points = [(i, j, k) for k in (0, last) for i in full for j in full]
    points += [(i, y, j) for y in (0, last) for i in full for j in inner]
    points += [(x, i, j) for x in (0, last) for i in inner for j in inner]
    centres = SPACING * np.array(points, dtype=np.float64)
    return Shape("cube", centres, np.full(len(centres), R_P), jitter=True)


def rod(aspect: float = 3.0, spheres: int = 0) -> Shape:
    """Spherocylinder of diameter 60 and length ``aspect`` x 60 along x: ``spheres`` overlapping
    spheres equally spaced (0: the fewest with spacing <= one radius)."""
    aspect, spheres = _checked("rod", aspect, spheres)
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
    (aspect,) = _checked("disc", aspect)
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
    aspect, spacing = _checked("prolate", aspect, spacing)
    b = DIAMETER / 2
    half = _inscribed_positions(aspect * b, b, spacing, 0.0)
    x = np.concatenate([-half[:0:-1], half])
    centres = np.column_stack([x, np.zeros(len(x)), np.zeros(len(x))])
    return _jittered_shape("prolate", centres, _inscribed_radii(x, aspect * b, b), np.zeros(3))


def oblate(aspect: float = 2.0, spacing: float = 0.5) -> Shape:
    """Oblate spheroid with semi-axes 30 aspect, 30 aspect, 30 (z), as inscribed spheres centred in
    its equatorial plane on rings, neighbours ``spacing`` x their radius apart: 3.4 % under its
    volume for aspect 2 (81 spheres), 1.6 % with spacing 0.35 (157 spheres)."""
    aspect, spacing = _checked("oblate", aspect, spacing)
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
    (arm,) = _checked("tetrapod", arm)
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
    turns, radius, pitch = _checked("helix", turns, radius, pitch)
    length = turns * math.hypot(2 * math.pi * radius, pitch)
    spheres = 1 + math.ceil(length / (DIAMETER / 2) - 1e-12)
    t = np.linspace(-math.pi * turns, math.pi * turns, spheres)
    centres = np.column_stack([radius * np.cos(t), radius * np.sin(t), pitch * t / (2 * math.pi)])
    return _jittered_shape("helix", centres, np.full(spheres, R_P))


def dimer(overlap: float = 0.5) -> Shape:
    """Two spheres of diameter 60 on the x axis, centre distance 60 (1 - overlap)."""
    (overlap,) = _checked("dimer", overlap)
    half = DIAMETER * (1.0 - overlap) / 2
    centres = np.array([[-half, 0.0, 0.0], [half, 0.0, 0.0]])
    return _jittered_shape("dimer", centres, np.full(2, R_P), np.zeros(3))


def trimer(overlap: float = 0.5, angle: float = 180.0) -> Shape:
    """Three spheres of diameter 60: a middle one and two bonded to it at centre distance
    60 (1 - overlap), the bonds ``angle`` degrees apart in the xy plane (180: a straight
    chain along x; the centre of mass of a bent one is sampled)."""
    overlap, angle = _checked("trimer", overlap, angle)
    d = DIAMETER * (1.0 - overlap)
    half = math.radians(angle) / 2
    s, c = math.sin(half), (0.0 if angle == 180.0 else math.cos(half))
    centres = np.array([[-d * s, -d * c, 0.0], [0.0, 0.0, 0.0], [d * s, -d * c, 0.0]])
    cm = np.zeros(3) if angle == 180.0 else None
    return _jittered_shape("trimer", centres, np.full(3, R_P), cm)


_BUILDERS = {
    "sphere": sphere, "spiky": spiky, "cube": cube, "rod": rod, "disc": disc, "prolate": prolate, "oblate": oblate, "tetrapod": tetrapod,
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
