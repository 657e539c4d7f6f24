"""The top surface of a pile: its height above a grid of columns, mean and rms roughness."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..neighbours import fold
from ..packing import Packing

MAX_COLUMNS = 1_000_000
"""Columns of the height map at most (8 MB); wider columns beyond (a huge cell)."""


@dataclass(frozen=True)
class HeightMap:
    """Top surface of the pile sampled at the centres of ``nx x ny`` columns.

    ``heights[i, j]`` is the highest sphere surface point above the column centre
    ``((i + 1/2) Lx / nx, (j + 1/2) Ly / ny)`` (0 = bare floor); ``roughness`` is its rms
    deviation from ``mean``.
    """

    heights: np.ndarray
    mean: float
    roughness: float


def height_map(packing: Packing, bins: int | tuple[int, int]) -> HeightMap:
    """Height of the top surface above a grid of column centres, its mean and rms roughness."""
    nx, ny = (bins, bins) if np.ndim(bins) == 0 else bins
    for name, value in (("bins x", nx), ("bins y", ny)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ConfigError(name, value, "a whole number >= 1")
    lx, ly = packing.box
    hx, hy = lx / nx, ly / ny
    heights = np.zeros(nx * ny)
    if packing.n_spheres:
        x, y, z = packing.centres.T
        r = packing.radii
        ix, iy = np.floor(x / hx).astype(np.int64), np.floor(y / hy).astype(np.int64)
        reach_x = math.ceil(r.max() / hx) + 1
        reach_y = math.ceil(r.max() / hy) + 1
        for di in range(-min(reach_x, nx), min(reach_x, nx) + 1):
            cx = ix + di
            dx = x - (cx + 0.5) * hx
            dx = fold(dx, lx)
            near_x = dx * dx < r * r
            for dj in range(-min(reach_y, ny), min(reach_y, ny) + 1):
                cy = iy + dj
                dy = y - (cy + 0.5) * hy
                dy = fold(dy, ly)
                rho2 = dx * dx + dy * dy
                hit = near_x & (rho2 < r * r)
                column = (cx[hit] % nx) * ny + cy[hit] % ny
                np.maximum.at(heights, column, z[hit] + np.sqrt(r[hit] ** 2 - rho2[hit]))
    heights = heights.reshape(nx, ny)
    return HeightMap(heights, float(heights.mean()), float(heights.std()))
