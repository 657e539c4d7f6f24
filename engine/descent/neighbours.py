"""Neighbour queries on the pile's grid: minimum images and the cells around a point or an arc.

The query loops themselves live in the event kernels (numba has no cheap closures, and a loop
that solves each neighbour where it finds it needs no buffer); this module gives them the
geometry: which unwrapped cells a box covers, the periodic shift of a cell, the bounding box of
the arc a sphere sweeps during a rotation. A loop over the box reads::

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
"""

from __future__ import annotations

import math

from ..jit import helper


@helper
def nearest_image(centres, sphere, centre, grid):
    """Image of fixed centre ``centres[sphere]`` closest to ``centre`` in x and y (spec §1.3)."""
    lx = grid.period_x
    ly = grid.period_y
    sx = centres[sphere, 0]
    sy = centres[sphere, 1]
    return (
        sx + lx * math.floor((centre[0] - sx) / lx + 0.5),
        sy + ly * math.floor((centre[1] - sy) / ly + 0.5),
        centres[sphere, 2],
    )


@helper
def wrapped_cell(index, cells, period):
    """``(wrapped index, shift of the image)`` of an unwrapped cell index."""
    periods = index // cells
    return index - periods * cells, periods * period


@helper
def box_cells(lo, hi, grid, layers):
    """Unwrapped cell ranges ``(ix0, ix1, iy0, iy1, iz0, iz1)`` of the box [lo, hi]; at most one
    period in x and y, z clamped to the ``layers`` of the grid (an empty range when the box is
    above them)."""
    ix0 = int(math.floor(lo[0] / grid.cell_x))
    ix1 = int(math.floor(hi[0] / grid.cell_x))
    if ix1 - ix0 >= grid.cells_x:
        ix1 = ix0 + grid.cells_x - 1
    iy0 = int(math.floor(lo[1] / grid.cell_y))
    iy1 = int(math.floor(hi[1] / grid.cell_y))
    if iy1 - iy0 >= grid.cells_y:
        iy1 = iy0 + grid.cells_y - 1
    iz0 = max(0, int(math.floor((lo[2] - grid.z_low) / grid.cell_z)))
    iz1 = min(layers - 1, int(math.floor((hi[2] - grid.z_low) / grid.cell_z)))
    return ix0, ix1, iy0, iy1, iz0, iz1


@helper
def _arc_range(foot, a, b, ce, se, end, margin):
    """Range of ``foot + a cos t + b sin t`` over t in [0, end], inflated by ``margin``."""
    v1 = a * ce + b * se
    low = min(a, v1)
    high = max(a, v1)
    if math.hypot(a, b) > 0.0:
        t_max = math.atan2(b, a)
        for t in (t_max, t_max + math.pi, t_max - math.pi, t_max + 2.0 * math.pi):
            if 0.0 <= t <= end:
                value = a * math.cos(t) + b * math.sin(t)
                low = min(low, value)
                high = max(high, value)
    return foot + low - margin, foot + high + margin


@helper
def arc_box(circle, end, margin):
    """Bounding box ``(lo, hi)`` of the arc ``t`` in [0, end] of the `Circle`, inflated by
    ``margin``: exact per coordinate (end points and the extremes that fall inside the arc)."""
    foot, rho, u, w = circle
    ce = math.cos(end)
    se = math.sin(end)
    x0, x1 = _arc_range(foot[0], rho * u[0], rho * w[0], ce, se, end, margin)
    y0, y1 = _arc_range(foot[1], rho * u[1], rho * w[1], ce, se, end, margin)
    z0, z1 = _arc_range(foot[2], rho * u[2], rho * w[2], ce, se, end, margin)
    return (x0, y0, z0), (x1, y1, z1)
