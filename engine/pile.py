"""The pile: fixed spheres (append-only arrays) and the cell grid that finds them.

Fixed sphere centres are stored with x, y wrapped into the periodic cell. The grid has cells of
at least ``2 * rmax`` (spec §11.15) in a whole number per period, an empty layer below the floor,
and grows upwards as the pile does. Each cell is a linked list (``head`` per cell, ``next_in_cell``
per sphere), so adding a sphere is O(1) and nothing is ever moved. A query box in unwrapped
coordinates visits each periodic image at most once (`sdbd.neighbours.box_cells`), and the image
shift of a sphere follows from the unwrapped cell it was found in.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .descent.reads import Reads, no_reads
from .errors import ConfigError
from .jit import helper, njit
from .neighbours import around, cell_of, minimum_image, wrap_coordinate
from .packing import Packing


class Grid(NamedTuple):
    """The search grid's shape: cell sizes, the floor of the lowest layer, the periods, the
    search margin ``rmax`` (largest fixed radius) and the cells per period. The number of layers
    is ``head.shape[2]``."""

    cell_x: float
    cell_y: float
    cell_z: float
    z_low: float
    period_x: float
    period_y: float
    rmax: float
    cells_x: int
    cells_y: int


class PileArrays(NamedTuple):
    """What the kernels read and fill: fixed sphere centres (M, 3), radii (M,), particle of each
    (M,), the next sphere of the same cell (M,), the first sphere of each cell (X, Y, Z), the top
    occupied layer of each column (X, Y), all at full capacity, the `Grid`, and ``size`` (1,)
    int64, the spheres in use, and ``top`` (1,) float64, the highest sphere top (z + R, 0 for an
    empty pile). The `Pile` that hands them out reads its size and top from them; only `Pile.add`
    and `append_spheres` change them. ``reads`` is where a descent notes the cells it walks
    (`sdbd.descent.reads`: a speculative descent's own log, disabled on the serial path)."""

    centres: np.ndarray
    radii: np.ndarray
    particle: np.ndarray
    next_in_cell: np.ndarray
    head: np.ndarray
    column_top: np.ndarray
    grid: Grid
    size: np.ndarray
    top: np.ndarray
    reads: Reads


@njit(cache=True)
def _wrap_all(centres, period_x, period_y):
    for i in range(len(centres)):
        centres[i, 0] = wrap_coordinate(centres[i, 0], period_x)
        centres[i, 1] = wrap_coordinate(centres[i, 1], period_y)


@njit(cache=True)
def insert_spheres(pile, start, stop):
    """Register fixed spheres ``start .. stop-1`` of `PileArrays` ``pile`` in their cells (linked
    lists) and column tops."""
    for j in range(start, stop):
        ix, iy, iz = cell_of(pile.centres[j, 0], pile.centres[j, 1], pile.centres[j, 2], pile.grid)
        pile.next_in_cell[j] = pile.head[ix, iy, iz]
        pile.head[ix, iy, iz] = j
        if iz > pile.column_top[ix, iy]:
            pile.column_top[ix, iy] = iz


@helper
def append_spheres(pile, centres, radii, particle):
    """Add spheres at ``centres`` (K, 3), x and y in the cell, with ``radii`` (K,), all of
    ``particle``, after the ``size`` spheres of `PileArrays` ``pile`` (which has room for them):
    their arrays, their cells, the pile's size and top."""
    start = pile.size[0]
    top = pile.top[0]
    for k in range(len(radii)):
        for x in range(3):
            pile.centres[start + k, x] = centres[k, x]
        pile.radii[start + k] = radii[k]
        pile.particle[start + k] = particle
        top = max(top, centres[k, 2] + radii[k])
    insert_spheres(pile, start, start + len(radii))
    pile.size[0] = start + len(radii)
    pile.top[0] = top


@njit(cache=True)
def count_overlaps(pile, first, count, tolerance):
    """Pairs ``i < j`` with ``first <= j < count`` of the spheres of `PileArrays` ``pile`` with
    ``|si - sj| < Ri + Rj - tolerance`` (minimum image in x, y), and their deepest overlap: each of
    the spheres ``first .. count-1`` against those before it, so counts of consecutive ranges add
    up to the count of the whole pile. A pair that overlaps lies in neighbouring cells (cells are
    at least ``2 rmax`` wide), so each sphere visits the 3 x 3 x 3 cells around its own (fewer
    distinct ones when a period holds fewer than 3 cells). The walk is written out here (see
    `sdbd.neighbours`)."""
    grid = pile.grid
    centres, radii, head, next_in_cell = pile.centres, pile.radii, pile.head, pile.next_in_cell
    cells_x, cells_y, cells_z = grid.cells_x, grid.cells_y, head.shape[2]
    pairs = 0
    worst = 0.0
    for j in range(first, count):
        jx, jy, jz = cell_of(centres[j, 0], centres[j, 1], centres[j, 2], grid)
        for sx in range(min(3, cells_x)):
            cx = around(jx, sx, cells_x)
            for sy in range(min(3, cells_y)):
                cy = around(jy, sy, cells_y)
                for cz in range(max(jz - 1, 0), min(jz + 2, cells_z)):
                    i = head[cx, cy, cz]
                    while i >= 0:
                        if i < j:
                            dx = minimum_image(centres[j, 0] - centres[i, 0], grid.period_x)
                            dy = minimum_image(centres[j, 1] - centres[i, 1], grid.period_y)
                            dz = centres[j, 2] - centres[i, 2]
                            gap = math.sqrt(dx * dx + dy * dy + dz * dz) - radii[i] - radii[j]
                            if gap < -tolerance:
                                pairs += 1
                                worst = max(worst, -gap)
                        i = next_in_cell[i]
    return pairs, worst


class Pile:
    """Fixed spheres of a deposition and their search grid.

    Parameters
    ----------
    box : (float, float)
        Periods ``(Lx, Ly)``.
    rmax : float
        Upper bound of every fixed sphere radius: the margin of every neighbour search.
    """

    def __init__(self, box: tuple[float, float], rmax: float) -> None:
        lx, ly = float(box[0]), float(box[1])
        self.box = (lx, ly)
        self.rmax = float(rmax)
        target = 2.2 * self.rmax
        cells_x = max(1, int(lx // target))
        cells_y = max(1, int(ly // target))
        cell_z = max(lx / cells_x, ly / cells_y)
        self.grid = Grid(lx / cells_x, ly / cells_y, cell_z, -cell_z, lx, ly, self.rmax, cells_x, cells_y)
        self.head = np.full((cells_x, cells_y, 8), -1, dtype=np.int64)
        self.column_top = np.full((cells_x, cells_y), -1, dtype=np.int64)
        self._centres = np.zeros((0, 3))
        self._radii = np.zeros(0)
        self._particle = np.zeros(0, dtype=np.int64)
        self._next = np.zeros(0, dtype=np.int64)
        self._size = np.zeros(1, dtype=np.int64)  # written by `add` and the kernels (`append_spheres`)
        self._top = np.zeros(1)
        self._no_reads = no_reads()

    @property
    def count(self) -> int:
        """Spheres in the pile."""
        return int(self._size[0])

    @property
    def top(self) -> float:
        """Highest sphere top (z + R), 0 for an empty pile."""
        return float(self._top[0])

    @property
    def centres(self) -> np.ndarray:
        return self._centres[: self.count]

    @property
    def radii(self) -> np.ndarray:
        return self._radii[: self.count]

    @property
    def particle(self) -> np.ndarray:
        return self._particle[: self.count]

    def kernel_arrays(self) -> PileArrays:
        """The buffers the kernels read and fill (full capacity; ``count`` spheres are in use)."""
        return PileArrays(self._centres, self._radii, self._particle, self._next, self.head, self.column_top, self.grid,
                          self._size, self._top, self._no_reads)

    def add(self, centres: np.ndarray, radii: np.ndarray, particle) -> None:
        """Append spheres (any x, y; they are wrapped into the cell) as fixed, of ``particle``
        (one index for all, or one per sphere)."""
        centres = np.array(centres, dtype=np.float64).reshape(-1, 3)
        radii = np.asarray(radii, dtype=np.float64).reshape(-1)
        if len(radii) == 0:
            return
        if np.any(radii > self.rmax):
            raise ConfigError("radius", float(radii.max()), f"radii up to rmax = {self.rmax}")
        if np.any(centres[:, 2] - self.grid.z_low < 0):
            raise ConfigError("z", float(centres[:, 2].min()), "fixed spheres above the floor")
        _wrap_all(centres, self.grid.period_x, self.grid.period_y)
        start, stop = self.count, self.count + len(radii)
        self.reserve(stop)
        top_cell = int((centres[:, 2].max() - self.grid.z_low) / self.grid.cell_z)
        self._reserve_height(top_cell + 1)
        self._centres[start:stop] = centres
        self._radii[start:stop] = radii
        self._particle[start:stop] = particle
        insert_spheres(self.kernel_arrays(), start, stop)
        self._size[0] = stop
        self._top[0] = max(self.top, float(np.max(centres[:, 2] + radii)))

    def packing(self) -> Packing:
        """The pile as a `Packing`, sharing its memory (no copy): the pile only appends, so the
        spheres it holds now never change."""
        return Packing(self.centres, self.radii, self.particle, self.box)

    def overlaps(self, tolerance: float, first: int = 0) -> tuple[int, float]:
        """``(pairs, worst)``: sphere pairs (minimum image) overlapping by more than
        ``tolerance``, and the deepest overlap (0 for none), of the pile or, from ``first`` on, of
        the pairs whose later sphere is ``first`` or later (what spheres added since ``first``
        add to the count). Found on the grid, without extra memory; the same pairs as
        `sdbd.analysis.overlap_audit` counts."""
        return count_overlaps(self.kernel_arrays(), int(first), self.count, float(tolerance))

    def reserve_height(self, z: float) -> None:
        """Grid cells up to height ``z``."""
        self._reserve_height(int((z - self.grid.z_low) / self.grid.cell_z) + 2)

    def reserve(self, size: int) -> None:
        """Room for ``size`` spheres in all (the batch kernel appends without growing). The new
        arrays are zeroed lazily by the system: memory is taken only as spheres are added."""
        if size <= len(self._radii):
            return
        capacity = max(size, 2 * len(self._radii), 1024)
        for name in ("_centres", "_radii", "_particle", "_next"):
            old = getattr(self, name)
            new = np.zeros((capacity,) + old.shape[1:], dtype=old.dtype)
            new[: self.count] = old[: self.count]
            setattr(self, name, new)

    def _reserve_height(self, cells_z: int) -> None:
        if cells_z <= self.head.shape[2]:
            return
        # a quarter more each time, not twice: fewer empty layers held (they are filled with -1,
        # so they take memory at once); the copies cost little next to filling the layers
        grown = max(cells_z, self.head.shape[2] + self.head.shape[2] // 4 + 1)
        new = np.full(self.head.shape[:2] + (grown,), -1, np.int64)
        new[:, :, : self.head.shape[2]] = self.head
        self.head = new
