"""Neighbour search in the periodic cell: wrapping, minimum images, the pile's grid cells, and the
bounded search for close sphere pairs.

The cell is periodic in x and y (periods ``Lx``, ``Ly``) with the floor at z = 0. Stored positions
are wrapped into ``[0, L)`` (`wrap_coordinate`); a displacement is folded to its nearest image
(`minimum_image` inside kernels, `fold` and `minimum_image_array` on numpy arrays: one formula,
``d - L rint(d / L)``); the image of a point nearest another is ``x + L rint((c - x) / L)``
(`nearest_image` of a fixed centre inside kernels, `image_near` on arrays).

The pile's grid (`sdbd.pile.Grid`) has cells of at least ``2 rmax`` in a whole number per period.
`cell_of` gives the cell of a stored point; a query box in unwrapped coordinates becomes unwrapped
cell ranges (`box_cells`, `cell_range`), each unwrapped cell a stored cell and the shift of the
image found there (`wrapped_cell`); `around` walks a cell and its neighbours. The kernels that
search the grid (`sdbd.descent.rolling.earliest_collision`, `sdbd.descent.settle.redetect`,
`sdbd.descent.falling.fall`, `sdbd.pile.count_overlaps`) write the walk over the cells out
themselves, with the ranges, wraps and images from here::

    ix0, ix1, iy0, iy1, iz0, iz1 = box_cells(lo, hi, grid, layers)
    for ix in range(ix0, ix1 + 1):
        wx, shift_x = wrapped_cell(ix, grid.cells_x, grid.period_x)
        for iy in range(iy0, iy1 + 1):
            wy, shift_y = wrapped_cell(iy, grid.cells_y, grid.period_y)
            for iz in range(iz0, iz1 + 1):
                j = head[wx, wy, iz]
                while j >= 0:
                    ...  # fixed sphere j, its image (centres[j] + (shift_x, shift_y, 0))
                    j = next_in_cell[j]

Each periodic image of a fixed sphere is visited at most once (the box spans at most one period).
The walk is not shared because sharing it costs: numba has no cheap closures, and written as a
generator yielding ``(j, shift_x, shift_y)`` (used by the collision search and the re-detection)
it made a deposition execute 75 % more instructions (466 million against 267 million for 3000
spheres and 400 spiky particles, `benchmarks/instructions.py`).

`near_pairs` finds the sphere pairs of a `Packing` closer than a margin with a cell list of its own
(the analysis' contacts and overlaps, the overlap checks of clusters and boundaries).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .jit import helper, njit

if TYPE_CHECKING:
    from .packing import Packing

# --------------------------------------------------------------------------- the periodic cell


@helper
def wrap_coordinate(x, period):
    """``x`` mod ``period`` in [0, period) (also for -1e-17, which plain mod rounds to period)."""
    w = x - period * math.floor(x / period)
    if w >= period:
        w -= period
    if w < 0.0:
        w = 0.0
    return w


@helper
def cell_shift(x, period):
    """The shift (``period``, ``-period`` or 0) that brings a coordinate ``x`` within one period
    above or below the cell back into [0, period] (spec §1.3: the cm after every event)."""
    if x < 0.0:
        return period
    if x > period:
        return -period
    return 0.0


def fold(d, period):
    """A displacement ``d`` (a number or an array) folded to its nearest periodic image, in
    ``[-period/2, period/2]``. Inside kernels: `minimum_image`."""
    return d - period * np.rint(d / period)


def image_near(x, target, period):
    """The periodic image ``x + k period`` of a coordinate ``x`` (a number or an array) nearest
    ``target``. Inside kernels: `nearest_image`."""
    return x + period * np.rint((target - x) / period)


#: `fold` and `image_near` inside kernels, one coordinate at a time (the same code).
minimum_image = helper(fold)
_image_near = helper(image_near)


def minimum_image_array(delta: np.ndarray, box: tuple[float, float]) -> np.ndarray:
    """Displacements ``(..., 3)`` (or ``(..., 2)``) with x and y folded to the nearest periodic
    image (a new array)."""
    out = np.array(delta, dtype=np.float64)
    for axis, period in enumerate(box):
        out[..., axis] = fold(out[..., axis], period)
    return out


@helper
def nearest_image(centres, sphere, centre, grid):
    """Image of fixed centre ``centres[sphere]`` closest to ``centre`` in x and y (spec §1.3)."""
    return (
        _image_near(centres[sphere, 0], centre[0], grid.period_x),
        _image_near(centres[sphere, 1], centre[1], grid.period_y),
        centres[sphere, 2],
    )


# --------------------------------------------------------------------------- the pile's grid


@helper
def layer_of(z, grid):
    """Grid layer of height ``z``."""
    return int((z - grid.z_low) / grid.cell_z)


@helper
def cell_of(x, y, z, grid):
    """``(ix, iy, iz)``: the grid cell of a stored point (x, y wrapped into the cell)."""
    ix = min(int(x / grid.cell_x), grid.cells_x - 1)
    iy = min(int(y / grid.cell_y), grid.cells_y - 1)
    return ix, iy, layer_of(z, grid)


@helper
def wrapped_cell(index, cells, period):
    """``(wrapped index, shift of the image)`` of an unwrapped cell index."""
    periods = index // cells
    return index - periods * cells, periods * period


@helper
def cell_range(lo, hi, width, cells):
    """Unwrapped cell indices ``(first, last)`` of cells ``width`` wide covering [lo, hi] along x
    or y, at most one period (``cells`` per period)."""
    first = int(math.floor(lo / width))
    last = int(math.floor(hi / width))
    if last - first >= cells:
        last = first + cells - 1
    return first, last


@helper
def box_cells(lo, hi, grid, layers):
    """Unwrapped cell ranges ``(ix0, ix1, iy0, iy1, iz0, iz1)`` of the box [lo, hi]; at most one
    period in x and y, z clamped to the ``layers`` of the grid (an empty range when the box is
    above them)."""
    ix0, ix1 = cell_range(lo[0], hi[0], grid.cell_x, grid.cells_x)
    iy0, iy1 = cell_range(lo[1], hi[1], grid.cell_y, grid.cells_y)
    iz0 = max(0, int(math.floor((lo[2] - grid.z_low) / grid.cell_z)))
    iz1 = min(layers - 1, int(math.floor((hi[2] - grid.z_low) / grid.cell_z)))
    return ix0, ix1, iy0, iy1, iz0, iz1


@helper
def around(cell, step, cells):
    """Cell ``step`` (0 .. min(3, cells) - 1) of the wrapped ``cell`` and its two neighbours along
    one axis of ``cells`` per period: ``cell - 1, cell, cell + 1`` wrapped, or, when the period
    holds fewer than 3, each of its cells once from ``cell`` on."""
    if cells >= 3:
        return (cell + step - 1) % cells
    return (cell + step) % cells


# --------------------------------------------------------------------------- close sphere pairs

PAIRS_PER_SPHERE = 24
"""Close pairs listed per sphere at most: equal spheres touch at most 12 others (kissing number),
so twice that leaves room for mixed radii while keeping the lists O(M)."""
PAIR_CHECKS = 500_000_000
"""Distance evaluations of one pair search at most (a few seconds), plus the next per sphere."""
PAIR_CHECKS_PER_SPHERE = 1000


@dataclass(frozen=True)
class NearPairs:
    """Sphere pairs ``i < j`` closer than a margin, found by one bounded search.

    A valid pile has a few close pairs per sphere; a degenerate one (e.g. a file of identical
    spheres) can have ~M^2/2. The search therefore lists the pairs only up to
    `PAIRS_PER_SPHERE` per sphere and evaluates at most `PAIR_CHECKS` distances (plus
    `PAIR_CHECKS_PER_SPHERE` per sphere); beyond, the pairs are counted, not listed
    (``listed`` False), and beyond the checks budget even the count stops (``complete`` False:
    ``close`` and ``overlapping`` are then lower bounds).

    Attributes
    ----------
    i, j : (K,) int64, sphere indices (empty unless ``listed``); gap : (K,) float, surface gaps.
    close : pairs with gap < the search margin; overlapping : pairs with gap < the overlap margin.
    smallest : smallest gap found (inf for none).
    """

    i: np.ndarray
    j: np.ndarray
    gap: np.ndarray
    close: int
    overlapping: int
    smallest: float
    complete: bool

    @property
    def listed(self) -> bool:
        return self.complete and len(self.i) == self.close

    def note(self) -> str:
        """Why pairs are not listed ('' when they are)."""
        if not self.complete:
            return (f"degenerate pile: the pair search stopped after its budget of distance checks "
                    f"with {self.close} close pairs found; counts are lower bounds")
        if not self.listed:
            return (f"degenerate pile: {self.close} close sphere pairs (more than {PAIRS_PER_SPHERE} "
                    f"per sphere); overlaps counted, contacts not computed")
        return ""


@njit(cache=True)
def _near_pairs_kernel(
    centres, radii, lx, ly, margin, overlap_margin, max_cells, max_pairs, max_checks
):  # pragma: no cover - jitted
    """Pairs i < j with surface gap ``|si - sj| - Ri - Rj < margin`` (minimum image in x, y).

    Cell list: cells at least one interaction range wide, neighbour cells deduplicated when a
    period holds fewer than 3 cells; the cells grow (in z first, then in x and y) when more than
    ``max_cells`` would be needed. Two passes: count, then fill, the fill only when at most
    ``max_pairs`` pairs were found. The first pass also counts the pairs with gap
    ``< overlap_margin`` and the smallest gap, and stops after ``max_checks`` distance
    evaluations. Returns ``(i, j, gap, close, overlapping, smallest gap, complete)``.
    """
    m = len(radii)
    reach = 2.0 * radii.max() + max(margin, 0.0)
    ncx = max(1, int(min(lx / reach, max_cells)))
    ncy = max(1, int(min(ly / reach, max_cells)))
    if ncx * ncy > max_cells:  # a wide cell of few spheres: wider cells, same result
        shrink = np.sqrt(ncx * ncy / max_cells)
        ncx = max(1, int(ncx / shrink))
        ncy = max(1, int(ncy / shrink))
    zmin = centres[:, 2].min()
    height = centres[:, 2].max() - zmin
    wz = max(reach, height * ncx * ncy / max_cells)
    ncz = int(min(height / wz, max_cells)) + 1
    wx = lx / ncx
    wy = ly / ncy
    cell = np.empty(m, np.int64)
    for i in range(m):
        cx = int(np.floor(centres[i, 0] / wx)) % ncx
        cy = int(np.floor(centres[i, 1] / wy)) % ncy
        cz = min(int((centres[i, 2] - zmin) / wz), ncz - 1)
        cell[i] = (cz * ncy + cy) * ncx + cx
    start = np.zeros(ncx * ncy * ncz + 1, np.int64)
    for i in range(m):
        start[cell[i] + 1] += 1
    for c in range(1, len(start)):
        start[c] += start[c - 1]
    order = np.empty(m, np.int64)  # spheres by cell, in index order within a cell (a counting sort)
    filled = start[:-1].copy()
    for i in range(m):
        order[filled[cell[i]]] = i
        filled[cell[i]] += 1
    count = 0
    overlapping = 0
    smallest = np.inf
    checks = 0
    complete = True
    pi = np.empty(0, np.int64)
    pj = np.empty(0, np.int64)
    pg = np.empty(0, np.float64)
    for stage in range(2):
        if stage == 1:
            if count > max_pairs or not complete:
                break
            pi = np.empty(count, np.int64)
            pj = np.empty(count, np.int64)
            pg = np.empty(count, np.float64)
            count = 0
        for a in range(m):
            if not complete:
                break
            i = order[a]
            c = cell[i]
            cx = c % ncx
            cy = (c // ncx) % ncy
            cz = c // (ncx * ncy)
            for oz in range(max(cz - 1, 0), min(cz + 2, ncz)):
                for sx in range(min(3, ncx)):
                    for sy in range(min(3, ncy)):
                        c2 = (oz * ncy + around(cy, sy, ncy)) * ncx + around(cx, sx, ncx)
                        if stage == 0:
                            checks += start[c2 + 1] - start[c2]
                        for b in range(start[c2], start[c2 + 1]):
                            j = order[b]
                            if j <= i:
                                continue
                            dx = minimum_image(centres[j, 0] - centres[i, 0], lx)
                            dy = minimum_image(centres[j, 1] - centres[i, 1], ly)
                            dz = centres[j, 2] - centres[i, 2]
                            gap = np.sqrt(dx * dx + dy * dy + dz * dz) - radii[i] - radii[j]
                            if gap < margin:
                                if stage == 1:
                                    pi[count] = i
                                    pj[count] = j
                                    pg[count] = gap
                                else:
                                    smallest = min(smallest, gap)
                                    if gap < overlap_margin:
                                        overlapping += 1
                                count += 1
            if stage == 0 and checks > max_checks:
                complete = False
    return pi, pj, pg, count, overlapping, smallest, complete


def near_pairs(packing: Packing, margin: float, overlap_margin: float | None = None) -> NearPairs:
    """Sphere pairs ``(i, j, gap)``, i < j, with surface gap below ``margin`` (minimum image),
    and the number of them below ``overlap_margin`` (default ``margin``); see `NearPairs`."""
    overlap_margin = margin if overlap_margin is None else overlap_margin
    m = packing.n_spheres
    if m < 2:
        empty = np.empty(0, np.int64)
        return NearPairs(empty, empty, np.empty(0), 0, 0, math.inf, True)
    lx, ly = packing.box
    i, j, gap, close, overlapping, smallest, complete = _near_pairs_kernel(
        packing.centres, packing.radii, lx, ly, float(margin), float(overlap_margin),
        16.0 * m + 4096.0, PAIRS_PER_SPHERE * m + 1024, PAIR_CHECKS + PAIR_CHECKS_PER_SPHERE * m,
    )
    return NearPairs(i, j, gap, int(close), int(overlapping), float(smallest), bool(complete))
