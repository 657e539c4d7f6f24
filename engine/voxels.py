"""Volume, centre of mass and inertia of a union of spheres and of a triangle mesh, on a voxel grid.

A cluster whose spheres overlap (a converted mesh, a rod, a dimer) has neither the volume nor the
centre of mass of its spheres added up. Both bodies are sampled at the voxel centres of one
regular grid, column by column: a vertical line through a voxel column crosses a sphere in one
interval and a closed mesh in pairs of crossings (ray parity), so each column is filled from
intervals without any 3D point test. Counting the filled voxels gives volumes and moments; the
voxels filled by both give the overlap (Dice coefficient) of a cluster with its mesh. The error
shrinks with the voxel size h (midpoint rule on a smooth boundary); `tests/test_voxels.py` checks
it against exact results.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .jit import njit

DEFAULT_CELLS = 160
"""Voxels along the longest edge of the sampled box."""
_COLUMN_SHIFT = 1.0e-7 * math.pi
"""Fraction of a voxel by which the sampled columns are shifted, so that no column passes exactly
through a mesh edge or vertex of a mesh with rational coordinates (a crossing counted twice)."""


@dataclass(frozen=True)
class MassProperties:
    """Volume, centre of mass (3,) and inertia tensor (3, 3) about the centre of mass, for unit
    density, and the voxel size ``h`` they were sampled with."""

    volume: float
    centre_of_mass: np.ndarray
    inertia: np.ndarray
    h: float

    @property
    def principal_moments(self) -> np.ndarray:
        """Eigenvalues of the inertia tensor, ascending."""
        return np.linalg.eigvalsh(self.inertia)


@dataclass(frozen=True)
class Grid:
    """A regular grid of voxel centres ``origin + (i + 1/2) h`` (plus the column shift in x, y)."""

    origin: np.ndarray
    h: float
    shape: tuple[int, int, int]

    @classmethod
    def around(cls, lower: np.ndarray, upper: np.ndarray, cells: int = DEFAULT_CELLS) -> "Grid":
        """``cells`` voxels along the longest edge of the box [lower, upper] (+ one voxel margin)."""
        lower, upper = np.asarray(lower, float), np.asarray(upper, float)
        h = float((upper - lower).max()) / cells
        counts = np.ceil((upper - lower) / h).astype(int) + 2
        origin = 0.5 * (lower + upper) - 0.5 * counts * h  # centred: symmetric bodies stay so
        return cls(origin, h, tuple(int(n) for n in counts))

    def axis(self, k: int) -> np.ndarray:
        shift = _COLUMN_SHIFT * self.h if k < 2 else 0.0
        return self.origin[k] + (np.arange(self.shape[k]) + 0.5) * self.h + shift


@njit(cache=True)
def _fill_spheres(centres, radii, xs, ys, z0, h, filled):
    """Mark the voxels whose centres lie in any sphere (z-intervals per column)."""
    nz = filled.shape[2]
    for s in range(len(radii)):
        cx, cy, cz, r = centres[s, 0], centres[s, 1], centres[s, 2], radii[s]
        for i in range(len(xs)):
            dx = xs[i] - cx
            if dx * dx >= r * r:
                continue
            for j in range(len(ys)):
                dy = ys[j] - cy
                rest = r * r - dx * dx - dy * dy
                if rest <= 0.0:
                    continue
                half = math.sqrt(rest)
                k0 = max(0, int(math.ceil((cz - half - z0) / h - 0.5)))
                k1 = min(nz - 1, int(math.floor((cz + half - z0) / h - 0.5)))
                for k in range(k0, k1 + 1):
                    filled[i, j, k] = True


@njit(cache=True)
def _fill_mesh(vertices, faces, xs, ys, z0, h, filled):
    """Mark the voxels whose centres lie inside a closed mesh: per column, the crossings of the
    vertical line with the triangles, sorted, bound the inside intervals (parity)."""
    nx, ny, nz = filled.shape
    x0, y0 = xs[0], ys[0]
    count = np.zeros(nx * ny, dtype=np.int64)
    for pass_number in range(2):
        if pass_number == 1:
            start = np.zeros(nx * ny + 1, dtype=np.int64)
            for c in range(nx * ny):
                start[c + 1] = start[c] + count[c]
            crossings = np.empty(start[-1])
            count[:] = 0
        for f in range(len(faces)):
            a, b, c = vertices[faces[f, 0]], vertices[faces[f, 1]], vertices[faces[f, 2]]
            lo_x, hi_x = min(a[0], b[0], c[0]), max(a[0], b[0], c[0])
            lo_y, hi_y = min(a[1], b[1], c[1]), max(a[1], b[1], c[1])
            i0 = max(0, int(math.ceil((lo_x - x0) / h)))
            i1 = min(nx - 1, int(math.floor((hi_x - x0) / h)))
            j0 = max(0, int(math.ceil((lo_y - y0) / h)))
            j1 = min(ny - 1, int(math.floor((hi_y - y0) / h)))
            area = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])
            if area == 0.0:
                continue
            for i in range(i0, i1 + 1):
                px = xs[i]
                for j in range(j0, j1 + 1):
                    py = ys[j]
                    wa = ((b[0] - px) * (c[1] - py) - (c[0] - px) * (b[1] - py)) / area
                    wb = ((c[0] - px) * (a[1] - py) - (a[0] - px) * (c[1] - py)) / area
                    wc = 1.0 - wa - wb
                    if wa < 0.0 or wb < 0.0 or wc < 0.0:
                        continue
                    column = i * ny + j
                    if pass_number == 1:
                        crossings[start[column] + count[column]] = wa * a[2] + wb * b[2] + wc * c[2]
                    count[column] += 1
    for column in range(nx * ny):
        n = count[column]
        if n < 2:
            continue
        zs = np.sort(crossings[start[column] : start[column] + n])
        i, j = column // ny, column % ny
        for p in range(0, n - 1, 2):
            k0 = max(0, int(math.ceil((zs[p] - z0) / h - 0.5)))
            k1 = min(nz - 1, int(math.floor((zs[p + 1] - z0) / h - 0.5)))
            for k in range(k0, k1 + 1):
                filled[i, j, k] = True


def _mass_properties(filled: np.ndarray, grid: Grid) -> MassProperties:
    """Moments of the filled voxels from their 1D and 2D projections (no coordinate lists)."""
    x, y, z = (grid.axis(k) for k in range(3))
    count = int(filled.sum())
    if count == 0:
        return MassProperties(0.0, np.full(3, np.nan), np.full((3, 3), np.nan), grid.h)
    cell = grid.h**3
    n_xy = filled.sum(axis=2, dtype=np.int64).astype(float)
    n_xz = filled.sum(axis=1, dtype=np.int64).astype(float)
    n_yz = filled.sum(axis=0, dtype=np.int64).astype(float)
    n_x, n_y, n_z = n_xy.sum(1), n_xy.sum(0), n_xz.sum(0)
    mean = np.array([n_x @ x, n_y @ y, n_z @ z]) / count
    xc, yc, zc = x - mean[0], y - mean[1], z - mean[2]
    second = np.empty((3, 3))
    second[0, 0], second[1, 1], second[2, 2] = n_x @ xc**2, n_y @ yc**2, n_z @ zc**2
    second[0, 1] = second[1, 0] = xc @ n_xy @ yc
    second[0, 2] = second[2, 0] = xc @ n_xz @ zc
    second[1, 2] = second[2, 1] = yc @ n_yz @ zc
    second = second * cell + np.eye(3) * count * cell * grid.h**2 / 12.0  # each voxel's own spread
    inertia = np.trace(second) * np.eye(3) - second
    return MassProperties(count * cell, mean, inertia, grid.h)


def _as_arrays(centres, radii) -> tuple[np.ndarray, np.ndarray]:
    centres = np.ascontiguousarray(centres, dtype=np.float64).reshape(-1, 3)
    radii = np.ascontiguousarray(radii, dtype=np.float64).reshape(-1)
    return centres, radii


def sphere_grid(centres, radii, cells: int = DEFAULT_CELLS) -> Grid:
    """The grid around a cluster's bounding box."""
    centres, radii = _as_arrays(centres, radii)
    return Grid.around((centres - radii[:, None]).min(0), (centres + radii[:, None]).max(0), cells)


def fill_spheres(centres, radii, grid: Grid) -> np.ndarray:
    """Boolean voxels (grid.shape) inside the union of the spheres."""
    centres, radii = _as_arrays(centres, radii)
    filled = np.zeros(grid.shape, dtype=np.bool_)
    _fill_spheres(centres, radii, grid.axis(0), grid.axis(1), grid.origin[2], grid.h, filled)
    return filled


def fill_mesh(vertices, faces, grid: Grid) -> np.ndarray:
    """Boolean voxels (grid.shape) inside a closed (watertight) triangle mesh."""
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    filled = np.zeros(grid.shape, dtype=np.bool_)
    _fill_mesh(vertices, faces, grid.axis(0), grid.axis(1), grid.origin[2], grid.h, filled)
    return filled


def union_properties(centres, radii, cells: int = DEFAULT_CELLS) -> MassProperties:
    """Volume, centre of mass and inertia of the union of spheres (K, 3), (K,), sampled with
    ``cells`` voxels along the longest edge of the cluster's bounding box."""
    grid = sphere_grid(centres, radii, cells)
    return _mass_properties(fill_spheres(centres, radii, grid), grid)


def mesh_properties(vertices, faces, cells: int = DEFAULT_CELLS) -> MassProperties:
    """The same for a closed mesh, sampled (for a check of the sampling; trimesh has exact ones)."""
    vertices = np.asarray(vertices, dtype=np.float64)
    grid = Grid.around(vertices.min(0), vertices.max(0), cells)
    return _mass_properties(fill_mesh(vertices, faces, grid), grid)


def dice(vertices, faces, centres, radii, cells: int = DEFAULT_CELLS) -> float:
    """Dice coefficient 2|M ∩ U| / (|M| + |U|) of a closed mesh M and a union of spheres U, on one
    grid around both (1 = identical bodies)."""
    centres, radii = _as_arrays(centres, radii)
    vertices = np.asarray(vertices, dtype=np.float64)
    lower = np.minimum(vertices.min(0), (centres - radii[:, None]).min(0))
    upper = np.maximum(vertices.max(0), (centres + radii[:, None]).max(0))
    grid = Grid.around(lower, upper, cells)
    mesh = fill_mesh(vertices, faces, grid)
    union = fill_spheres(centres, radii, grid)
    both = int(np.count_nonzero(mesh & union))
    return 2.0 * both / (int(mesh.sum()) + int(union.sum()))
