"""Size distributions and mixtures: which shape each particle has, and by what factor it is scaled.

A `Species` is a shape, its number fraction and optionally a `SizeDistribution` of the factor by
which each of its particles is scaled (centres and radii, the jitter included). The draws come
from the run's one random stream, per particle, *before* the original's draws and in this fixed
order:

1. the species: one uniform u, species i when F_{i-1} <= u < F_i (cumulative fractions), only
   when there are two species or more;
2. the size factor, only when the species has a distribution: ``uniform`` one uniform;
   ``normal`` and ``lognormal`` two uniforms per try (Box–Muller, u1 then u2), tried again while
   the factor lies outside [lower, upper]; ``table`` one uniform;
3. then the original's: shape jitter, drop position x, y, rotation (`sdbd.source`).

A run of one species without a size distribution therefore makes exactly the original's draws.
`SpeciesDraw` makes these draws in Python, `draw_species` the same ones (the same arithmetic, bit
for bit) in compiled code, for the blocks of particles of `sdbd.source`. All factors are bounded (`SizeDistribution.upper`), so the grid and the search radius can follow
the largest particle.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .config import SIZE_TABLE_BYTES, parse_number
from .errors import ConfigError
from .jit import helper
from .random_stream import symmetric, uniform
from .reading import read_text
from .shapes import Shape

KINDS = ("uniform", "normal", "lognormal", "table")
TAILS = 4.0
"""Normal and lognormal factors are kept within mean ± TAILS x spread (redrawn outside)."""
SMALLEST = 0.05
"""... and at least SMALLEST x mean."""
DEGENERATE_WINDOW = 16
"""A window [lower, upper] at most this many float spacings of the mean wide is taken as a point:
with a spread of 0 a lognormal factor is exp(log(mean)), which rounds off the mean (0.1, 3, 7)
and was tried for ever."""
FRACTION_TOLERANCE = 1e-6
"""Number fractions must sum to 1 within this."""


@dataclass(frozen=True)
class SizeDistribution:
    """The distribution of a particle's scale factor.

    ``uniform``, ``normal``, ``lognormal``: ``mean`` and ``spread`` (the standard deviation of the
    factor itself; a uniform factor lies in mean ± sqrt(3) spread). ``table``: factors
    ``sizes`` with number fractions ``fractions`` (summing to 1).
    """

    kind: str
    mean: float = 1.0
    spread: float = 0.0
    sizes: tuple[float, ...] = ()
    fractions: tuple[float, ...] = ()
    source: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError("size distribution", self.kind, "one of " + ", ".join(KINDS))
        if self.kind == "table":
            sizes = np.asarray(self.sizes, dtype=float)
            fractions = np.asarray(self.fractions, dtype=float)
            where = f"size table {self.source}" if self.source else "size table"
            if len(sizes) == 0 or sizes.shape != fractions.shape:
                raise ConfigError(where, "no rows", "lines 'size fraction'")
            if not (np.isfinite(sizes).all() and (sizes > 0).all()):
                raise ConfigError(where, float(sizes[~(np.isfinite(sizes) & (sizes > 0))][0]), "sizes > 0")
            if not (np.isfinite(fractions).all() and (fractions >= 0).all()):
                raise ConfigError(where, "a negative fraction", "fractions >= 0")
            if abs(fractions.sum() - 1.0) > FRACTION_TOLERANCE:
                raise ConfigError(where, f"fractions summing to {fractions.sum():.6g}", "fractions summing to 1")
            return
        for name, value in (("mean", self.mean), ("spread", self.spread)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f"size {name}", value, "a finite number")
        if self.mean <= 0:
            raise ConfigError("size mean", self.mean, "a number > 0 (sizes must be positive)")
        if self.spread < 0:
            raise ConfigError("size spread", self.spread, "a finite number >= 0")
        if self.kind == "uniform" and self.mean - math.sqrt(3.0) * self.spread <= 0:
            raise ConfigError("size spread", self.spread, f"less than mean / sqrt(3) = {self.mean / math.sqrt(3):.6g} (sizes > 0)")

    @property
    def lower(self) -> float:
        """Smallest factor drawn."""
        if self.kind == "table":
            return float(min(self.sizes))
        if self.kind == "uniform":
            return self.mean - math.sqrt(3.0) * self.spread
        return max(self.mean - TAILS * self.spread, SMALLEST * self.mean)

    @property
    def upper(self) -> float:
        """Largest factor drawn."""
        if self.kind == "table":
            return float(max(self.sizes))
        if self.kind == "uniform":
            return self.mean + math.sqrt(3.0) * self.spread
        return self.mean + TAILS * self.spread

    def draw(self, stream) -> float:
        """The next factor from ``stream`` (a `RandomStream`), in the documented order."""
        if self.kind == "uniform":
            return self.mean + math.sqrt(3.0) * self.spread * stream.symmetric()
        if self.kind == "table":
            return float(self.sizes[_pick(np.cumsum(self.fractions), stream.uniform())])
        if self.kind == "lognormal":
            sigma2 = math.log1p((self.spread / self.mean) ** 2)
            mu = math.log(self.mean) - 0.5 * sigma2
        while True:
            u1, u2 = stream.uniform(), stream.uniform()
            z = math.sqrt(-2.0 * math.log1p(-u1)) * math.cos(2.0 * math.pi * u2)
            factor = self.mean + self.spread * z if self.kind == "normal" else math.exp(mu + math.sqrt(sigma2) * z)
            if self.lower <= factor <= self.upper:
                return factor
            if self.upper - self.lower <= DEGENERATE_WINDOW * math.ulp(self.mean):
                return min(max(factor, self.lower), self.upper)  # a try cannot fall in: the mean, rounded

    def describe(self) -> str:
        if self.kind == "table":
            return f"table({self.source or len(self.sizes)})"
        return f"{self.kind}({self.mean:g},{self.spread:g})"


def _pick(cumulative: np.ndarray, u: float) -> int:
    """Index i with cumulative[i-1] <= u < cumulative[i] (the last when rounding leaves u above)."""
    return min(int(np.searchsorted(cumulative, u, side="right")), len(cumulative) - 1)


@dataclass(frozen=True)
class Species:
    """One kind of particle in a mixture: a shape, its number fraction, its size distribution."""

    shape: Shape
    fraction: float = 1.0
    size: SizeDistribution | None = None
    label: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.shape, Shape):
            raise ConfigError("species", self.shape, "a Shape")
        if not (isinstance(self.fraction, (int, float)) and math.isfinite(self.fraction) and 0 < self.fraction <= 1):
            raise ConfigError("species fraction", self.fraction, "a number in (0, 1]")
        if self.size is not None and not isinstance(self.size, SizeDistribution):
            raise ConfigError("species size", self.size, "a SizeDistribution")

    @property
    def name(self) -> str:
        return self.label or self.shape.name

    @property
    def largest_factor(self) -> float:
        return 1.0 if self.size is None else self.size.upper


def check_species(species: tuple[Species, ...]) -> None:
    """At least one species; number fractions summing to 1."""
    if len(species) == 0:
        raise ConfigError("species", "none", "at least one species")
    total = sum(s.fraction for s in species)
    if abs(total - 1.0) > FRACTION_TOLERANCE:
        names = ", ".join(f"{s.name} {s.fraction:g}" for s in species)
        raise ConfigError("species fractions", f"{names} (sum {total:.6g})", "number fractions summing to 1")


@dataclass
class SpeciesDraw:
    """Draws the species and the size factor of each particle (steps 1 and 2 of the order)."""

    species: tuple[Species, ...]
    cumulative: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.cumulative = np.cumsum([s.fraction for s in self.species])

    def draw(self, stream) -> tuple[int, float]:
        """(species index, scale factor) of the next particle."""
        index = 0 if len(self.species) == 1 else _pick(self.cumulative, stream.uniform())
        size = self.species[index].size
        return index, (1.0 if size is None else size.draw(stream))


# ------------------------------------------------------------------- the same draws, compiled

#: Size laws as the compiled draw reads them (`SpeciesTable.size_kind`).
NO_SIZE, UNIFORM, NORMAL, LOGNORMAL, TABLE = (np.int64(code) for code in range(5))
_KIND_CODES = {"uniform": UNIFORM, "normal": NORMAL, "lognormal": LOGNORMAL, "table": TABLE}


class SpeciesTable(NamedTuple):
    """The species of a run as `draw_species` reads them, one entry per species: the cumulative
    number fractions (``cumulative``), the size law (``size_kind``: `NO_SIZE`, `UNIFORM`, ...) and
    its numbers, each computed here as `SizeDistribution.draw` computes it: ``mean``, ``spread``,
    ``uniform_width`` (sqrt(3) spread), ``lower``, ``upper``, the lognormal's ``mu`` and
    ``sigma``; a table's sizes and cumulative fractions are rows ``table_starts[s] ..
    table_starts[s + 1] - 1`` of ``table_sizes`` and ``table_cumulative``."""

    cumulative: np.ndarray
    size_kind: np.ndarray
    mean: np.ndarray
    spread: np.ndarray
    uniform_width: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    mu: np.ndarray
    sigma: np.ndarray
    table_starts: np.ndarray
    table_sizes: np.ndarray
    table_cumulative: np.ndarray


def species_table(species: tuple[Species, ...]) -> SpeciesTable:
    """The `SpeciesTable` of ``species`` (the same numbers `SpeciesDraw.draw` uses)."""
    count = len(species)
    kind = np.full(count, NO_SIZE, dtype=np.int64)
    numbers = {name: np.zeros(count) for name in ("mean", "spread", "uniform_width", "lower", "upper", "mu", "sigma")}
    sizes, cumulative, starts = [], [], [0]
    for s, one in enumerate(species):
        size = one.size
        if size is not None:
            kind[s] = _KIND_CODES[size.kind]
            numbers["mean"][s], numbers["spread"][s] = size.mean, size.spread
            numbers["lower"][s], numbers["upper"][s] = size.lower, size.upper
            numbers["uniform_width"][s] = math.sqrt(3.0) * size.spread
            if size.kind == "lognormal":
                sigma2 = math.log1p((size.spread / size.mean) ** 2)
                numbers["mu"][s] = math.log(size.mean) - 0.5 * sigma2
                numbers["sigma"][s] = math.sqrt(sigma2)
            if size.kind == "table":
                sizes.extend(float(v) for v in size.sizes)
                cumulative.extend(np.cumsum(size.fractions).tolist())
        starts.append(len(sizes))
    return SpeciesTable(
        np.cumsum([one.fraction for one in species]), kind, **numbers,
        table_starts=np.array(starts, dtype=np.int64), table_sizes=np.array(sizes, dtype=np.float64),
        table_cumulative=np.array(cumulative, dtype=np.float64),
    )


@helper
def _pick_in(cumulative, first, stop, u):
    """`_pick` on ``cumulative[first:stop]`` (non-decreasing): the index after the entries <= u."""
    i = first
    while i < stop and cumulative[i] <= u:
        i += 1
    return min(i - first, stop - first - 1)


@helper
def draw_species(table, state):
    """``(species, factor)`` of the next particle from the stream ``state``: the draws and the
    arithmetic of `SpeciesDraw.draw` (steps 1 and 2 of the order above)."""
    species = np.int64(0)
    if len(table.cumulative) > 1:
        species = _pick_in(table.cumulative, 0, len(table.cumulative), uniform(state))
    kind = table.size_kind[species]
    if kind == NO_SIZE:
        return species, 1.0
    if kind == UNIFORM:
        return species, table.mean[species] + table.uniform_width[species] * symmetric(state)
    if kind == TABLE:
        first, stop = table.table_starts[species], table.table_starts[species + 1]
        return species, table.table_sizes[first + _pick_in(table.table_cumulative, first, stop, uniform(state))]
    while True:
        u1 = uniform(state)
        u2 = uniform(state)
        z = math.sqrt(-2.0 * math.log1p(-u1)) * math.cos(2.0 * math.pi * u2)
        if kind == NORMAL:
            factor = table.mean[species] + table.spread[species] * z
        else:
            factor = math.exp(table.mu[species] + table.sigma[species] * z)
        if table.lower[species] <= factor <= table.upper[species]:
            return species, factor


# ---------------------------------------------------------------------------------- parsing

def read_size_table(path: str | os.PathLike) -> SizeDistribution:
    """A size table file: lines ``size fraction`` ('#' comments, blank lines ignored)."""
    path = Path(path)
    text = read_text(path, "size table", SIZE_TABLE_BYTES)
    sizes, fractions = [], []
    for number, raw in enumerate(text.splitlines(), start=1):
        fields = raw.split("#", 1)[0].split()
        if not fields:
            continue
        try:
            values = [float(v) for v in fields]
        except ValueError:
            values = []
        if len(values) != 2:
            raise ConfigError(f"size table {path} line {number}", raw, "two numbers 'size fraction'")
        sizes.append(values[0])
        fractions.append(values[1])
    return SizeDistribution("table", sizes=tuple(sizes), fractions=tuple(fractions), source=str(path))


def parse_size(text: str) -> SizeDistribution:
    """``uniform(MEAN,SPREAD)``, ``normal(MEAN,SPREAD)``, ``lognormal(MEAN,SPREAD)`` or
    ``table(FILE)``; SPREAD is the standard deviation of the factor."""
    spec = str(text).strip()
    kind, sep, rest = spec.partition("(")
    kind = kind.strip().lower()
    allowed = "uniform(MEAN,SPREAD), normal(MEAN,SPREAD), lognormal(MEAN,SPREAD) or table(FILE)"
    if not sep or not rest.endswith(")") or kind not in KINDS:
        raise ConfigError("size distribution", spec, allowed)
    inner = rest[:-1].strip()
    if kind == "table":
        return read_size_table(inner)
    try:
        mean, spread = (float(v) for v in inner.split(","))
    except ValueError:
        raise ConfigError("size distribution", spec, allowed) from None
    return SizeDistribution(kind, mean, spread)


def _split_top(text: str) -> list[str]:
    """Split at commas outside parentheses."""
    parts, depth, current = [], 0, ""
    for char in text:
        depth += (char == "(") - (char == ")")
        if char == "," and depth == 0:
            parts.append(current)
            current = ""
        else:
            current += char
    parts.append(current)
    return [p.strip() for p in parts if p.strip()]


def parse_species(spec: str, fraction: str | float, n: int = 3) -> Species:
    """A species from its command-line spec and fraction: ``SHAPE[:key=value,...]`` with the
    shape's parameters (`sdbd.shape_library`), ``size=DIST`` for its size distribution, and for
    ``mesh:path=FILE`` the conversion options of `sdbd.mesh.MeshOptions` (``diameter`` for its
    ``size``)."""
    from .shape_library import build

    text = str(spec).strip()
    name, _, rest = text.partition(":")
    parameters: dict[str, str] = {}
    for item in _split_top(rest):
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise ConfigError("species", spec, "SHAPE or SHAPE:key=value,... (e.g. spiky:n=3,size=lognormal(1,0.2))")
        parameters[key.strip().lower()] = value.strip()
    size = parse_size(parameters.pop("size")) if "size" in parameters else None
    label = name.strip() + (":" + ",".join(f"{k}={v}" for k, v in parameters.items()) if parameters else "")
    try:
        value = float(fraction)
    except (TypeError, ValueError):
        raise ConfigError("species fraction", fraction, "a number in (0, 1]") from None
    if name.strip().lower() == "mesh":
        from .mesh import MeshOptions, convert

        if "path" not in parameters:
            raise ConfigError("species", spec, "mesh:path=FILE[,diameter=D,spheres=K]")
        path = parameters.pop("path")
        options = {}
        for key, value_text in parameters.items():
            if key not in ("diameter", "scale", "spheres", "precision", "resolution"):
                raise ConfigError(f"species {spec}", key, "mesh options: path, diameter, scale, spheres, precision, resolution")
            kind = int if key in ("spheres", "resolution") else float
            options["size" if key == "diameter" else key] = parse_number(f"species {spec}: {key}", value_text, kind)
        shape = convert(path, MeshOptions(**options)).shape
    else:
        shape = build(label, n)
    return Species(shape, value, size, label=text)
