"""Particle templates (spec §9.1) and the per-particle perturbation drawn from the random stream.

A `Shape` is the ideal cluster: sphere centres in generation order with the shape's reference
point (the first sphere of sphere/spiky, the corner of the cube) at the origin, and radii. Spiky and
cube particles are *jittered*: every generated particle gets fresh independent centre shifts and
radii (`generate`), which removes the exact symmetries that would otherwise cause endless sequences
of tiny descending events. The sphere order and the draw order are those of the reference, so the
same stream gives the reference's own particles.

The named shapes, the original's three and the library's rods, discs, ellipsoids, tetrapods,
helices, dimers and trimers, are built in `sdbd.shape_library` (by their spec: `Shape.from_name`),
shapes from triangle meshes in `sdbd.mesh`; all of them are jittered the same way, with a jitter
size proportional to their spheres (`Shape.jitter_size`). A cluster of your own is a `Shape`
itself, `Shape.custom` or `Shape.from_file`.
"""

from __future__ import annotations

import math
import numbers
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import CLUSTER_FILE_BYTES, MAX_CLUSTER_SPHERES, MAX_LENGTH, MIN_RADIUS
from .errors import ConfigError
from .jit import njit
from .neighbours import near_pairs
from .packing import Packing
from .random_stream import symmetric, uniform
from .reading import read_text

EPS_SHAPE = 60 * 1e-4
"""Jitter size: centre shifts in [-eps, eps) per axis, radius shrink in [0, eps)."""
OVERLAP_TOLERANCE = 1e-9
"""Two spheres of a shape overlap when their centres are closer than ``R_i + R_j - this``."""

ALL_PAIRS_SPHERES = 1000
"""Clusters up to this size are checked pair by pair in numpy (~30 ms at 1000 spheres); larger
ones through the cell list of `sdbd.neighbours.near_pairs`, whose kernel costs seconds to compile
on a fresh machine."""

_DIRECTIVES = {"centre_of_mass": 3, "jitter": 1}
"""Comment directives of a shape file and their number of values (`Shape.from_file`)."""


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=np.float64)  # a private copy
    array.setflags(write=False)
    return array


def _first_overlap(
    centres: np.ndarray, radii: np.ndarray, jitter: bool, jitter_size: float = EPS_SHAPE
) -> tuple[int, int] | None:
    """First pair (i, j), i < j, whose spheres overlap, or could overlap after jitter; else None.

    With jitter a pair must stay apart for every shift in the cube [-eps, eps)^3 of both centres:
    along the unit line of centres u the centres can approach by at most 2*eps*|u|_1 (exactly 2*eps
    for axis-aligned neighbours, where the reference's own shapes reach exact touching). The
    candidates of clusters above `ALL_PAIRS_SPHERES` come from a cell list
    (`sdbd.neighbours.near_pairs`: O(K) for spheres that do not overlap), so even the largest
    clusters are checked in well under a second.
    """
    if len(radii) < 2:
        return None
    if len(radii) <= ALL_PAIRS_SPHERES:
        return _first_overlap_of_all_pairs(centres, radii, jitter, jitter_size)
    return _first_overlap_by_cells(centres, radii, jitter, jitter_size)


def _first_overlap_by_cells(
    centres: np.ndarray, radii: np.ndarray, jitter: bool, jitter_size: float = EPS_SHAPE
) -> tuple[int, int] | None:
    """`_first_overlap` with candidates from `sdbd.neighbours.near_pairs`, each tested exactly."""
    reach = 2.0 * math.sqrt(3.0) * jitter_size if jitter else 0.0  # the largest approach, |u|_1 <= sqrt(3)
    low = centres.min(axis=0)
    span = centres.max(axis=0) - low + 4.0 * float(radii.max()) + 1.0
    packing = Packing(centres - low * [1.0, 1.0, 0.0], radii, np.zeros(len(radii), np.int64),
                      (float(2.0 * span[0]), float(2.0 * span[1])))  # wide: no periodic image is near
    near = near_pairs(packing, reach - OVERLAP_TOLERANCE + 1e-9)  # a superset; checked below
    if not near.listed:  # more close pairs than a valid cluster has: massive overlaps
        return _first_overlap_of_all_pairs(centres, radii, jitter, jitter_size)
    for i, j in sorted(zip(near.i.tolist(), near.j.tolist())):
        if _pair_overlaps(centres, radii, jitter, i, j, jitter_size):
            return i, j
    return None


def _pair_overlaps(
    centres: np.ndarray, radii: np.ndarray, jitter: bool, i: int, j: int, jitter_size: float = EPS_SHAPE
) -> bool:
    delta = centres[j] - centres[i]
    distance = math.sqrt(float(delta[0] ** 2 + delta[1] ** 2 + delta[2] ** 2))
    gap = distance - (radii[i] + radii[j]) + OVERLAP_TOLERANCE
    if jitter and distance > 0:
        gap -= 2.0 * jitter_size * float(np.abs(delta).sum()) / distance
    return gap < 0


def _first_overlap_of_all_pairs(
    centres: np.ndarray, radii: np.ndarray, jitter: bool, jitter_size: float = EPS_SHAPE
) -> tuple[int, int] | None:
    """`_first_overlap` by comparing every pair (O(K^2), K <= MAX_CLUSTER_SPHERES)."""
    for i in range(len(radii) - 1):
        delta = centres[i + 1 :] - centres[i]
        distance = np.sqrt(np.einsum("ij,ij->i", delta, delta))
        gap = distance - (radii[i] + radii[i + 1 :]) + OVERLAP_TOLERANCE
        if jitter:
            with np.errstate(invalid="ignore", divide="ignore"):
                l1 = np.where(distance > 0, np.abs(delta).sum(axis=1) / distance, 0.0)
            gap = gap - 2.0 * jitter_size * l1
        bad = np.flatnonzero(gap < 0)
        if bad.size:
            return i, i + 1 + int(bad[0])
    return None


@dataclass(frozen=True, eq=False)
class Shape:
    """An ideal particle: K spheres in generation order, the reference point at the origin.

    Attributes
    ----------
    name : "sphere", "spiky", "cube", or the custom shape's name.
    centres : (K, 3) float64, ideal sphere centres (read-only copy).
    radii : (K,) float64, template radii (read-only copy).
    jitter : whether every generated particle gets fresh centre shifts and radii (`generate`).
    centre_of_mass : (3,) float64 or None; explicit centre of mass in the template frame, needed
        only when spheres overlap (the R^3-weighted mean is then not the centre of mass).
    jitter_size : the jitter's size eps: centre shifts in [-eps, eps) per axis, radius shrink in
        [0, eps); the original's 0.006 (1e-4 of the diameter 60) by default, 1e-4 of the smallest
        sphere diameter for library and mesh shapes.

    Construction validates the arrays (ConfigError naming "centres", "radii" or "centre_of_mass"):
    at least one sphere, finite centres, finite radii > 0, and, without an explicit centre of mass,
    no two spheres overlapping (for jittered shapes: not even after the largest possible jitter).
    """

    name: str
    centres: np.ndarray
    radii: np.ndarray
    jitter: bool = False
    centre_of_mass: np.ndarray | None = None
    jitter_size: float = EPS_SHAPE

    def __post_init__(self) -> None:
        centres = np.asarray(self.centres, dtype=np.float64)
        radii = np.asarray(self.radii, dtype=np.float64)
        if centres.ndim != 2 or centres.shape[1] != 3 or len(centres) == 0:
            raise ConfigError("centres", centres.shape, "a (K, 3) array with at least one sphere")
        if len(centres) > MAX_CLUSTER_SPHERES:
            raise ConfigError("spheres", len(centres), f"at most {MAX_CLUSTER_SPHERES} spheres per particle")
        if not (np.isfinite(centres).all() and (np.abs(centres) <= MAX_LENGTH).all()):
            raise ConfigError("centres", "a coordinate out of range", f"finite coordinates up to {MAX_LENGTH:g}")
        if radii.shape != (len(centres),):
            allowed = f"one radius per sphere, shape ({len(centres)},)"
            raise ConfigError("radii", radii.shape, allowed)
        in_range = np.isfinite(radii) & (radii >= MIN_RADIUS) & (radii <= MAX_LENGTH)
        if not in_range.all():
            bad = radii[~in_range][0]
            raise ConfigError("radii", float(bad), f"radii in [{MIN_RADIUS:g}, {MAX_LENGTH:g}] only")
        object.__setattr__(self, "centres", _readonly(centres))
        object.__setattr__(self, "radii", _readonly(radii))
        object.__setattr__(self, "jitter", bool(self.jitter))
        size = self.jitter_size
        if not (isinstance(size, numbers.Real) and math.isfinite(size) and size >= 0):
            raise ConfigError("jitter_size", size, "a finite number >= 0")
        if self.jitter and size >= 0.5 * float(radii.min()):
            raise ConfigError("jitter_size", size, f"less than half the smallest radius {radii.min():g}")
        object.__setattr__(self, "jitter_size", float(size))
        if self.centre_of_mass is not None:
            cm = np.asarray(self.centre_of_mass, dtype=np.float64)
            if cm.shape != (3,) or not np.isfinite(cm).all():
                raise ConfigError("centre_of_mass", self.centre_of_mass, "three finite numbers")
            object.__setattr__(self, "centre_of_mass", _readonly(cm))
        else:
            pair = _first_overlap(self.centres, self.radii, self.jitter, self.jitter_size)
            if pair is not None:
                raise ConfigError(
                    "centres",
                    f"spheres {pair[0]} and {pair[1]}",
                    "non-overlapping spheres"
                    + (f" (also after the jitter of {self.jitter_size:g} per axis)" if self.jitter else "")
                    + ", or give centre_of_mass explicitly",
                )

    # ---- derived quantities -------------------------------------------------------------------

    @property
    def max_radius(self) -> float:
        """Largest template radius (generated radii never exceed their template radius)."""
        return float(self.radii.max())

    @property
    def extent(self) -> float:
        """Upper bound of the distance of any sphere surface from the centre of mass, for every
        generated particle (the jitter moves a centre and the centre of mass by <= sqrt(3)*eps
        each).
        """
        cm = self.centre_of_mass_of(self.centres, self.radii)
        reach = np.linalg.norm(self.centres - cm, axis=1) + self.radii
        margin = 2.0 * math.sqrt(3.0) * self.jitter_size if self.jitter else 0.0
        return float(reach.max() + margin)

    def centre_of_mass_of(self, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """Centre of mass of this shape's spheres at ``centres`` (K, 3) with ``radii`` (K,).

        The R^3-weighted mean (valid for non-overlapping spheres), or the explicit
        ``centre_of_mass`` when the shape has one. Returns (3,) float64.
        """
        if self.centre_of_mass is not None:
            return np.array(self.centre_of_mass)
        weights = np.asarray(radii, dtype=np.float64) ** 3
        return weights @ np.asarray(centres, dtype=np.float64) / weights.sum()

    # ---- constructors (the named shapes are built in `sdbd.shape_library`) ----------------------

    @classmethod
    def custom(
        cls,
        centres: np.ndarray,
        radii: np.ndarray,
        centre_of_mass: np.ndarray | None = None,
        jitter: bool = False,
        name: str = "custom",
        jitter_size: float = EPS_SHAPE,
    ) -> "Shape":
        """A user shape: centres (K, 3) relative to its reference point (the drop puts the origin
        at the drop position), radii (K,).

        With ``jitter`` every generated particle shifts each centre like the built-in shapes and
        shrinks each template radius by ``0.006*u``, u uniform in [0, 1) (for the built-in template
        radius 29.994 this is exactly the reference's rule). Overlapping spheres need an explicit
        ``centre_of_mass`` (in the same frame); it is then not moved by the jitter.
        """
        return cls(name, centres, radii, jitter, centre_of_mass, jitter_size)

    @classmethod
    def from_file(
        cls,
        path: str | os.PathLike,
        centre_of_mass: np.ndarray | None = None,
        jitter: bool = False,
    ) -> "Shape":
        """A custom shape from a text file of lines ``x y z R`` ('#' starts a comment; blank lines
        are ignored), named after the file. Errors name the file and the offending line(s).

        Two comment lines are directives (``sdbd shape`` writes them for overlapping clusters):
        ``# centre_of_mass: X Y Z`` sets the centre of mass (overlapping spheres need it) and
        ``# jitter: EPS`` jitters every particle with that size (see `Shape.jitter_size`); the
        arguments, when given, win.
        """
        path = Path(path)
        text = read_text(path, "shape file", CLUSTER_FILE_BYTES).splitlines()
        rows: list[list[float]] = []
        line_numbers: list[int] = []
        directives: dict[str, np.ndarray] = {}
        for number, raw in enumerate(text, start=1):
            key, sep, value = raw.strip().lstrip("#").partition(":")
            if raw.strip().startswith("#") and sep and key.strip() in _DIRECTIVES:
                size = _DIRECTIVES[key.strip()]
                try:
                    numbers_ = np.array([float(v) for v in value.split()])
                except ValueError:
                    numbers_ = np.array([])
                if numbers_.shape != (size,) or not np.isfinite(numbers_).all():
                    where = f"shape file {path} line {number}"
                    raise ConfigError(where, raw, f"'# {key.strip()}:' and {size} finite number(s)")
                directives[key.strip()] = numbers_
            fields = raw.split("#", 1)[0].split()
            if not fields:
                continue
            where = f"shape file {path} line {number}"
            try:
                values = [float(field) for field in fields]
            except ValueError:
                values = []
            if len(values) != 4:
                raise ConfigError(where, raw, "four numbers 'x y z R' per line")
            if not all(math.isfinite(v) and abs(v) <= MAX_LENGTH for v in values) or values[3] < MIN_RADIUS:
                raise ConfigError(
                    where, raw, f"numbers up to {MAX_LENGTH:g} in size and a radius R >= {MIN_RADIUS:g}"
                )
            if len(rows) == MAX_CLUSTER_SPHERES:
                raise ConfigError(f"shape file {path}", f"more than {MAX_CLUSTER_SPHERES} spheres",
                                  f"at most {MAX_CLUSTER_SPHERES} spheres per particle")
            rows.append(values)
            line_numbers.append(number)
        if not rows:
            raise ConfigError(f"shape file {path}", "no spheres", "at least one line 'x y z R'")
        table = np.array(rows)
        if centre_of_mass is None and "centre_of_mass" in directives:
            centre_of_mass = directives["centre_of_mass"]
        jitter_size = EPS_SHAPE
        if "jitter" in directives:
            jitter, jitter_size = True, float(directives["jitter"][0])
        try:
            return cls(path.stem, table[:, :3], table[:, 3], jitter, centre_of_mass, jitter_size)
        except ConfigError as error:
            pair = _first_overlap(table[:, :3], table[:, 3], jitter, jitter_size)
            if error.parameter != "centres" or pair is None:
                raise
            lines = f"lines {line_numbers[pair[0]]} and {line_numbers[pair[1]]}"
            where = f"shape file {path} {lines}"
            raise ConfigError(where, "overlapping spheres", error.allowed) from None

    @classmethod
    def from_name(cls, name: str | int, n: int = 3, **parameters) -> "Shape":
        """A built-in or library shape by name, or by the original's particle code (0, 1, 2).

        ``name`` is a shape spec, ``NAME`` or ``NAME:key=value,key=value`` (e.g. ``rod:aspect=4``,
        ``spiky:n=5``); ``parameters`` add to or override the spec's. ``n`` is the size parameter
        of spiky and cube (a spec's ``n=`` wins) and is validated for every shape. The names are
        those of `sdbd.shape_library.LIBRARY` (sphere, spiky, cube, rod, disc, prolate, oblate,
        tetrapod, helix, dimer, trimer), whose functions build the same shapes from Python values
        (``spiky(5)``, ``rod(aspect=4)``). Errors are ConfigErrors naming "shape" or the parameter.
        """
        from .shape_library import build  # the library builds on this module, not the reverse

        return build(name, n, parameters)


@njit(cache=True, nogil=True)
def _jittered(
    centres: np.ndarray, radii: np.ndarray, eps: float, state: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per sphere in order: shifts drawn z, y, x (symmetric, times eps), then the radius."""
    count = len(radii)
    out_centres = np.empty((count, 3))
    out_radii = np.empty(count)
    for k in range(count):
        dz = eps * symmetric(state)
        dy = eps * symmetric(state)
        dx = eps * symmetric(state)
        out_centres[k, 0] = centres[k, 0] + dx
        out_centres[k, 1] = centres[k, 1] + dy
        out_centres[k, 2] = centres[k, 2] + dz
        out_radii[k] = radii[k] - eps * uniform(state)
    return out_centres, out_radii


def generate(shape: Shape, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One particle of ``shape`` with fresh perturbations drawn from the stream ``state`` (625,).

    Returns
    -------
    centres : (K, 3) float64, in the template frame (reference point at the origin).
    radii : (K,) float64.
    Unjittered shapes (the sphere) make no draws and return copies of the template.
    """
    if not shape.jitter:
        return np.array(shape.centres), np.array(shape.radii)
    return _jittered(shape.centres, shape.radii, shape.jitter_size, state)
