"""Configuration: a deposition's `Config`, the cell, the tolerances and limits (named once), the
original's `input` file.

Everything the user sets is validated here, with errors that name the parameter as the command
line calls it (`sdbd.errors.ConfigError`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import ConfigError

# numpy, the shapes and the mixtures are imported where used: ``sdbd`` imports this module
# before numpy and numba (it handles Ctrl-C from its first line on, `sdbd.cli.dispatch`)
if TYPE_CHECKING:  # pragma: no cover
    import numpy as np

    from .container import Container
    from .drop_region import DropRegion, Source
    from .floor import Floor
    from .mixture import SizeDistribution, Species
    from .shapes import Shape
    from .surroundings import Surroundings


@dataclass(frozen=True)
class Tolerances:
    """Tolerances of the model (spec §7.5); all written relative to the sphere diameter 60."""

    eps: float = 60 * 1e-10  # degenerate circle in (E-dist); size of the on-top nudge (§7.1)
    eps_z: float = 60 * 1e-10  # allowed rise of the centre of mass per event
    eps_t: float = 1e-6  # minimal normalised opening rate for a contact to count as opening
    eps_collapse: float = 60 * 1e-10  # cm displacement below which contacts are re-detected
    eps_contact: float = 60 * 1e-8  # gap below which two spheres count as touching
    on_top: float = 60 * 1e-6  # horizontal offset below which the one-contact axis is undefined
    in_plane: float = 60 * 1e-9  # tilt below which the two-contact direction is undefined
    overlap: float = 60 * 1e-8  # overlap counted by the audit of the finished pile
    slow_events: int = 1_000_000  # slow-progress window, in events
    slow_distance: float = 60.0  # minimal cm progress per window
    max_events: int = 10_000_000  # events of one particle after which it is frozen (EVENT_LIMIT)


TOLERANCES = Tolerances()


# ---- limits: what any input may ask for, so that every run ends in bounded memory and time ----

MAX_LENGTH = 1e6
"""Largest length (cell period, coordinate, radius): the tolerances are absolute (6e-9 at the
finest), and the float64 spacing at 1e6 is 1.2e-10, still 50 times finer."""
MIN_RADIUS = 500 * TOLERANCES.on_top
"""Smallest sphere radius (0.03): the largest tolerance (`Tolerances.on_top`) then stays below a
thousandth of the diameter; the tolerances are sized for radius 30 (spec §7.5)."""
MAX_CLUSTER_SPHERES = 10_000
"""Spheres per particle at most: every event of a descent visits every sphere of the particle,
and a template of massively overlapping spheres is checked by comparing all K^2/2 pairs."""
DPHI_MIN = math.pi / TOLERANCES.slow_events
"""Smallest Δφ (3.14e-6 rad). A frustrated roll advances by zig-zags of two events (a Δφ
rotation, then a short fall), so a roll through an angle θ takes about 2θ/Δφ events; the
slow-progress guard stops a particle that moved less than `Tolerances.slow_distance` in
`Tolerances.slow_events` events. With Δφ >= π/slow_events a quarter turn (θ = π/2, the largest
one roll makes before its contact sphere reaches the horizontal) fits in one window, so a
particle's events per roll stay below the window instead of growing as 1/Δφ."""

BYTES_PER_SPHERE = 150
"""Peak memory of a run per sphere, in bytes: the pile's arrays (48 B) and its share of the search
grid, with margin. Measured: the peak RSS slope of `sdbd deposit` is 77 B per sphere between
10^5 and 10^6 spheres and 126 B between 2000 and 20 000 spiky particles (a sparser pile: more
grid per sphere); `benchmarks/memory.py`."""
BYTES_PER_PARTICLE = 120
"""Peak memory of a run per particle besides its spheres: its outcome (14 B) and its final pose
in the result of a `Deposition.run` call that settles it (96 B)."""
BYTES_PER_GRID_COLUMN = 9 * 8
"""The pile's search grid per column: 8 starting layers of int64 cell heads and the column top."""
ANALYSIS_BYTES_PER_SPHERE = 1500
"""Peak memory of reading and analysing a pile per sphere: measured 430 B (`sdbd analyze` of a
2.5 million sphere lattice, 1.27 GB peak), plus the pair lists at their cap of 24 per sphere
(576 B), plus margin."""
MAX_SWEEP_CASES = 10_000
"""Cases of one sweep at most (before duplicates are dropped), counted from the lengths of its
lists and ranges before any case is made; also the most values of one range ``{first, last,
step}`` or ``{first, last, num}``. Ten thousand one-minute cases are a week of a machine."""
MAX_MESH_VOXELS = 20_000_000
"""Voxels of one mesh conversion at most (multisphere's grid: ``resolution`` voxels across the
mesh's shortest bounding-box edge, so a box of resolution 270 or a 1 x 1 x 10^5 needle of
resolution 1 reach it; also the sampling grid of ``cells`` per longest edge, counted as a cube)."""
MESH_BYTES_PER_VOXEL = 400
"""Peak memory of a mesh conversion per voxel of its grid and per unit of the bounding box's
elongation (longest / shortest edge): an elongated mesh takes more per voxel. Measured peaks
against this estimate: a box, resolution 150 (3.7 million voxels) 1.26 GB (1.5 GB estimated),
resolution 250 2.6 GB (6.5); a 1 x 1 x 20 box, resolution 15 (0.12 million voxels) 0.99 GB
(0.98), resolution 30 3.4 GB (5.9), resolution 60 12.6 GB (41)."""
MEMORY_SHARE = 0.5
"""Share of the machine's physical memory one run may plan to use."""
MAX_THREADS = 1024
"""Threads one deposition may settle its pile with (each holds scratch of the grid's columns)."""


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity; the CPU count where that is unknown)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)

# ---- files read (`sdbd.reading`): regular files only, each kind bounded in bytes and lines ----

LINE_BYTES = 2**20
"""Longest line of any text file read (1 MiB): a positions line has about 70 bytes, a sweep spec's
longest list a few kB; a longer line is refused as it streams in, never held whole."""
TEXT_SHARE = 0.1
"""A positions file's text (after gunzip) may take this share of `memory_limit`: parsing it
takes a few times its size, and a gzip of repeated lines expands a thousandfold."""
INPUT_FILE_BYTES = 100_000
"""Largest `input` file read (the original's has 15 short lines)."""
CLUSTER_FILE_BYTES = 10_000_000
"""Largest cluster file read (10 000 sphere lines with long comments fit)."""
SIZE_TABLE_BYTES = 10_000_000
"""Largest size table read (``size fraction`` lines)."""
SPEC_FILE_BYTES = 10_000_000
"""Largest sweep spec (TOML) read, and largest case record (``case.json``) of a sweep folder."""
STATE_FILE_BYTES = 10_000_000
"""Largest ``details/state<TAG>`` read for its particle count (one short line per run of a tag)."""
MESH_FILE_BYTES = 2**28
"""Largest mesh file handed to trimesh (256 MiB: a binary STL of 5 million triangles)."""


def memory_limit() -> int:
    """Bytes a run may need: `MEMORY_SHARE` of the machine's physical memory (8 GiB if unknown)."""
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        total = 16 * 2**30
    return int(MEMORY_SHARE * total)


def positions_text_limit() -> int:
    """Bytes of positions text (after gunzip) a file may hold: `TEXT_SHARE` of `memory_limit`."""
    return int(TEXT_SHARE * memory_limit())


def max_read_spheres() -> int:
    """Spheres a pile or positions file may hold: what `memory_limit` can read and analyse."""
    return memory_limit() // ANALYSIS_BYTES_PER_SPHERE


def grid_columns(box: tuple[float, float], rmax: float) -> int:
    """Columns of the pile's search grid (cells at least 2.2 rmax wide, as `sdbd.pile.Pile`)."""
    lx, ly = box
    return max(1, int(lx // (2.2 * rmax))) * max(1, int(ly // (2.2 * rmax)))


def run_memory(count: int, spheres: int, box: tuple[float, float], rmax: float, fixed: int = 0) -> int:
    """Bytes a deposition of ``count`` particles of ``spheres`` spheres (on ``fixed`` boundary
    spheres) needs at its peak: ``count * (BYTES_PER_PARTICLE + spheres * BYTES_PER_SPHERE)
    + fixed * BYTES_PER_SPHERE + grid columns * BYTES_PER_GRID_COLUMN``."""
    per_particle = BYTES_PER_PARTICLE + spheres * BYTES_PER_SPHERE
    return count * per_particle + fixed * BYTES_PER_SPHERE + grid_columns(box, rmax) * BYTES_PER_GRID_COLUMN


def size_text(size: float) -> str:
    """Bytes as a short text: 512 B, 3.2 MiB, 18.8 PiB."""
    if size >= 1024**6:
        return f"{float(size):.3g} B" if size < 1e300 else "more than 1e300 B"
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if size < 1024 or unit == "PiB":
            return f"{size:.0f} {unit}" if unit == "B" else f"{size:.1f} {unit}"
        size /= 1024
    return f"{size:.1f} PiB"  # pragma: no cover - the loop returns


def check_memory(count: int, spheres: int, box: tuple[float, float], rmax: float, fixed: int = 0) -> None:
    """A `ConfigError` naming the cell or the count when the run would need more than
    `memory_limit` (cheap: only arithmetic, so it runs before anything is allocated)."""
    limit = memory_limit()
    grid = grid_columns(box, rmax) * BYTES_PER_GRID_COLUMN
    if grid > limit:
        raise ConfigError(
            "cell", f"{box[0]:g} x {box[1]:g}",
            f"a cell whose search grid (columns 2.2 x the largest radius {rmax:g} wide, "
            f"{BYTES_PER_GRID_COLUMN} B each) fits in memory: this one needs {size_text(grid)}, "
            f"more than the {size_text(limit)} allowed ({MEMORY_SHARE:g} of this machine's memory)",
        )
    need = run_memory(count, spheres, box, rmax, fixed)
    if need > limit:
        per_particle = BYTES_PER_PARTICLE + spheres * BYTES_PER_SPHERE
        most = max(0, (limit - grid - fixed * BYTES_PER_SPHERE) // per_particle)
        raise ConfigError(
            "count", count,
            f"at most {most} particles of {spheres} sphere{'s' if spheres != 1 else ''} here: "
            f"{count} would need {size_text(need)} ({BYTES_PER_PARTICLE} B per particle + "
            f"{BYTES_PER_SPHERE} B per sphere), more than the {size_text(limit)} allowed "
            f"({MEMORY_SHARE:g} of this machine's memory)",
        )


@dataclass(frozen=True)
class Cell:
    """The periodic cell and the original's search grid (`input` file: nx ny nz dx dy dz xo yo zo).

    The periods are ``Lx = nx*dx`` and ``Ly = ny*dy``; the height is unbounded (the engine sizes
    its own search grid); ``nz*dz`` is kept only to honour the original's file.
    """

    nx: int = 25
    ny: int = 25
    nz: int = 5000
    dx: float = 120.0
    dy: float = 120.0
    dz: float = 120.0
    xo: float = 0.0
    yo: float = 0.0
    zo: float = -1000.0

    def __post_init__(self) -> None:
        for name in ("nx", "ny", "nz"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= MAX_LENGTH:
                raise ConfigError(name, value, f"a whole number in [1, {MAX_LENGTH:g}] is allowed")
        for name in ("dx", "dy", "dz"):
            value = getattr(self, name)
            if not (_is_number(value) and 0 < value <= MAX_LENGTH):
                raise ConfigError(name, value, f"a number in (0, {MAX_LENGTH:g}] is allowed")
        for name in ("xo", "yo", "zo"):
            value = getattr(self, name)
            if not (_is_number(value) and abs(value) <= MAX_LENGTH):
                raise ConfigError(name, value, f"a number in [-{MAX_LENGTH:g}, {MAX_LENGTH:g}] is allowed")
        for name, cells, size in (("nx*dx", self.nx, self.dx), ("ny*dy", self.ny, self.dy)):
            if cells * size > MAX_LENGTH:
                raise ConfigError(
                    name, f"{cells} x {size:g} = {cells * size:g}",
                    f"a period up to {MAX_LENGTH:g} (lengths beyond lose the tolerances' precision)",
                )

    @property
    def lx(self) -> float:
        return self.nx * self.dx

    @property
    def ly(self) -> float:
        return self.ny * self.dy

    @property
    def box(self) -> tuple[float, float]:
        return (self.lx, self.ly)

    @classmethod
    def square(cls, side: float) -> "Cell":
        """A square cell of the given side with the original's 120-unit grid (25 x 25 for 3000)."""
        if not (_is_number(side) and 0 < side <= MAX_LENGTH):
            raise ConfigError("cell", side, f"a side in (0, {MAX_LENGTH:g}] is allowed")
        cells = max(1, round(side / 120.0))
        return cls(nx=cells, ny=cells, dx=side / cells, dy=side / cells)


def _is_number(value) -> bool:
    """A finite int or float (not a bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _default_shape() -> Shape:
    """The original's default particle, spiky n = 3 (imported when first needed: shapes bring
    numpy and numba)."""
    from .shape_library import spiky

    return spiky(3)


@dataclass(frozen=True)
class Config:
    """A deposition, validated; names as on the original's command line.

    Parameters
    ----------
    shape : Shape
        The particle template: a named shape (`sdbd.shape_library`: ``spiky(3)``, ``rod(aspect=4)``,
        ``Shape.from_name("cube:n=4")``), a mesh's (`sdbd.mesh.from_mesh`) or your own cluster.
    count : int
        Number of particles to deposit (all are drawn up front).
    dphi : float
        The Δφ step in radians, in [`sdbd.config.DPHI_MIN`, π/2) (the lower bound keeps the
        events of a roll within the slow-progress window).
    seed : int
        Seed of the random stream.
    redrop : bool
        Redrop a collapsed particle (True) or freeze it where it stopped.
    cell : Cell
        The periodic cell (default: the original's 3000 x 3000).
    rng : str
        ``"reference"`` (the original's stream) or ``"numpy"``.
    boundary : (M, 3) and (M,) arrays, optional
        Fixed spheres placed before deposition (a rough floor, walls).
    drop_position : callable, optional
        ``(stream, (Lx, Ly)) -> (x, y)`` replacing the uniform drop position.
    size : SizeDistribution, optional
        Scale factor of each particle of ``shape`` (polydispersity).
    species : tuple of Species, optional
        A mixture (shapes, number fractions, size distributions); replaces ``shape`` and ``size``.
        The draw order of species and sizes is in `sdbd.mixture`.
    threads : int, optional
        Threads that settle the pile together (`sdbd.descent.speculative`), 1 to `MAX_THREADS`;
        1 (the default) is the serial kernel, None the cores this process may use. The pile and
        every output are the same whatever the number. Serial by default because 2 threads on
        2 cores have not yet been measured faster (2·10⁵ spheres: 12.3 s of wall time either way,
        1.5× the CPU).
    container : Container or str, optional
        Walls of fixed spheres round a cylinder or a box centred in the cell
        (`sdbd.container`; ``"cylinder:diameter=1200"``).
    floor : Floor or str, optional
        ``"flat"`` (the original's sticky ground, the default) or ``"rough"`` (a random close
        layer of fixed spheres from the seed, `sdbd.floor`).
    source : Source or str, optional
        Where the centres of mass are dropped (`sdbd.drop_region`): ``"uniform"`` (the default),
        ``"point:x=..,y=.."``, ``"disc:..."``, ``"rect:..."``, ``"line:..."``.
    """

    shape: Shape = field(default_factory=_default_shape)
    count: int = 1000
    dphi: float = 0.01
    seed: int = 1
    redrop: bool = True
    cell: Cell = field(default_factory=Cell)
    rng: str = "reference"
    boundary: tuple[np.ndarray, np.ndarray] | None = None
    drop_position: Callable | None = None
    tolerances: Tolerances = TOLERANCES
    size: SizeDistribution | None = None
    species: tuple[Species, ...] = ()
    threads: int | None = 1
    container: Container | None = None
    floor: Floor | None = None
    source: Source | None = None

    def __post_init__(self) -> None:
        import numpy as np

        from .container import Container
        from .drop_region import Source
        from .floor import Floor
        from .mixture import SizeDistribution, check_species
        from .shapes import Shape
        from .surroundings import plan

        if not isinstance(self.shape, Shape):
            raise ConfigError("shape", self.shape, "a Shape (sphere, spiky, cube or custom)")
        if self.size is not None and not isinstance(self.size, SizeDistribution):
            raise ConfigError("size", self.size, "a SizeDistribution")
        object.__setattr__(self, "species", tuple(self.species))
        if self.species:
            if self.size is not None:
                raise ConfigError("size", self.size.describe(), "a size per species (size=...) in a mixture")
            check_species(self.species)
        if not _is_int(self.count) or self.count < 1:
            raise ConfigError("count", self.count, "a whole number >= 1 is allowed")
        if not (_is_real(self.dphi) and DPHI_MIN <= self.dphi < math.pi / 2):
            raise ConfigError(
                "dphi", self.dphi,
                f"a number in [{DPHI_MIN:.3g}, pi/2) radians is allowed (below pi/1e6 a roll "
                "outlasts the slow-progress window of 1e6 events)",
            )
        if not _is_int(self.seed) or not 0 <= self.seed < 2**32:
            raise ConfigError("seed", self.seed, "a whole number in [0, 2**32) is allowed")
        if self.redrop not in (0, 1):
            raise ConfigError("redrop", self.redrop, "0 (freeze) or 1 (redrop) is allowed")
        if self.rng not in ("reference", "numpy"):
            raise ConfigError("rng", self.rng, "'reference' or 'numpy' is allowed")
        if self.threads is not None and not (_is_int(self.threads) and 1 <= self.threads <= MAX_THREADS):
            raise ConfigError("threads", self.threads, f"a whole number from 1 to {MAX_THREADS} is allowed")
        for species in self.mixture or ():
            _check_scaled_radii(species, "size" if not self.species else "species size")
        for name, kind in (("container", Container), ("floor", Floor), ("source", Source)):
            value = getattr(self, name)
            if isinstance(value, str):
                value = kind.parse(value)
            if value is not None and not isinstance(value, kind):
                raise ConfigError(name, value, f"a {kind.__name__} or its text (e.g. {_EXAMPLES[name]})")
            if (name, getattr(value, "kind", None)) in (("floor", "flat"), ("source", "uniform")):
                value = None  # the defaults: one run, one identity
            object.__setattr__(self, name, value)
        if self.drop_position is not None and (self.source is not None or self.container is not None):
            given = "source" if self.source is not None else "container"
            raise ConfigError("drop_position", self.drop_position, f"no drop_position with a {given} (the {given} places the drops)")
        if self.boundary is not None:
            _check_boundary(self.boundary, self.rmax)
        fixed = 0 if self.boundary is None else np.asarray(self.boundary[1]).size
        object.__setattr__(self, "_surroundings", None)
        if self.container is not None or self.floor is not None:
            surroundings = plan(self.container, self.floor, self.cell.box, self.count, self.particle_radii,
                                self.extent, fixed, heap=self.source is not None)
            object.__setattr__(self, "_surroundings", surroundings)
            fixed = surroundings.most
        shapes = [self.shape] if self.mixture is None else [s.shape for s in self.mixture]
        check_memory(self.count, max(len(s.radii) for s in shapes), self.cell.box, self.rmax, fixed)
        needed = 2.0 * (2.0 * self.extent + 3.0 * self.rmax)
        side = min(self.cell.lx, self.cell.ly)
        if side <= needed:
            raise ConfigError(
                "cell",
                f"{self.cell.lx:g} x {self.cell.ly:g}",
                f"a cell wider than {needed:g} for this particle (periodic images need twice "
                f"(2 x extent {self.extent:g} + 3 x search margin {self.rmax:g}))",
            )
        if self.source is not None or self.container is not None:
            self.drop_region  # checks the source lies in the cell or the container

    @property
    def surroundings(self) -> Surroundings | None:
        """The container's walls and the rough floor, planned (`sdbd.surroundings.plan`), or None."""
        return self._surroundings

    @property
    def drop_region(self) -> DropRegion | None:
        """Where the centres of mass are dropped (None: the original's uniform drop)."""
        from .drop_region import region_of
        from .surroundings import drop_region

        if self._surroundings is None:
            return region_of(self.source, self.cell.box, extent=self.extent)
        return drop_region(self._surroundings, self.source, self.cell.box, self.extent)

    @property
    def particle_radii(self) -> tuple[float, float]:
        """Smallest and largest radius of any particle sphere, over all species and sizes (the
        jitter's shrink included)."""
        kinds = [(self.shape, None)] if self.mixture is None else [(s.shape, s) for s in self.mixture]
        least, most = math.inf, 0.0
        for shape, species in kinds:
            low = float(shape.radii.min()) - (shape.jitter_size if shape.jitter else 0.0)
            high = float(shape.radii.max())
            if species is not None and species.size is not None:
                low, high = low * species.size.lower, high * species.largest_factor
            least, most = min(least, low), max(most, high)
        return least, most

    @property
    def mixture(self) -> tuple[Species, ...] | None:
        """The species drawn per particle, or None for one shape at its own size (the original's
        draws only)."""
        if self.species:
            return self.species
        if self.size is not None:
            from .mixture import Species

            return (Species(self.shape, 1.0, self.size),)
        return None

    @property
    def thread_count(self) -> int:
        """``threads``, or the cores this process may use when it is None."""
        return self.threads if self.threads is not None else available_cores()

    @property
    def extent(self) -> float:
        """Largest distance of a sphere surface from its particle's centre of mass, over all
        species and sizes."""
        if self.mixture is None:
            return self.shape.extent
        return max(s.shape.extent * s.largest_factor for s in self.mixture)

    @property
    def rmax(self) -> float:
        """Search margin: the largest radius of any fixed sphere (derived from the data)."""
        radius = self.shape.max_radius
        if self.mixture is not None:
            radius = max(s.shape.max_radius * s.largest_factor for s in self.mixture)
        if self.boundary is not None and len(self.boundary[1]):
            import numpy as np

            radius = max(radius, float(np.max(self.boundary[1])))
        surroundings = getattr(self, "_surroundings", None)
        if surroundings is not None:
            radius = max(radius, surroundings.largest_radius)
        return radius


_EXAMPLES = {"container": "'cylinder:diameter=1200'", "floor": "'rough'", "source": "'point:x=1500,y=1500'"}


def _is_int(value) -> bool:
    import numpy as np

    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _is_real(value) -> bool:
    import numpy as np

    return isinstance(value, (int, float, np.floating)) and not isinstance(value, bool) and math.isfinite(value)


def _check_scaled_radii(species: Species, name: str) -> None:
    """The radii a size distribution makes stay in [`MIN_RADIUS`, `MAX_LENGTH`], as every radius
    must (checked before anything is drawn)."""
    if species.size is None:
        return
    shape = species.shape
    least = float(shape.radii.min()) - (shape.jitter_size if shape.jitter else 0.0)  # after the jitter's shrink
    most = float(shape.radii.max())
    lower, upper = species.size.lower, species.size.upper
    if not (MIN_RADIUS <= least * lower and most * upper <= MAX_LENGTH):
        radii = f"radius {most:g}" if least == most else f"radii {least:g} to {most:g}"
        allowed = (f"scale factors in [{MIN_RADIUS / least:.3g}, {MAX_LENGTH / most:.3g}] for {species.name} "
                   f"({radii}): every scaled radius in [{MIN_RADIUS:g}, {MAX_LENGTH:g}]; this one draws "
                   f"factors in [{lower:.3g}, {upper:.3g}]")
        raise ConfigError(name, species.size.describe(), allowed)


def _check_boundary(boundary, rmax) -> None:
    import numpy as np

    from .packing import Packing

    centres = np.asarray(boundary[0], dtype=np.float64).reshape(-1, 3)
    radii = np.asarray(boundary[1], dtype=np.float64).reshape(-1)
    if len(centres) != len(radii):
        raise ConfigError("boundary", f"{len(centres)} centres, {len(radii)} radii", "equal counts")
    if not (np.all(np.isfinite(centres)) and np.all(np.isfinite(radii)) and np.all(radii > 0)):
        raise ConfigError("boundary", "non-finite or non-positive values", "finite centres, radii > 0")
    if np.any(radii < MIN_RADIUS) or np.any(radii > MAX_LENGTH) or np.any(np.abs(centres) > MAX_LENGTH):
        raise ConfigError("boundary", "a sphere out of range",
                          f"radii in [{MIN_RADIUS:g}, {MAX_LENGTH:g}], coordinates up to {MAX_LENGTH:g}")
    if np.any(centres[:, 2] < radii - TOLERANCES.overlap):
        raise ConfigError("boundary", "a sphere below the floor", "every sphere with z >= R")
    # overlap audit of the boundary itself, with the bounded pair search (no periodic images
    # here: the box is made wide enough that none can be nearer)
    span = np.ptp(centres[:, :2], axis=0) + 4.0 * float(radii.max()) + 1.0
    packing = Packing(centres - centres.min(axis=0) * [1, 1, 0], radii, np.full(len(radii), -1),
                      (float(2 * span[0]), float(2 * span[1])))
    from .neighbours import near_pairs  # only for a boundary: numba's import takes a while

    near = near_pairs(packing, -TOLERANCES.overlap)
    if near.close:
        where = f"spheres {near.i[0]} and {near.j[0]}" if len(near.i) else f"{near.close} pairs of spheres"
        raise ConfigError("boundary", f"{where} overlap", "non-overlapping fixed spheres")


@dataclass(frozen=True)
class InputFile:
    """The original's `input` file: the cell, N and Δφ (both overridden by the command line) and
    the three output-name prefixes."""

    cell: Cell = field(default_factory=Cell)
    count: int = 1000
    dphi: float = 0.01
    cms_prefix: str = "cms/cms"
    positions_prefix: str = "positions/positions"
    details_prefix: str = "details/state"


_INPUT_KEYS = {
    "N": "count",
    "nx": "nx",
    "ny": "ny",
    "nz": "nz",
    "dx": "dx",
    "dy": "dy",
    "dz": "dz",
    "xo": "xo",
    "yo": "yo",
    "zo": "zo",
    "phi": "dphi",
    "cmsfile": "cms_prefix",
    "positonsfile": "positions_prefix",  # the original's spelling
    "positionsfile": "positions_prefix",
    "detailsfile": "details_prefix",
}
_INTEGER_KEYS = {"count", "nx", "ny", "nz"}
_TEXT_KEYS = {"cms_prefix", "positions_prefix", "details_prefix"}


def read_input_file(path: str | os.PathLike) -> InputFile:
    """Parse the original's `input` file (``key: value`` lines, blank lines ignored).

    Keys may be omitted (the original's defaults apply); an unknown key, a missing value or a
    value of the wrong type is a `ConfigError` naming the file and its line.
    """
    path = Path(path)
    values: dict[str, object] = {}
    lines: dict[str, int] = {}  # line number of each key, for errors found after parsing
    from .reading import read_text  # here: sdbd.reading imports this module's limits

    text = read_text(path, "input", INPUT_FILE_BYTES, why="15 'key: value' lines")
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        where = f"input file {path} line {number}"
        key, sep, value = line.partition(":")
        key, value = key.strip(), value.strip()
        if not sep or key not in _INPUT_KEYS:
            raise ConfigError(
                where, raw, f"lines 'key: value' with key one of {', '.join(_INPUT_KEYS)}"
            )
        name = _INPUT_KEYS[key]
        lines[name] = number
        if not value:
            raise ConfigError(where, raw, f"'{key}:' needs a value")
        if name in _TEXT_KEYS:
            values[name] = value
            continue
        try:
            number_value = float(value)
        except ValueError:
            raise ConfigError(where, raw, f"'{key}:' needs a number") from None
        if name in _INTEGER_KEYS:
            if not number_value.is_integer():
                raise ConfigError(where, raw, f"'{key}:' needs a whole number")
            values[name] = int(number_value)
        else:
            values[name] = number_value
    cell_values = {k: values.pop(k) for k in list(values) if k in Cell.__dataclass_fields__}
    try:
        cell = replace(Cell(), **cell_values)
    except ConfigError as error:
        where = f"input file {path}"
        if error.parameter in lines:
            where += f" line {lines[error.parameter]}"
        raise ConfigError(f"{where}: {error.parameter}", error.value, error.allowed) from None
    return InputFile(cell=cell, **values)


def default_input(directory: str | os.PathLike = ".") -> InputFile:
    """The `input` file of ``directory`` when there is one, else the original's defaults (a
    folder named ``input`` is not one; a FIFO or device of that name is refused, never read)."""
    path = Path(directory) / "input"
    if path.is_dir() or not (path.exists() or path.is_symlink()):
        return InputFile()
    return read_input_file(path)


def parse_number(name: str, text: str, kind: type):
    """``text`` (a command-line or GUI value) as an int or a float, or a `ConfigError` naming
    the parameter ``name``."""
    try:
        if kind is int:
            value = float(text)
            if not value.is_integer():
                raise ValueError
            return int(value)
        return float(text)
    except (TypeError, ValueError):
        what = "a whole number" if kind is int else "a number"
        raise ConfigError(name, text, f"{what} is allowed") from None
