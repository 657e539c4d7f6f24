"""The pile: fixed spheres (append-only arrays) and the cell grid that finds them.

Fixed sphere centres are stored with x, y wrapped into the periodic cell. The grid has cells of
at least ``2 * rmax`` (spec §11.15) in a whole number per period, an empty layer below the floor,
and grows upwards as the pile does. Each cell is a linked list (``head`` per cell, ``next_in_cell``
per sphere), so adding a sphere is O(1) and nothing is ever moved. A query box in unwrapped
coordinates visits each periodic image at most once (`engine.descent.neighbours.box_cells`), and
the image shift of a sphere follows from the unwrapped cell it was found in.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from .errors import ConfigError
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
    occupied layer of each column (X, Y), all at full capacity, and the `Grid`."""

    centres: np.ndarray
    radii: np.ndarray
    particle: np.ndarray
    next_in_cell: np.ndarray
    head: np.ndarray
    column_top: np.ndarray
    grid: Grid


@njit(cache=True)
def wrap_coordinate(x, period):
    """``x`` mod ``period`` in [0, period) (also for -1e-17, which plain mod rounds to period)."""
    w = x - period * math.floor(x / period)
    if w >= period:
        w -= period
    if w < 0.0:
        w = 0.0
    return w


@njit(cache=True)
def _wrap_all(centres, period_x, period_y):
    for i in range(len(centres)):
        centres[i, 0] = wrap_coordinate(centres[i, 0], period_x)
        centres[i, 1] = wrap_coordinate(centres[i, 1], period_y)


@njit(cache=True)
def insert_spheres(pile, start, stop):
    """Register fixed spheres ``start .. stop-1`` of `PileArrays` ``pile`` in their cells (linked
    lists) and column tops."""
    grid = pile.grid
    for j in range(start, stop):
        ix = min(int(pile.centres[j, 0] / grid.cell_x), grid.cells_x - 1)
        iy = min(int(pile.centres[j, 1] / grid.cell_y), grid.cells_y - 1)
        iz = int((pile.centres[j, 2] - grid.z_low) / grid.cell_z)
        pile.next_in_cell[j] = pile.head[ix, iy, iz]
        pile.head[ix, iy, iz] = j
        if iz > pile.column_top[ix, iy]:
            pile.column_top[ix, iy] = iz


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
        self._centres = np.zeros((1024, 3))
        self._radii = np.zeros(1024)
        self._particle = np.zeros(1024, dtype=np.int64)
        self._next = np.full(1024, -1, dtype=np.int64)
        self.count = 0
        self.top = 0.0  # highest sphere top (z + R), 0 for an empty pile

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
        return PileArrays(self._centres, self._radii, self._particle, self._next, self.head, self.column_top, self.grid)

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
        self.count = stop
        self.top = max(self.top, float(np.max(centres[:, 2] + radii)))

    def packing(self) -> Packing:
        """A copy of the pile as a `Packing`."""
        return Packing(self.centres.copy(), self.radii.copy(), self.particle.copy(), self.box)

    def reserve_height(self, z: float) -> None:
        """Grid cells up to height ``z``."""
        self._reserve_height(int((z - self.grid.z_low) / self.grid.cell_z) + 2)

    def reserve(self, size: int) -> None:
        """Room for ``size`` spheres in all (the batch kernel appends without growing)."""
        if size <= len(self._radii):
            return
        capacity = max(size, 2 * len(self._radii))
        for name, fill in (("_centres", 0.0), ("_radii", 0.0), ("_particle", 0), ("_next", -1)):
            old = getattr(self, name)
            new = np.full((capacity,) + old.shape[1:], fill, dtype=old.dtype)
            new[: len(old)] = old
            setattr(self, name, new)

    def _reserve_height(self, cells_z: int) -> None:
        if cells_z <= self.head.shape[2]:
            return
        new = np.full(self.head.shape[:2] + (max(cells_z, 2 * self.head.shape[2]),), -1, np.int64)
        new[:, :, : self.head.shape[2]] = self.head
        self.head = new
